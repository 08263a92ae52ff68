"""Camera intrinsic calibration from chessboard or ChArUco views, honest about what the data determine.

Pipeline: :func:`load_views` (images, folders, video) -> :func:`detect_views` (one :class:`Observation`
per view where the pattern is found) -> optionally :func:`select_views` (blur rejection, greedy coverage
and tilt selection) -> :func:`calibrate` -> :class:`CalibrationResult` (camera, errors, 1-sigma
uncertainties, correlations, outlier views, warnings). :func:`run_calibration` chains them and writes the
camera file and a report.

Conventions
-----------
* Pixels are the library's (OpenCV's): ``(0, 0)`` is the centre of the top-left pixel.
* Board frames are OpenCV's: origin at the first inner corner (chessboard) or at the chessboard's
  top-left outer corner (ChArUco, ``board.getChessboardCorners()``), x along the rows, y down, z into the
  board. Object points are metres (or "squares" when ``square_m=1``).
* **Reprojection RMS** (``rms_px``, ``per_view_rms_px``): ``sqrt(mean_i |e_i|^2)`` over the corners, with
  ``e_i`` the 2-D reprojection error of corner ``i`` — the RMS *point distance*. This is the definition
  of the RMS ``cv2.calibrateCamera`` returns and of its ``perViewErrors`` (``sqrt(||e||^2 / n_points)``
  per view); the per-coordinate RMS (what :mod:`robosight.markers` reports for poses) is smaller by
  ``sqrt(2)`` (``rms_per_coordinate_px``).
* Uncertainties are 1 sigma from the Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` of the full problem
  (intrinsics and every view's pose), with ``sigma^2 = sum |e|^2 / (2 n_points - n_params)``, the same
  estimate OpenCV uses for ``stdDeviationsIntrinsics``. They assume the model is right and the corner
  noise is independent; they are a lower bound on the real error, never an upper one.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import DISTORTION_LENGTHS, CameraModel, save_camera
from robosight.errors import FrameError, InputError, require_int
from robosight.files import atomic_write, check_all_writable
from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES, read_image_gray
from robosight.geometry import Transform

ModelName = Literal["pinhole", "fisheye"]

IMAGE_EXTENSIONS = IMAGE_SUFFIXES  # one list for the whole project (robosight.imagefile)
VIDEO_EXTENSIONS = VIDEO_SUFFIXES

#: Intrinsic parameter names in the order of OpenCV's ``stdDeviationsIntrinsics`` (pinhole).
PINHOLE_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
                       "s1", "s2", "s3", "s4", "tau_x", "tau_y")
#: Fisheye (Kannala-Brandt / OpenCV ``cv2.fisheye``) intrinsic names; skew is fixed at 0.
FISHEYE_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")

#: Coverage grid over the image (columns, rows): a cell is covered when a detected corner falls in it.
COVERAGE_GRID = (8, 6)

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.001)
_CALIB_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-12)


# ====================================================================================================
# Patterns
# ====================================================================================================
def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number (metres), got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive number (metres), got {value!r}")
    return v


@dataclass(frozen=True)
class ChessboardPattern:
    """A chessboard with ``cols`` x ``rows`` *inner* corners and squares ``square_m`` metres wide.

    ``sb=True`` detects with ``cv2.findChessboardCornersSB`` (sector-based, more accurate corners);
    otherwise ``cv2.findChessboardCorners`` refined by ``cv2.cornerSubPix`` in an 11x11 window.
    Raises :class:`InputError` on fewer than 2 corners per side or a non-positive square size.
    """

    cols: int
    rows: int
    square_m: float
    sb: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "cols", require_int("cols (inner corners per row)", self.cols, 2))
        object.__setattr__(self, "rows", require_int("rows (inner corners per column)", self.rows, 2))
        object.__setattr__(self, "square_m", _positive("square_m", self.square_m))

    @property
    def object_points(self) -> NDArray[np.float64]:
        """(cols*rows, 3) corners in the board frame, row-major as OpenCV returns them, metres."""
        g = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([g, np.zeros(len(g))])

    def describe(self) -> str:
        return f"chessboard {self.cols}x{self.rows} inner corners, square {self.square_m:g} m"


@dataclass(frozen=True)
class CharucoPattern:
    """A ChArUco board of ``squares_x`` x ``squares_y`` squares (``square_m``), markers ``marker_m`` wide
    from ``dictionary`` (any name :func:`robosight.markers.get_dictionary` knows). ``legacy_pattern``
    as ``cv2.aruco.CharucoBoard.setLegacyPattern``. Raises :class:`InputError` on bad sizes or an
    unknown dictionary."""

    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float
    dictionary: str = "6x6_250"
    legacy_pattern: bool = False
    min_corners: int = 6

    def __post_init__(self) -> None:
        object.__setattr__(self, "squares_x", require_int("squares_x", self.squares_x, 2))
        object.__setattr__(self, "squares_y", require_int("squares_y", self.squares_y, 2))
        object.__setattr__(self, "square_m", _positive("square_m", self.square_m))
        object.__setattr__(self, "marker_m", _positive("marker_m", self.marker_m))
        if self.marker_m >= self.square_m:
            raise InputError(f"marker_m ({self.marker_m:g}) must be smaller than square_m ({self.square_m:g})")
        self.board()  # fails early on an unknown dictionary

    def board(self) -> cv2.aruco.CharucoBoard:
        from robosight.markers import get_dictionary

        if not isinstance(self.dictionary, str) or not self.dictionary:
            raise InputError(f"dictionary must be a dictionary name, got {self.dictionary!r}")
        try:
            d = get_dictionary(self.dictionary)
        except (KeyError, ValueError, cv2.error) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"unknown marker dictionary '{self.dictionary}' (e.g. 6x6_250, 4x4_50)") from None
        try:
            b = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, d)
        except cv2.error as exc:
            raise InputError(f"cannot build the ChArUco board: {' '.join(str(exc).split())}") from None
        b.setLegacyPattern(bool(self.legacy_pattern))
        return b

    def describe(self) -> str:
        return (f"ChArUco {self.squares_x}x{self.squares_y} squares, square {self.square_m:g} m, "
                f"marker {self.marker_m:g} m, {self.dictionary}")


Pattern = ChessboardPattern | CharucoPattern


# ====================================================================================================
# Views
# ====================================================================================================
@dataclass(frozen=True)
class Observation:
    """One view in which the pattern was found.

    ``object_points`` (N, 3) board frame, metres; ``image_points`` (N, 2) pixels; ``ids`` (N,) ChArUco
    corner ids (None for a chessboard); ``image_size`` (width, height); ``sharpness`` the variance of the
    Laplacian inside the corners' bounding box (grey levels^2)."""

    name: str
    object_points: NDArray[np.float64]
    image_points: NDArray[np.float64]
    image_size: tuple[int, int]
    ids: NDArray[np.int32] | None = None
    sharpness: float = float("nan")

    @property
    def n_points(self) -> int:
        return len(self.image_points)


def _to_gray(image: NDArray) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    if img.ndim != 2:
        raise InputError(f"expected a grey or BGR image, got shape {img.shape}")
    if img.dtype != np.uint8:
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        else:
            raise InputError(f"expected a uint8 image, got {img.dtype}")
    return np.ascontiguousarray(img)


#: How many frames a live camera input ("camera:N") is read for.
LIVE_FRAMES = 600


def load_views(
    inputs: str | Path | Sequence[str | Path],
    every: int = 1,
    skipped: list[tuple[str, str]] | None = None,
) -> Iterator[tuple[str, NDArray[np.uint8]]]:
    """Yield ``(name, grey image)`` from image files, folders of images (sorted by name), video files
    (every ``every``-th frame, named ``video.mp4#frame``) and live cameras given as ``"camera:N"``
    (OpenCV device N; every ``every``-th of the first :data:`LIVE_FRAMES` frames, or until Ctrl-C).

    Unreadable or corrupt images are skipped; when ``skipped`` is a list, ``(name, reason)`` is appended
    to it for each. A path that does not exist, an empty folder or ``every < 1`` raise
    :class:`InputError` before anything is yielded.
    """
    every = require_int("every", every, 1)
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if not items:
        raise InputError("no input images given")
    files: list[Path | int] = []
    for item in items:
        if isinstance(item, str) and item.startswith("camera:"):
            try:
                files.append(int(item.split(":", 1)[1]))
            except ValueError:
                raise InputError(f"live camera inputs look like camera:0, got '{item}'") from None
            continue
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.iterdir()
                           if not q.is_dir() and q.suffix.lower() in IMAGE_EXTENSIONS + VIDEO_EXTENSIONS)
            if not found:
                raise InputError(f"folder {p} holds no images ({', '.join(IMAGE_EXTENSIONS)}) or videos")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"input not found: {p}")
    return _iter_views(files, every, skipped)


def _iter_live(device: int, every: int, skip) -> Iterator[tuple[str, NDArray[np.uint8]]]:
    """Frames of a live camera (not exercised here: this machine has no camera)."""
    cap = cv2.VideoCapture(device)
    if not cap.isOpened():
        raise InputError(f"cannot open camera {device}: is it connected and not in use?")
    try:
        for index in range(LIVE_FRAMES):
            ok, frame = cap.read()
            if not ok or frame is None:
                skip(f"camera{device}#{index:06d}", "camera returned no frame")
                break
            if index % every == 0:
                yield f"camera{device}#{index:06d}", _to_gray(frame)
    except KeyboardInterrupt:  # stop collecting views; calibrate with what was seen
        return
    finally:
        cap.release()


def _iter_views(files: list[Path | int], every: int, skipped: list[tuple[str, str]] | None):
    def skip(name: str, reason: str) -> None:
        if skipped is not None:
            skipped.append((name, reason))

    for p in files:
        if isinstance(p, int):
            yield from _iter_live(p, every, skip)
            continue
        if p.suffix.lower() in VIDEO_EXTENSIONS:
            cap = cv2.VideoCapture(str(p))
            if not cap.isOpened():
                skip(p.name, "cannot open video")
                continue
            try:
                index = 0
                while True:
                    ok, frame = cap.read()
                    if not ok or frame is None:
                        break
                    if index % every == 0:
                        yield f"{p.name}#{index:06d}", _to_gray(frame)
                    index += 1
                if index == 0:
                    skip(p.name, "video has no readable frames")
            finally:
                cap.release()
            continue
        try:
            gray = read_image_gray(p)  # the project's one reader: truncated, corrupt, 16-bit, FIFO refused
        except (FrameError, InputError) as exc:
            skip(p.name, str(exc).replace(f"{p}: ", ""))
            continue
        yield p.name, gray


def _sharpness(gray: NDArray[np.uint8], uv: NDArray[np.float64]) -> float:
    h, w = gray.shape
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 3
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 4
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
    if u1 - u0 < 3 or v1 - v0 < 3:
        return 0.0
    return float(cv2.Laplacian(gray[v0:v1, u0:u1], cv2.CV_64F).var())


def detect_pattern(image: NDArray, pattern: Pattern, name: str = "image") -> Observation | None:
    """Find ``pattern`` in ``image`` (grey or BGR); None if it is not found (ChArUco: fewer than
    ``min_corners`` corners, or all on one line)."""
    gray = _to_gray(image)
    h, w = gray.shape
    if isinstance(pattern, ChessboardPattern):
        size = (pattern.cols, pattern.rows)
        if pattern.sb:
            ok, corners = cv2.findChessboardCornersSB(  # type: ignore[call-overload]
                gray, size, cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
            )
        else:
            ok, corners = cv2.findChessboardCorners(  # type: ignore[call-overload]
                gray, size, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            )
            if ok:
                corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), _SUBPIX_CRITERIA)
        if not ok or corners is None:
            return None
        uv = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        return Observation(name, pattern.object_points, uv, (w, h), None, _sharpness(gray, uv))
    if isinstance(pattern, CharucoPattern):
        board = _charuco_board(pattern)
        detector = cv2.aruco.CharucoDetector(board)
        ch_corners, ch_ids, _, _ = detector.detectBoard(gray)
        if ch_ids is None or len(ch_ids) < max(pattern.min_corners, 4):
            return None
        ids = np.asarray(ch_ids, dtype=np.int32).reshape(-1)
        if board.checkCharucoCornersCollinear(ids):
            return None
        obj = np.asarray(board.getChessboardCorners(), dtype=np.float64)[ids]
        uv = np.asarray(ch_corners, dtype=np.float64).reshape(-1, 2)
        return Observation(name, obj, uv, (w, h), ids, _sharpness(gray, uv))
    raise InputError(f"unknown pattern type {type(pattern).__name__}")


_BOARDS: dict[CharucoPattern, cv2.aruco.CharucoBoard] = {}


def _charuco_board(pattern: CharucoPattern) -> cv2.aruco.CharucoBoard:
    b = _BOARDS.get(pattern)
    if b is None:
        b = pattern.board()
        if len(_BOARDS) > 16:
            _BOARDS.clear()
        _BOARDS[pattern] = b
    return b


def detect_views(
    views: Iterable[tuple[str, NDArray]], pattern: Pattern
) -> tuple[list[Observation], list[tuple[str, bool, str]]]:
    """Detect ``pattern`` in every ``(name, image)``; returns the observations and a log of
    ``(name, found, reason)`` for every view. Views whose size differs from the first view's raise
    :class:`InputError` (one calibration is one camera at one resolution)."""
    observations: list[Observation] = []
    log: list[tuple[str, bool, str]] = []
    size: tuple[int, int] | None = None
    first = ""
    for name, image in views:
        h, w = np.asarray(image).shape[:2]
        if size is None:
            size, first = (w, h), name
        elif (w, h) != size:
            raise InputError(f"{name} is {w}x{h} pixels but {first} is {size[0]}x{size[1]}; "
                             "calibrate one resolution at a time")
        obs = detect_pattern(image, pattern, name)
        if obs is None:
            log.append((name, False, "pattern not found"))
        else:
            observations.append(obs)
            log.append((name, True, f"{obs.n_points} corners"))
    return observations, log


# ====================================================================================================
# Coverage, tilt and view selection
# ====================================================================================================
def _cells(uv: NDArray[np.float64], image_size: tuple[int, int], grid=COVERAGE_GRID) -> set[int]:
    w, h = image_size
    gc, gr = grid
    c = np.clip(((uv[:, 0] + 0.5) / w * gc).astype(int), 0, gc - 1)
    r = np.clip(((uv[:, 1] + 0.5) / h * gr).astype(int), 0, gr - 1)
    return set((r * gc + c).tolist())


def coverage_fraction(observations: Sequence[Observation], image_size: tuple[int, int]) -> float:
    """Share of the :data:`COVERAGE_GRID` cells of the image that hold at least one detected corner."""
    cells: set[int] = set()
    for o in observations:
        cells |= _cells(o.image_points, image_size)
    return len(cells) / (COVERAGE_GRID[0] * COVERAGE_GRID[1])


def tilt_deg(T_cam_board: Transform) -> float:
    """Angle between the board's normal and the line of sight to the board origin, degrees."""
    n = T_cam_board.rotation[:, 2]
    t = T_cam_board.translation
    c = abs(float(n @ t)) / max(float(np.linalg.norm(t)), 1e-12)
    return float(np.degrees(np.arccos(np.clip(c, 0.0, 1.0))))


def _tilt_vector_deg(rvec: NDArray, tvec: NDArray) -> tuple[float, float]:
    """(tilt angle, azimuth of the tilt axis) in degrees, for tilt-variety bookkeeping."""
    R = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    n = R[:, 2] * (1.0 if R[2, 2] < 0 else -1.0)  # normal pointing at the camera
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    los = -t / max(float(np.linalg.norm(t)), 1e-12)
    angle = float(np.degrees(np.arccos(np.clip(n @ los, -1.0, 1.0))))
    d = n - (n @ los) * los
    return angle, float(np.degrees(np.arctan2(d[1], d[0])))


def _initial_poses(observations: Sequence[Observation], image_size: tuple[int, int]):
    """A rough K from homographies (``cv2.initCameraMatrix2D``) and a solvePnP pose per view, or None."""
    sample = list(observations)
    if len(sample) > 40:
        sample = [sample[i] for i in np.linspace(0, len(sample) - 1, 40).astype(int)]
    try:
        K = cv2.initCameraMatrix2D([o.object_points.astype(np.float32) for o in sample],
                                   [o.image_points.astype(np.float32) for o in sample], image_size)
    except cv2.error:
        K = None
    if K is None or not np.all(np.isfinite(K)) or K[0, 0] <= 0:
        w, h = image_size
        K = np.array([[max(w, h), 0, (w - 1) / 2], [0, max(w, h), (h - 1) / 2], [0, 0, 1.0]])
    poses = []
    for o in observations:
        ok, rvec, tvec = cv2.solvePnP(o.object_points, o.image_points, K, None, flags=cv2.SOLVEPNP_IPPE)
        poses.append((rvec, tvec) if ok else None)
    return K, poses


@dataclass(frozen=True)
class ViewDecision:
    name: str
    kept: bool
    reason: str


@dataclass(frozen=True)
class ViewSelection:
    """What :func:`select_views` kept and why. ``blur_threshold`` is in Laplacian-variance units."""

    kept: tuple[Observation, ...]
    decisions: tuple[ViewDecision, ...]
    blur_threshold: float
    median_sharpness: float

    def as_tuples(self) -> list[tuple[str, bool, str]]:
        return [(d.name, d.kept, d.reason) for d in self.decisions]


def select_views(
    observations: Sequence[Observation],
    max_views: int = 40,
    blur_ratio: float = 0.5,
    min_new_cells: int = 1,
    tilt_bin_deg: float = 10.0,
) -> ViewSelection:
    """Pick views for calibration: reject blurred ones, then greedily keep the views that add coverage.

    1. Blur: a view whose sharpness (variance of the Laplacian inside the pattern's bounding box) is
       below ``blur_ratio`` x the median sharpness of all detected views is rejected.
    2. Greedy: repeatedly keep the view that adds the most new image cells (:data:`COVERAGE_GRID`) plus
       3 x the new (tilt magnitude, tilt direction) bins it fills (tilts from a rough solvePnP, bins of
       ``tilt_bin_deg`` and 45 degrees of azimuth); stop when no view adds anything or ``max_views`` are
       kept. Ties go to the sharper view.
    """
    max_views = require_int("max_views", max_views, 1)
    obs = list(observations)
    if not obs:
        return ViewSelection((), (), float("nan"), float("nan"))
    size = obs[0].image_size
    sharp = np.array([o.sharpness for o in obs])
    med = float(np.median(sharp))
    thr = blur_ratio * med
    reasons: dict[int, tuple[bool, str]] = {}
    candidates = []
    for i, s in enumerate(sharp):
        if s < thr:
            reasons[i] = (False, f"blurred: sharpness {s:.0f} < {thr:.0f} ({blur_ratio:g} x median {med:.0f})")
        else:
            candidates.append(i)
    _, poses = _initial_poses([obs[i] for i in candidates], size)
    cells = {i: _cells(obs[i].image_points, size) for i in candidates}
    tilt_bins: dict[int, set[tuple[int, int]]] = {}
    for i, pose in zip(candidates, poses):
        if pose is None:
            tilt_bins[i] = set()
            continue
        a, az = _tilt_vector_deg(*pose)
        mag = int(a // tilt_bin_deg)
        tilt_bins[i] = {(0, 0)} if mag == 0 else {(mag, int(((az + 180.0) % 360.0) // 45.0))}
    covered: set[int] = set()
    tilts: set[tuple[int, int]] = set()
    remaining = list(candidates)
    kept: list[int] = []
    while remaining and len(kept) < max_views:
        gains = [(len(cells[i] - covered) + 3 * len(tilt_bins[i] - tilts), sharp[i], i) for i in remaining]
        gain, _, best = max(gains)
        if gain < min_new_cells:
            break
        new_c, new_t = len(cells[best] - covered), len(tilt_bins[best] - tilts)
        covered |= cells[best]
        tilts |= tilt_bins[best]
        kept.append(best)
        remaining.remove(best)
        reasons[best] = (True, f"adds {new_c} image cells, {new_t} tilt bins")
    for i in remaining:
        if len(kept) >= max_views:
            reasons[i] = (False, f"max_views={max_views} reached")
        else:
            reasons[i] = (False, "adds no new image cells or tilt")
    decisions = tuple(ViewDecision(o.name, *reasons[i]) for i, o in enumerate(obs))
    kept_sorted = sorted(kept)
    return ViewSelection(tuple(obs[i] for i in kept_sorted), decisions, thr, med)


# ====================================================================================================
# Solve
# ====================================================================================================
@dataclass(frozen=True)
class ViewResult:
    """One view after calibration. ``used``: part of the final solve (False if rejected as an outlier;
    its pose and error are then from solvePnP with the final camera). ``rms_px``: RMS point distance."""

    name: str
    rms_px: float
    n_points: int
    T_cam_board: Transform
    tilt_deg: float
    outlier: bool
    used: bool


@dataclass(frozen=True)
class CalibrationResult:
    """A calibrated camera and everything needed to judge it.

    * ``camera``: the :class:`CameraModel`.
    * ``rms_px``: reprojection RMS point distance over every corner of the used views (OpenCV's
      definition); ``rms_per_coordinate_px`` is ``rms_px / sqrt(2)``.
    * ``views``: one :class:`ViewResult` per input observation (same order), outliers flagged.
    * ``std``: 1-sigma uncertainty of each free intrinsic, pixels (focal, centre) or dimensionless;
      ``covariance``/``correlation``: their Gauss-Newton covariance (our own computation, from the
      ``projectPoints`` Jacobians; its square-root diagonal agrees with OpenCV's
      ``stdDeviationsIntrinsics``) and correlation matrix, rows/columns named by ``param_names``.
    * ``warnings``: plain-language problems; ``ill_conditioned``: True when the data do not determine
      the intrinsics (large focal uncertainty, focal length trading off against distortion).
    * ``opencv_per_view_errors``, ``opencv_std``: OpenCV's ``perViewErrors`` and
      ``stdDeviationsIntrinsics`` of the final solve (pinhole), for reference only.
    """

    camera: CameraModel
    rms_px: float
    views: tuple[ViewResult, ...]
    std: dict[str, float]
    param_names: tuple[str, ...]
    correlation: NDArray[np.float64]
    covariance: NDArray[np.float64]
    warnings: tuple[str, ...]
    ill_conditioned: bool
    coverage: float
    max_tilt_deg: float
    model: str
    n_dist: int
    flags: int
    removed: tuple[str, ...] = ()
    opencv_per_view_errors: NDArray[np.float64] | None = None
    opencv_std: dict[str, float] | None = None
    k3_check: dict[str, float] | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def rms_per_coordinate_px(self) -> float:
        return self.rms_px / np.sqrt(2.0)

    @property
    def per_view_rms_px(self) -> NDArray[np.float64]:
        return np.array([v.rms_px for v in self.views])

    @property
    def view_names(self) -> list[str]:
        return [v.name for v in self.views]

    @property
    def outliers(self) -> list[str]:
        return [v.name for v in self.views if v.outlier]

    @property
    def worst_view(self) -> str:
        return max(self.views, key=lambda v: v.rms_px).name

    @property
    def n_views_used(self) -> int:
        return sum(v.used for v in self.views)


_N_DIST_FLAGS = {
    0: cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    4: cv2.CALIB_FIX_K3,
    5: 0,
    8: cv2.CALIB_RATIONAL_MODEL,
    12: cv2.CALIB_RATIONAL_MODEL | cv2.CALIB_THIN_PRISM_MODEL,
    14: cv2.CALIB_RATIONAL_MODEL | cv2.CALIB_THIN_PRISM_MODEL | cv2.CALIB_TILTED_MODEL,
}


def _min_views(model: str, n_dist: int) -> int:
    if model == "fisheye":
        return 10
    return {0: 6, 4: 10, 5: 10, 8: 15, 12: 20, 14: 20}[n_dist]


def _solve(obs: Sequence[Observation], size, model: str, n_dist: int, flags: int):
    """One solve -> (rms, K, dist(n_dist), rvecs, tvecs, opencv std or None, opencv per-view or None)."""
    objs = [o.object_points.astype(np.float32).reshape(-1, 1, 3) for o in obs]
    imgs = [o.image_points.astype(np.float32).reshape(-1, 1, 2) for o in obs]
    try:
        if model == "fisheye":
            f = flags | cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
            rms, K, D, rv, tv = cv2.fisheye.calibrate(  # type: ignore[call-overload]
                [x.astype(np.float64) for x in objs], [x.astype(np.float64) for x in imgs], size,
                None, None, flags=f, criteria=_CALIB_CRITERIA)
            return rms, K, D.reshape(-1)[:4], rv, tv, None, None
        f = flags | _N_DIST_FLAGS[n_dist]
        out = cv2.calibrateCameraExtended(  # type: ignore[call-overload]
            objs, imgs, size, None, None, flags=f, criteria=_CALIB_CRITERIA)
    except cv2.error as exc:
        raise InputError(f"calibration failed in OpenCV ({' '.join(str(exc).split())[-200:]}); "
                         "check the views (enough, sharp, tilted) and the pattern size") from None
    rms, K, D, rv, tv, std_int, _, per_view = out
    d = np.zeros(max(n_dist, 0)) if n_dist == 0 else np.asarray(D, dtype=np.float64).reshape(-1)[:n_dist]
    return rms, K, d, rv, tv, np.asarray(std_int).reshape(-1), np.asarray(per_view).reshape(-1)


def _project(obs: Observation, rvec, tvec, K, dist, model: str, jac: bool = False):
    if model == "fisheye":
        uv, J = cv2.fisheye.projectPoints(obs.object_points.reshape(-1, 1, 3), np.asarray(rvec, float),
                                          np.asarray(tvec, float), K, dist)
    else:
        uv, J = cv2.projectPoints(obs.object_points, np.asarray(rvec, float), np.asarray(tvec, float), K,
                                  dist if len(dist) else np.zeros(4))
    return (uv.reshape(-1, 2), J) if jac else uv.reshape(-1, 2)


def _view_rms(obs: Observation, rvec, tvec, K, dist, model: str) -> float:
    e = _project(obs, rvec, tvec, K, dist, model) - obs.image_points
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def _free_params(model: str, n_dist: int, flags: int, std_cv: NDArray | None) -> list[int]:
    """Indices (into the model's parameter-name list) of the intrinsics the solve estimated."""
    if model == "fisheye":
        return list(range(8))
    if std_cv is not None and std_cv.size >= 4 + n_dist:
        return [i for i in range(4 + n_dist) if std_cv[i] > 0]
    return list(range(4 + n_dist))


def _covariance(obs, rvecs, tvecs, K, dist, model: str, free: list[int]):
    """Gauss-Newton covariance of the free intrinsics, extrinsics eliminated by the Schur complement.

    Returns (cov (p, p), sigma^2). Jacobian columns from ``projectPoints``: pinhole
    ``[r(3), t(3), fx, fy, cx, cy, dist(n)]``; fisheye ``[fx, fy, cx, cy, k1..k4, r(3), t(3), skew]``.
    """
    p = len(free)
    A = np.zeros((p, p))
    S = np.zeros((p, p))
    sse = 0.0
    n_res = 0
    for o, rv, tv in zip(obs, rvecs, tvecs):
        uv, J = _project(o, rv, tv, K, dist, model, jac=True)
        J = np.asarray(J, dtype=np.float64)
        if model == "fisheye":
            Ji = J[:, :8][:, free]
            Je = J[:, 8:14]
        else:
            Ji = J[:, 6:][:, free]
            Je = J[:, :6]
        sse += float(np.sum((uv - o.image_points) ** 2))
        n_res += 2 * o.n_points
        A += Ji.T @ Ji
        B = Ji.T @ Je
        C = Je.T @ Je
        S += B @ np.linalg.solve(C + 1e-12 * np.eye(6), B.T)
    dof = max(n_res - p - 6 * len(obs), 1)
    s2 = sse / dof
    info = A - S
    try:
        cov = np.linalg.inv(info) * s2
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(info) * s2
    return cov, s2


def _robust_outliers(rms: NDArray[np.float64], ratio: float, min_px: float, z: float) -> NDArray[np.bool_]:
    med = float(np.median(rms))
    mad = float(np.median(np.abs(rms - med))) * 1.4826
    big = rms > min_px
    by_ratio = rms > ratio * med
    by_z = (rms - med) / max(mad, 1e-9) > z
    return big & (by_ratio | by_z)


def calibrate(
    observations: Sequence[Observation],
    image_size: tuple[int, int] | None = None,
    model: ModelName = "pinhole",
    n_dist: int | None = None,
    flags: int = 0,
    reject_outliers: bool = False,
    outlier_ratio: float = 2.0,
    outlier_min_px: float = 0.5,
    outlier_z: float = 5.0,
    check_k3: bool = True,
) -> CalibrationResult:
    """Calibrate intrinsics from ``observations`` (at least 3 views).

    ``model``: ``"pinhole"`` (``cv2.calibrateCameraExtended``; ``n_dist`` 0, 4, 5 (default), 8, 12 or
    14 coefficients in OpenCV's order) or ``"fisheye"`` (``cv2.fisheye.calibrate``, 4 coefficients).
    ``flags``: extra OpenCV calibration flags (``cv2.CALIB_*`` / ``cv2.fisheye.CALIB_*``).

    A view is an *outlier* when its RMS exceeds ``outlier_min_px`` and either ``outlier_ratio`` x the
    median view RMS or a robust z-score (median/MAD) of ``outlier_z``. With ``reject_outliers`` the
    outliers are removed and the camera re-solved, repeatedly (at most 3 rounds, never below 3 views).

    Raises :class:`InputError` on too few views, an unknown model or distortion length, views of
    different sizes, or a solve that fails.
    """
    obs = list(observations)
    if model not in ("pinhole", "fisheye"):
        raise InputError(f"unknown camera model '{model}' (pinhole or fisheye)")
    if n_dist is None:
        n_dist = 5 if model == "pinhole" else 4
    if isinstance(n_dist, bool) or n_dist not in DISTORTION_LENGTHS[model]:
        raise InputError(f"n_dist={n_dist!r} is not valid for the {model} model "
                         f"(valid: {DISTORTION_LENGTHS[model]})")
    if len(obs) < 3:
        raise InputError(f"calibration needs at least 3 views with the pattern, got {len(obs)}")
    if image_size is None:
        image_size = obs[0].image_size
    size = (int(image_size[0]), int(image_size[1]))
    if size[0] <= 0 or size[1] <= 0:
        raise InputError(f"image_size must be positive (width, height), got {image_size!r}")
    for o in obs:
        if o.image_size != size:
            raise InputError(f"view {o.name} is {o.image_size[0]}x{o.image_size[1]}, expected {size[0]}x{size[1]}")
        if o.n_points < 4:
            raise InputError(f"view {o.name} has {o.n_points} corners; at least 4 are needed")

    active = list(range(len(obs)))
    removed: list[str] = []
    for _round in range(4):
        sub = [obs[i] for i in active]
        rms, K, dist, rvecs, tvecs, std_cv, per_view_cv = _solve(sub, size, model, n_dist, flags)
        view_rms = np.array([_view_rms(o, r, t, K, dist, model) for o, r, t in zip(sub, rvecs, tvecs)])
        out = _robust_outliers(view_rms, outlier_ratio, outlier_min_px, outlier_z)
        if not reject_outliers or not out.any() or _round == 3 or len(active) - out.sum() < 3:
            break
        removed.extend(obs[active[j]].name for j in np.flatnonzero(out))
        active = [a for a, o in zip(active, out) if not o]

    camera = CameraModel(np.asarray(K, dtype=np.float64), np.asarray(dist, dtype=np.float64),
                         size[0], size[1], model)
    names = FISHEYE_PARAM_NAMES if model == "fisheye" else PINHOLE_PARAM_NAMES
    free = _free_params(model, n_dist, flags, std_cv)
    cov, _ = _covariance(sub, rvecs, tvecs, camera.K, camera.dist, model, free)
    sig = np.sqrt(np.clip(np.diag(cov), 0, None))
    param_names = tuple(names[i] for i in free)
    # Our own figures, not OpenCV's stdDeviationsIntrinsics: they agree on well-posed data (tested), but
    # on a degenerate set (e.g. all views fronto-parallel) OpenCV's came out at 0.03 px for an fx that is
    # not determined at all, where the Schur-complement covariance says thousands of pixels.
    std = {n: float(s) for n, s in zip(param_names, sig)}
    opencv_std = {names[i]: float(std_cv[i]) for i in free} if std_cv is not None else None
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sig, sig)

    # Per-view results for every input observation; rejected views get a pose from solvePnP.
    used = set(active)
    pose_of = {a: (rvecs[j], tvecs[j]) for j, a in enumerate(active)}
    views: list[ViewResult] = []
    rms_all = []
    for i, o in enumerate(obs):
        if i in pose_of:
            rv, tv = pose_of[i]
        else:
            rv, tv = _pnp(o, camera)
        r = _view_rms(o, rv, tv, camera.K, camera.dist, model)
        rms_all.append(r)
        T = Transform.from_rvec_tvec(np.asarray(rv).reshape(3), np.asarray(tv).reshape(3), "camera", "board")
        views.append(ViewResult(o.name, r, o.n_points, T, tilt_deg(T), False, i in used))
    rms_arr = np.array(rms_all)
    used_mask = np.array([v.used for v in views])
    med_used = float(np.median(rms_arr[used_mask]))
    mad = float(np.median(np.abs(rms_arr[used_mask] - med_used))) * 1.4826
    flag = (rms_arr > outlier_min_px) & (
        (rms_arr > outlier_ratio * med_used) | ((rms_arr - med_used) / max(mad, 1e-9) > outlier_z))
    views = [ViewResult(v.name, v.rms_px, v.n_points, v.T_cam_board, v.tilt_deg, bool(f), v.used)
             for v, f in zip(views, flag)]
    sse = sum(v.rms_px**2 * v.n_points for v in views if v.used)
    n_pts = sum(v.n_points for v in views if v.used)
    rms_px = float(np.sqrt(sse / n_pts))

    used_obs = [obs[i] for i in active]
    coverage = coverage_fraction(used_obs, size)
    max_tilt = max(v.tilt_deg for v in views if v.used)

    warnings: list[str] = []
    ill = False
    n_used = len(active)
    need = _min_views(model, n_dist)
    if n_used < need:
        warnings.append(f"too few views: {n_used} used, at least {need} recommended for the {model} "
                        f"model with {n_dist} distortion terms")
    if coverage < 0.5:
        warnings.append(f"poor coverage: corners fall in only {100 * coverage:.0f}% of the image "
                        f"({COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells); move the board into the corners "
                        "and edges of the image")
    if max_tilt < 20.0:
        warnings.append(f"too little tilt: the board is never tilted more than {max_tilt:.0f} deg to the "
                        "line of sight; focal length and distance cannot be told apart; tilt it 30-45 deg")
    for p in ("fx", "fy"):
        if p in std:
            rel = std[p] / (camera.fx if p == "fx" else camera.fy)
            if rel > 0.01:
                ill = True
                warnings.append(f"{p} is poorly determined: 1-sigma {std[p]:.1f} px = {100 * rel:.1f}% "
                                f"of {p} (want < 1%)")
    # Focal length vs distortion trade-offs from the correlation matrix.
    idx = {n: i for i, n in enumerate(param_names)}
    for a in ("fx", "fy", "cx", "cy"):
        for b in ("k1", "k2", "k3"):
            if a in idx and b in idx:
                c = corr[idx[a], idx[b]]
                if np.isfinite(c) and abs(c) > 0.95:
                    ill = True
                    warnings.append(f"{a} and {b} trade off (correlation {c:+.3f}): the views do not "
                                    "separate them")
    k3 = None
    if (check_k3 and model == "pinhole" and n_dist >= 5 and "k3" in idx and not flags & cv2.CALIB_FIX_K3):
        rms3, K3, *_ = _solve(used_obs, size, model, n_dist, flags | cv2.CALIB_FIX_K3)
        dfx = (K3[0, 0] - camera.fx) / camera.fx
        drms = (rms3 - rms) / max(rms, 1e-12)
        k3 = {"fx_fixed_k3": float(K3[0, 0]), "fy_fixed_k3": float(K3[1, 1]), "rms_fixed_k3": float(rms3),
              "fx_change": float(dfx), "rms_change": float(drms)}
        if abs(dfx) > 0.02 and drms < 0.10:
            ill = True
            warnings.append(f"focal length trades off against k3: fixing k3 moves fx from {camera.fx:.1f} to "
                            f"{K3[0, 0]:.1f} px ({100 * dfx:+.1f}%) while the RMS changes only "
                            f"{100 * drms:+.1f}%; the data do not determine fx")
    bad = [v.name for v in views if v.outlier and v.used]
    if bad:
        warnings.append(f"outlier views (RMS > {outlier_ratio:g}x median and > {outlier_min_px:g} px): "
                        f"{', '.join(bad)}; consider reject_outliers=True")
    if removed:
        warnings.append(f"removed as outliers and re-solved without: {', '.join(removed)}")
    return CalibrationResult(
        camera=camera, rms_px=rms_px, views=tuple(views), std=std, param_names=param_names,
        correlation=corr, covariance=cov, warnings=tuple(warnings), ill_conditioned=ill, coverage=coverage,
        max_tilt_deg=max_tilt, model=model, n_dist=n_dist, flags=flags, removed=tuple(removed),
        opencv_per_view_errors=per_view_cv, opencv_std=opencv_std, k3_check=k3,
    )


def _pnp(o: Observation, camera: CameraModel):
    if camera.model == "fisheye":
        xy = camera.normalize(o.image_points)
        ok, rv, tv = cv2.solvePnP(o.object_points, xy, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
    else:
        ok, rv, tv = cv2.solvePnP(o.object_points, o.image_points, camera.K, camera._dist_for_cv(),
                                  flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return np.zeros(3), np.array([0.0, 0.0, 1.0])
    return rv, tv


# ====================================================================================================
# Top level
# ====================================================================================================
def run_calibration(
    inputs: str | Path | Sequence[str | Path],
    pattern: Literal["chessboard", "charuco"] = "chessboard",
    cols: int = 9,
    rows: int = 6,
    square_m: float = 1.0,
    marker_m: float | None = None,
    dictionary: str | None = None,
    model: ModelName = "pinhole",
    n_dist: int | None = None,
    every: int = 1,
    max_views: int | None = None,
    reject_outliers: bool = False,
    out_path: str | Path | None = None,
    report_dir: str | Path | None = None,
    flavour: str = "opencv",
    sb: bool = False,
    select: bool | None = None,
    flags: int = 0,
    overwrite: bool = False,
) -> CalibrationResult:
    """Detect, select, calibrate, save and report in one call (what ``robosight calibrate`` runs).

    ``pattern="chessboard"``: ``cols`` x ``rows`` inner corners; ``"charuco"``: ``cols`` x ``rows``
    squares (``squares_x`` x ``squares_y``) with ``marker_m`` markers of ``dictionary`` (default
    ``6x6_250``). ``select`` (default: only when an input is a video, or ``max_views`` is given) runs
    :func:`select_views`. The camera is written to ``out_path`` with :func:`robosight.camera.save_camera`
    (``flavour``), the report (``report.md`` and PNGs) into ``report_dir``. Every output is checked
    before any image is read (existing files refused unless ``overwrite``) and written atomically.

    Raises :class:`InputError` when the pattern is found in no image, on bad sizes or an unknown
    dictionary.
    """
    from robosight.calib.report import report_markdown, save_report_images

    spec: Pattern
    if pattern == "chessboard":
        spec = ChessboardPattern(cols, rows, square_m, sb=sb)
    elif pattern == "charuco":
        if marker_m is None:
            raise InputError("a ChArUco board needs marker_m (the marker side, metres)")
        spec = CharucoPattern(cols, rows, square_m, marker_m, dictionary or "6x6_250")
    else:
        raise InputError(f"unknown pattern '{pattern}' (chessboard or charuco)")
    if flavour not in ("opencv", "ros", "json"):
        raise InputError(f"unknown camera file flavour '{flavour}' (opencv, ros or json)")
    report_files = [Path(report_dir) / n for n in ("report.md", "coverage.png", "view_errors.png")] if report_dir else []
    check_all_writable(([Path(out_path)] if out_path is not None else []) + report_files, overwrite, make_parents=True)
    skipped: list[tuple[str, str]] = []
    views = load_views(inputs, every=every, skipped=skipped)
    observations, log = detect_views(views, spec)
    n_images = len(log)
    if not observations:
        hint = ("check cols and rows (the inner corners across and down)" if pattern == "chessboard"
                else "check cols and rows (the squares across and down), the dictionary and marker_m")
        extra = f" ({len(skipped)} more could not be read)" if skipped else ""
        raise InputError(f"pattern not found in any of {n_images} images{extra}: {hint}")
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    is_video = any(Path(p).suffix.lower() in VIDEO_EXTENSIONS for p in items)
    selection = None
    if select if select is not None else (is_video or max_views is not None):
        selection = select_views(observations, max_views=max_views or 40)
        observations = list(selection.kept)
    result = calibrate(observations, None, model=model, n_dist=n_dist, flags=flags,
                       reject_outliers=reject_outliers)
    notes = [f"pattern: {spec.describe()}", (f"images read: {n_images}, pattern found in "
             f"{sum(f for _, f, _ in log)}")]
    notes += [f"skipped {name}: {why}" for name, why in skipped]
    notes += [f"no pattern in {name}" for name, found, _ in log if not found]
    result = _with_notes(result, notes)
    if out_path is not None:
        save_camera(result.camera, out_path, flavour=flavour, overwrite=overwrite)  # type: ignore[arg-type, call-arg]
    if report_dir is not None:
        d = Path(report_dir)
        atomic_write(d / "report.md", report_markdown(result, selection), overwrite, make_parents=True)
        save_report_images(result, observations, d, overwrite)
    return result


def _with_notes(result: CalibrationResult, notes: list[str]) -> CalibrationResult:
    from dataclasses import replace

    return replace(result, notes=tuple(result.notes) + tuple(notes))
