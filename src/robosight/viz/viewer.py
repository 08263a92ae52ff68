"""The live 3-D virtual prototype of a tracked arm, drawn with rerun (optional extra ``viewer``).

Entity paths mirror the frame tree (see :mod:`robosight.geometry` for ``T_a_b``)::

    world/base                      T_world_base   (= T_base_links[0]; identity for a fixed base)
    world/base/link1                T_base_link1
    world/base/link1/link2          T_link1_link2  (each link relative to its parent: a kinematic chain)
    world/base/.../linkK/shape      a small box at the link origin (or the caller's ``link_shapes``)
    world/base/skeleton             line strip through the joint origins, base frame
    world/base/camera               T_base_cam (from ``T_cam_base``), with its frustum at .../frustum
    camera/image                    the camera picture (BGR)
    joints/q1 ... joints/qN         joint angles, degrees, time series
    quality/<key>[/<joint>]         quality figures, time series

Two timelines: ``frame`` (the frame index) and ``time`` (``t``, seconds, as a duration).
Transforms are stored by rerun as float32 (about 1e-7 relative).

rerun is imported inside :class:`ArmViewer` only. The web viewer runs as rerun's own ``rerun`` binary
(shipped in the rerun-sdk wheel, no download) bound to ``bind`` (127.0.0.1 by default), because the
in-process ``rr.serve_web_viewer`` listens on every interface. rerun's viewer has opt-out usage
analytics (off when the environment variable ``CI`` is set; ``rerun analytics disable`` turns it off).
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import require_finite, require_shape
from robosight.errors import InputError, MissingDependencyError, RobosightError
from robosight.files import check_writable, publish, temp_sibling

#: Child names the viewer uses under a link's entity; a link may not be called one of these.
RESERVED_NAMES = frozenset({"shape", "skeleton", "joint_origins", "camera", "frustum"})

#: Colours (RGB) of the drawn arm; the browser test looks for ``SKELETON_RGB``.
SKELETON_RGB = (255, 140, 0)
SHAPE_RGB = (60, 160, 255)
JOINT_RGB = (255, 255, 255)

_DEFAULT_HFOV_RAD = math.radians(60.0)


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as exc:
        raise MissingDependencyError("rerun-sdk", "viewer", "the live 3-D viewer") from exc
    return rr


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (rerun's errors may span several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _free_port(host: str) -> int:
    """An ephemeral TCP port that is free on ``host`` right now (for servers that need a number)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _wait_for_port(host: str, port: int, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RobosightError(f"the rerun web viewer exited with code {proc.returncode} on start")
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise RobosightError(f"the rerun web viewer did not listen on {host}:{port} within {timeout_s:.0f} s")


def _rerun_binary() -> str:
    try:
        import rerun_cli
    except ImportError as exc:
        raise MissingDependencyError("rerun-sdk", "viewer", "the live 3-D web viewer") from exc
    path = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not path.exists():
        raise RobosightError(f"the rerun-sdk wheel has no viewer binary at {path}: reinstall rerun-sdk")
    return str(path)


def _check_recording_path(path: Path, overwrite: bool) -> Path:
    """Before anything starts: ``path`` names a file (not a folder) in a folder that exists (made if
    missing) and is writable, and does not exist unless ``overwrite`` (:class:`OutputExistsError`)."""
    if path.is_dir():
        raise InputError(f"recording_path must name a file, not a folder: {path}")
    return check_writable(path, overwrite, make_parents=True)


def _temporary_for(path: Path, overwrite: bool) -> Path | None:
    """The temporary file beside ``path`` that rerun writes; None for a path that is there and not a
    regular file (a device such as ``/dev/null``, a FIFO), which is written directly."""
    if path.exists() and not path.is_file():
        return None
    return temp_sibling(path, overwrite)


def _as_transforms(value: ArrayLike, n_links: int, name: str) -> NDArray[np.float64]:
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array: {exc}") from exc
    require_shape(name, T, (n_links, 4, 4))
    return require_finite(name, T)


def _as_matrix4(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array: {exc}") from exc
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"{name} must be a finite 4x4 array, got shape {T.shape}")
    return T


def _invert_rigid(T: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of rigid 4x4 transforms, shape (..., 4, 4)."""
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def relative_transforms(T_base_links: ArrayLike) -> NDArray[np.float64]:
    """Each link relative to its parent: ``[T_base_links[0], T_link0_link1, T_link1_link2, ...]``.

    ``T_base_links``: (n+1, 4, 4) rigid transforms, index 0 = base. This is what the viewer logs per
    entity; composing them back in order gives ``T_base_links``.
    """
    T = np.asarray(T_base_links, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 1:
        raise InputError(f"T_base_links must have shape (n+1, 4, 4), got {T.shape}")
    rel = T.copy()
    rel[1:] = _invert_rigid(T[:-1]) @ T[1:]
    return rel


class ArmViewer:
    """Logs an arm's frames to rerun: a recording file, a live web viewer, a gRPC server, or several.

    ``link_names``: the frame names from base outwards (``("base", "link1", ...)``, n+1 of them).
    ``recording_path``: write an ``.rrd`` file (open it later with ``rerun FILE.rrd``).
    ``serve_web``: host rerun's web viewer on ``http://{bind}:{web_port}`` and its data server (gRPC) on
    ``grpc_port`` (9876 when None); :attr:`web_url` is the page to open. Port 0 picks a free port.
    ``grpc_port`` without ``serve_web``: host only the gRPC data server (``rerun --connect`` it).
    ``joint_names``: names of the time series under ``joints/`` (``q1`` ... by default).
    ``camera_matrix`` (3x3 K, pixels) draws the camera frustum with the true field of view; without it a
    60-degree horizontal field of view is assumed for the drawing.
    ``axis_length_m``: length of the axes drawn at each link origin; ``box_half_size_m``: default link box.
    ``overwrite``: replace an existing ``recording_path``; ``False`` (the default) refuses it
    (:class:`OutputExistsError`) as every robosight output does (the CLI and ``robosight run`` pass their
    ``--overwrite`` / ``overwrite``). The path is checked before any server starts. The recording is
    written to a temporary file beside it and moved into place by :meth:`close` (a device or FIFO path
    is written directly), so an old recording stays whole until then, and one that rerun failed to
    write, or that got no frame (:attr:`frames_logged`), leaves nothing.

    Raises :class:`MissingDependencyError` without rerun-sdk, :class:`InputError` for bad names or
    arguments or a recording that cannot be written (folder, read-only folder, existing file without
    ``overwrite``, rerun failing to create it), :class:`RobosightError` when the web viewer cannot start
    and when rerun fails to write the recording later (:meth:`flush`, :meth:`close`). Use as a context
    manager or call :meth:`close`, which flushes the recording and stops the servers.
    """

    def __init__(
        self,
        link_names: Sequence[str],
        *,
        recording_path: str | Path | None = None,
        serve_web: bool = False,
        web_port: int = 9090,
        grpc_port: int | None = None,
        bind: str = "127.0.0.1",
        application_id: str = "robosight",
        joint_names: Sequence[str] | None = None,
        camera_matrix: ArrayLike | None = None,
        axis_length_m: float = 0.05,
        box_half_size_m: float = 0.015,
        server_memory_limit: str = "512MiB",
        startup_timeout_s: float = 15.0,
        keep_serving: bool = False,
        overwrite: bool = False,
    ) -> None:
        self.keep_serving = bool(keep_serving)
        names = [str(n) for n in link_names]
        if len(names) < 1 or any(not n for n in names) or len(set(names)) != len(names):
            raise InputError(f"link_names must be unique non-empty names, base first, got {names!r}")
        clash = sorted(set(names) & RESERVED_NAMES)
        if clash:
            raise InputError(f"link names {clash} are reserved by the viewer: rename them")
        n = len(names) - 1
        if joint_names is None:
            joint_names = [f"q{i + 1}" for i in range(n)]
        jn = [str(j) for j in joint_names]
        if len(jn) != n or len(set(jn)) != n or any(not j for j in jn):
            raise InputError(f"joint_names must be {n} unique non-empty names, got {jn!r}")
        if recording_path is None and not serve_web and grpc_port is None:
            raise InputError("ArmViewer needs a recording_path, serve_web=True or a grpc_port")
        self._K: NDArray[np.float64] | None = None
        if camera_matrix is not None:
            K = np.asarray(camera_matrix, dtype=np.float64)
            if K.shape != (3, 3) or not np.all(np.isfinite(K)):
                raise InputError(f"camera_matrix must be a finite 3x3 array, got shape {K.shape}")
            self._K = K

        rr = _rerun()
        self._rr = rr
        self.link_names: tuple[str, ...] = tuple(names)
        self.joint_names: tuple[str, ...] = tuple(jn)
        parts = [rr.escape_entity_path_part(nm) for nm in names]
        self.entity_paths: tuple[str, ...] = tuple(
            "world/" + "/".join(parts[: i + 1]) for i in range(len(parts))
        )
        self._base_path = self.entity_paths[0]
        self._proc: subprocess.Popen[bytes] | None = None
        self._closed = False
        self._sink_failed = False
        self.web_url: str | None = None
        self.grpc_url: str | None = None
        self.recording_path = None if recording_path is None else _check_recording_path(Path(recording_path), overwrite)
        self._overwrite = bool(overwrite)
        self._writing: Path | None = None  # the temporary file rerun writes, until close() moves it in
        self.frames_logged = 0

        self._rec = rr.RecordingStream(application_id)
        sinks: list[Any] = []
        try:
            if serve_web:
                web = _free_port(bind) if web_port == 0 else int(web_port)
                grpc = 9876 if grpc_port is None else (_free_port(bind) if grpc_port == 0 else int(grpc_port))
                # rerun's own binary hosts both servers bound to `bind`; the SDK streams into it.
                self._proc = subprocess.Popen(
                    [
                        _rerun_binary(),
                        "--serve-web",
                        "--bind",
                        bind,
                        "--port",
                        str(grpc),
                        "--web-viewer-port",
                        str(web),
                        "--server-memory-limit",
                        server_memory_limit,
                    ],
                    stdin=subprocess.DEVNULL,
                    start_new_session=True,  # Ctrl-C reaches us, and we stop it after a last flush
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                _wait_for_port(bind, grpc, self._proc, startup_timeout_s)
                _wait_for_port(bind, web, self._proc, startup_timeout_s)
                self.grpc_url = f"rerun+http://{bind}:{grpc}/proxy"
                self.web_url = f"http://{bind}:{web}/?url={quote(self.grpc_url, safe='')}"
                sinks.append(rr.GrpcSink(self.grpc_url))
            elif grpc_port is not None:
                grpc = _free_port(bind) if grpc_port == 0 else int(grpc_port)
                sink = rr.GrpcServerSink(bind_ip=bind, port=grpc, server_memory_limit=server_memory_limit)
                self.grpc_url = f"rerun+http://{bind}:{grpc}/proxy"
                sinks.append(sink)
            if self.recording_path is not None:
                self._writing = _temporary_for(self.recording_path, overwrite)
                sinks.append(rr.FileSink(str(self._writing or self.recording_path)))
            try:  # rerun creates the file and writes its first bytes here
                self._rec.set_sinks(*sinks, default_blueprint=self._blueprint())
            except (OSError, RuntimeError) as exc:
                raise InputError(f"cannot record to {self.recording_path or 'the viewer'}: {_one_line(exc)}") from None
            self._log_static(axis_length_m, box_half_size_m)
        except BaseException:
            self._stop_process()
            self._discard_recording()
            raise

    # ----- setup ------------------------------------------------------------------------------------
    def _blueprint(self) -> Any:
        rrb = self._rr.blueprint
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="arm"),
                rrb.Vertical(
                    rrb.Spatial2DView(origin="camera", name="camera"),
                    rrb.TimeSeriesView(origin="joints", name="joint angles (deg)"),
                    rrb.TimeSeriesView(origin="quality", name="quality"),
                ),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )

    def _log_static(self, axis_length_m: float, box_half_size_m: float) -> None:
        rr, rec = self._rr, self._rec
        # Right-handed, z up: how robot bases are usually drawn.
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for path in self.entity_paths:
            rec.log(path, rr.TransformAxes3D(axis_length_m), static=True)
            rec.log(
                f"{path}/shape",
                rr.Boxes3D(half_sizes=[[box_half_size_m] * 3], colors=[SHAPE_RGB]),
                static=True,
            )
        for name in self.joint_names:
            rec.log(f"joints/{name}", rr.SeriesLines(names=f"{name} (deg)"), static=True)

    # ----- logging ----------------------------------------------------------------------------------
    def log_frame(  # noqa: C901
        self,
        index: int,
        t: float,
        T_base_links: ArrayLike,
        q: ArrayLike,
        image_bgr: NDArray[np.uint8] | None = None,
        T_cam_base: ArrayLike | None = None,
        quality: Mapping[str, float | ArrayLike] | None = None,
        link_shapes: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
    ) -> None:
        """Log one frame at ``frame=index`` and ``time=t`` (seconds).

        ``T_base_links``: (n+1, 4, 4) rigid transforms, index 0 = base (identity for a fixed base).
        ``q``: (n,) joint angles, radians (logged in degrees); NaN = unknown, left as a gap.
        ``image_bgr``: H x W x 3 uint8 BGR picture, logged as ``camera/image``.
        ``T_cam_base``: 4x4 base pose in the camera frame; draws the camera at ``T_base_cam``.
        ``quality``: figures by name, each a float or one value per joint (n,), logged under ``quality/``.
        ``link_shapes``: link name -> (center_xyz_m, half_size_xyz_m) of a box in that link's frame,
        replacing the default small box from this frame on.
        Raises :class:`InputError` on wrong shapes, non-finite transforms or unknown link names.
        """
        if self._closed:
            raise InputError("ArmViewer is closed")
        rr, rec = self._rr, self._rec
        n = len(self.joint_names)
        T = _as_transforms(T_base_links, n + 1, "T_base_links")
        qa = np.asarray(q, dtype=np.float64).reshape(-1)
        if qa.shape != (n,):
            raise InputError(f"q must have {n} joint angles, got {qa.size}")
        if not math.isfinite(float(t)):
            raise InputError(f"t must be finite, got {t!r}")
        cam = None if T_cam_base is None else _as_matrix4(T_cam_base, "T_cam_base")
        if image_bgr is not None:
            img = np.asarray(image_bgr)
            if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
                raise InputError(f"image_bgr must be H x W x 3 uint8, got {img.shape} {img.dtype}")
        shapes: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        for name, (center, half) in (link_shapes or {}).items():
            if name not in self.link_names:
                raise InputError(f"link_shapes names unknown link '{name}'; links are {self.link_names}")
            c = np.asarray(center, dtype=np.float64).reshape(-1)
            h = np.asarray(half, dtype=np.float64).reshape(-1)
            if c.shape != (3,) or h.shape != (3,) or not np.all(np.isfinite(np.r_[c, h])):
                raise InputError(f"link_shapes['{name}'] must be (center_xyz_m (3,), half_size_xyz_m (3,))")
            shapes[self.link_names.index(name)] = (c, h)

        rec.set_time("frame", sequence=int(index))
        rec.set_time("time", duration=float(t))
        self.frames_logged += 1
        rel = relative_transforms(T)
        for path, Ti in zip(self.entity_paths, rel):
            rec.log(path, rr.Transform3D(translation=Ti[:3, 3], mat3x3=Ti[:3, :3]))
        for i, (c, h) in shapes.items():
            rec.log(
                f"{self.entity_paths[i]}/shape",
                rr.Boxes3D(centers=[c], half_sizes=[h], colors=[SHAPE_RGB]),
            )
        origins = T[:, :3, 3]
        rec.log(
            f"{self._base_path}/skeleton",
            rr.LineStrips3D([origins], colors=[SKELETON_RGB], radii=[0.008]),
        )
        rec.log(
            f"{self._base_path}/joint_origins",
            rr.Points3D(origins, colors=[JOINT_RGB], radii=[0.012], labels=list(self.link_names)),
        )
        if cam is not None:
            T_base_cam = _invert_rigid(cam)
            cam_path = f"{self._base_path}/camera"
            rec.log(cam_path, rr.Transform3D(translation=T_base_cam[:3, 3], mat3x3=T_base_cam[:3, :3]))
            size = None if image_bgr is None else (image_bgr.shape[1], image_bgr.shape[0])
            pinhole = self._pinhole(size)
            if pinhole is not None:
                rec.log(f"{cam_path}/frustum", pinhole)
        if image_bgr is not None:
            rec.log("camera/image", rr.Image(image_bgr, color_model="BGR"))
        for name, value in zip(self.joint_names, qa):
            if math.isfinite(value):
                rec.log(f"joints/{name}", rr.Scalars([math.degrees(value)]))
        for key, val in (quality or {}).items():
            v = np.asarray(val, dtype=np.float64).reshape(-1)
            safe = rr.escape_entity_path_part(str(key))
            if v.size == 1:
                if math.isfinite(v[0]):
                    rec.log(f"quality/{safe}", rr.Scalars([float(v[0])]))
            elif v.size == n:
                for name, x in zip(self.joint_names, v):
                    if math.isfinite(x):
                        rec.log(f"quality/{safe}/{name}", rr.Scalars([float(x)]))
            else:
                raise InputError(f"quality['{key}'] must be one number or {n} (one per joint), got {v.size}")

    def _pinhole(self, size: tuple[int, int] | None) -> Any:
        rr = self._rr
        K = self._K
        if K is None:
            if size is None:
                return None
            w, h = size
            f = (w / 2.0) / math.tan(_DEFAULT_HFOV_RAD / 2.0)
            K = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
        if size is None:
            size = (int(round(2 * K[0, 2] + 1)), int(round(2 * K[1, 2] + 1)))
        return rr.Pinhole(
            image_from_camera=K,
            resolution=list(size),
            camera_xyz=rr.ViewCoordinates.RDF,  # x right, y down, z forward: robosight's camera frame
            image_plane_distance=0.1,
        )

    # ----- shutdown ---------------------------------------------------------------------------------
    def flush(self, timeout_s: float = 5.0) -> None:
        """Push everything logged so far to the sinks (file and servers). Raises :class:`RobosightError`
        when rerun cannot (a full disk, a sink that stopped)."""
        if not self._closed:
            self._flush(timeout_s)

    def _flush(self, timeout_s: float) -> None:
        try:
            self._rec.flush(timeout_sec=timeout_s)
        except (OSError, RuntimeError) as exc:
            self._sink_failed = True
            where = self.recording_path if self.recording_path is not None else "the viewer"
            raise RobosightError(f"could not write the recording to {where}: {_one_line(exc)}") from None

    def close(self) -> None:
        """Flush the recording, close the file and stop the servers. Safe to call twice. With
        ``keep_serving`` the web viewer stays up (its data is all there) until :meth:`shutdown`."""
        if self._closed:
            return
        self._closed = True
        try:
            self._flush(5.0)
        finally:
            if self.keep_serving and self._proc is not None:
                # Keeps the web viewer up; as written it also swallows a flush error here. Kept as is:
                # moving the return out of `finally` would change behaviour. The file is flushed: moved
                # in now (rerun keeps writing the same file under its new name until shutdown()).
                self._finish_recording()
                return  # noqa: B012
            try:
                if not self._sink_failed:  # rerun 0.41 blocks forever in disconnect() once a file sink failed
                    self._rec.disconnect()
            finally:
                self._stop_process()
                self._finish_recording()

    def _finish_recording(self) -> None:
        """Move the finished temporary recording into place; a failed one, or one without a frame (it would
        hold only the static scene), is removed instead."""
        if self._sink_failed or self.frames_logged == 0:
            self._discard_recording()
            return
        tmp, self._writing = self._writing, None
        if tmp is not None and self.recording_path is not None:
            publish(tmp, self.recording_path, self._overwrite)

    def _discard_recording(self) -> None:
        tmp, self._writing = self._writing, None
        if tmp is not None:
            tmp.unlink(missing_ok=True)

    def shutdown(self) -> None:
        """Stop the servers even with ``keep_serving`` (after :meth:`close`)."""
        self.close()
        try:
            if not self._sink_failed:
                self._rec.disconnect()
        finally:
            self._stop_process()

    def _stop_process(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)

    def __enter__(self) -> ArmViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----- reading a recording back ----------------------------------------------------------------------
@dataclass
class RecordingContents:
    """What :func:`read_recording` found in an ``.rrd`` file, keyed by entity path (no leading ``/``).

    ``transforms[path][frame]``: the 4x4 ``T_parent_entity`` logged at that frame index.
    ``scalars[path][frame]``: the first scalar logged at that frame (e.g. ``joints/q1`` in degrees).
    ``entity_paths``: every entity with data, static included.
    """

    transforms: dict[str, dict[int, NDArray[np.float64]]] = field(default_factory=dict)
    scalars: dict[str, dict[int, float]] = field(default_factory=dict)
    entity_paths: set[str] = field(default_factory=set)

    def T_base_links(self, entity_paths: Sequence[str], frame: int) -> NDArray[np.float64]:
        """Compose the chain ``entity_paths`` (base first) at ``frame`` back into (n+1, 4, 4)."""
        out = np.empty((len(entity_paths), 4, 4))
        acc = np.eye(4)
        for i, p in enumerate(entity_paths):
            acc = self.transforms[p][frame] if i == 0 else acc @ self.transforms[p][frame]
            out[i] = acc
        return out


def _first(cell: Any) -> Any:
    """A component cell is a list (the batch) of values; the viewer logs batches of one."""
    if cell is None or len(cell) == 0:
        return None
    return cell[0]


def read_recording(path: str | Path) -> RecordingContents:
    """Read the transforms and scalars of an ``.rrd`` recording (frame timeline) written by rerun-sdk 0.41.

    Uses ``rerun.chunk.RrdReader(path).stream()`` and each chunk's Arrow record batch. rerun stores
    ``mat3x3`` column-major; this returns ordinary row-major 4x4 arrays. Raises
    :class:`MissingDependencyError` without rerun-sdk and :class:`InputError` for a missing file.
    """
    _rerun()
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise InputError(f"no recording at {p}")
    out = RecordingContents()
    for chunk in RrdReader(str(p)).stream():
        entity = chunk.entity_path.lstrip("/")
        out.entity_paths.add(entity)
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if chunk.is_static or "frame" not in names:
            continue
        frames = batch.column("frame").to_pylist()
        mats = batch.column("Transform3D:mat3x3").to_pylist() if "Transform3D:mat3x3" in names else None
        trans = (
            batch.column("Transform3D:translation").to_pylist()
            if "Transform3D:translation" in names
            else None
        )
        scal = batch.column("Scalars:scalars").to_pylist() if "Scalars:scalars" in names else None
        for row, frame in enumerate(frames):
            if frame is None:
                continue
            m = _first(mats[row]) if mats is not None else None
            t = _first(trans[row]) if trans is not None else None
            if m is not None or t is not None:
                T = np.eye(4)
                if m is not None:
                    T[:3, :3] = np.asarray(m, dtype=np.float64).reshape(3, 3, order="F")
                if t is not None:
                    T[:3, 3] = np.asarray(t, dtype=np.float64)
                out.transforms.setdefault(entity, {})[int(frame)] = T
            s = _first(scal[row]) if scal is not None else None
            if s is not None:
                out.scalars.setdefault(entity, {})[int(frame)] = float(s)
    return out
