"""Rigid bodies carrying several markers (cubes, brackets, planar boards) and their 6-DoF pose.

Frames and units
----------------
* A :class:`MarkerBody` has its own frame, named by ``body.name``. Each marker ``i`` sits at
  ``T_body_marker`` (marker ``i``'s pose in the body frame, metres); the marker frame is the library's
  (origin at the marker centre, x right and y up as printed, z out of the printed face), so marker
  corners are ``T_body_marker @ marker_object_points(marker_length_m)`` (TL, TR, BR, BL).
* **Boards** built by :func:`grid_board_body` and :func:`body_from_opencv_board` use *OpenCV's board
  frame* (OpenCV >= 4.6, unchanged in 5.x): origin at the top-left corner of the board's first marker
  (grid boards) or chessboard (ChArUco), x to the right and **y down** as printed, so **z points into the
  board** (away from a camera that sees its face). That is the frame ``board.getObjPoints()`` and
  ``board.getChessboardCorners()`` are expressed in, so ``T_cam_body`` equals what ``cv2.solvePnP`` on
  those points would return and OpenCV users get no surprises. Each marker's own frame still has z out
  of the printed face: ``T_body_marker`` is a half turn about x (``rpy_deg = [180, 0, 0]``) plus the
  marker centre.
* Poses are ``T_cam_body`` (``to_frame="cam"``, ``from_frame=body.name``): ``p_cam = T_cam_body @ p_body``.
  The camera frame is the library's (x right, y down, z forward). Pixels are distorted pixels of the
  given :class:`~robosight.camera.CameraModel`.

Body files (YAML, :func:`load_body` / :func:`save_body`)::

    format_version: 1
    units: {length: m, angles: deg}
    name: cube
    dictionary: 6x6_250
    marker_length_m: 0.04          # optional default for markers without their own length_m
    markers:
      - {id: 0, length_m: 0.04, xyz_m: [0.0, 0.0, 0.03], rpy_deg: [0.0, 0.0, 0.0]}
      - {id: 1, length_m: 0.04, xyz_m: [0.03, 0.0, 0.0], quat_xyzw: [0.0, 0.7071068, 0.0, 0.7071068]}

``xyz_m`` + ``rpy_deg`` (intrinsic Z-Y-X: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, as
:meth:`Transform.from_rpy`) or ``xyz_m`` + ``quat_xyzw`` give ``T_body_marker``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight import fileformat as ff
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.markers.dictionary import (
    DICTIONARY_NAMES,
    dictionary_size,
    get_dictionary,
)
from robosight.markers.pose import (
    marker_object_points,
)

#: The newest body-file format version this code reads, and the one it writes.
FORMAT_VERSION = 1

#: What ``units`` records in every body file; a file whose ``units`` disagree is rejected.
UNITS: dict[str, str] = {"length": "m", "angles": "deg"}


# Half turn about x: OpenCV's board frame (y down, z into the board) <-> a marker frame (y up, z out).
_FLIP_X = np.diag([1.0, -1.0, -1.0])


# ===================================================================================================
# The body
# ===================================================================================================
@dataclass(frozen=True)
class MarkerBody:
    """A rigid body carrying markers of one dictionary.

    ``markers`` maps marker id -> ``(T_body_marker, marker_length_m)``: the marker's pose in the body frame
    (metres) and the side of its black square (metres, OpenCV's meaning). Transforms may carry frame
    names (``from_frame`` must then be ``f"marker_{id}"``); they are stored as ``T_{name}_marker_{id}``.

    Raises :class:`InputError` on an empty name, an unknown dictionary, no markers, an id outside the
    dictionary, a value that is not a ``(Transform, positive length)`` pair, or mismatched frame names.
    The dictionary is stored under its canonical robosight name (``DICT_6X6_250`` -> ``6x6_250``).
    """

    name: str
    dictionary: str
    markers: Mapping[int, tuple[Transform, float]]
    _ids: NDArray[np.int64] = field(init=False, repr=False, compare=False)
    _corners: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _normals: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _centres: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"body name must be a non-empty string, got {self.name!r}")
        canonical = _dictionary_name(get_dictionary(self.dictionary))
        size = dictionary_size(canonical)
        if not isinstance(self.markers, Mapping) or len(self.markers) == 0:
            raise InputError("a MarkerBody needs at least one marker: {id: (T_body_marker, marker_length_m)}")
        clean: dict[int, tuple[Transform, float]] = {}
        for key in sorted(self.markers, key=lambda k: int(k) if is_int(k) else -1):
            if not is_int(key):
                raise InputError(f"marker ids must be integers, got {key!r}")
            mid = int(key)
            if not 0 <= mid < size:
                raise InputError(f"marker id {mid} is not in dictionary {canonical} (ids 0..{size - 1})")
            value = self.markers[key]
            if not isinstance(value, (tuple, list)) or len(value) != 2 or not isinstance(value[0], Transform):
                raise InputError(f"marker {mid}: expected (T_body_marker: Transform, marker_length_m), got {value!r}")
            T, length = value
            if isinstance(length, bool) or not isinstance(length, (int, float, np.floating, np.integer)):
                raise InputError(f"marker {mid}: marker_length_m must be a number, got {length!r}")
            length = float(length)
            if not (math.isfinite(length) and length > 0):
                raise InputError(f"marker {mid}: marker_length_m must be a positive length in metres, got {length}")
            frame = f"marker_{mid}"
            # The body's own name may differ (dataclasses.replace renames a body); a transform *to* the
            # marker frame, or from another marker's, is the inverse or a mix-up.
            if T.from_frame not in (None, frame) or T.to_frame == frame:
                raise InputError(
                    f"marker {mid}: transform is T_{T.to_frame}_{T.from_frame}, expected "
                    f"T_{self.name}_{frame} (marker frame -> body frame)"
                )
            clean[mid] = (Transform.of_rigid(T.matrix, self.name, frame), length)
        object.__setattr__(self, "dictionary", canonical)
        object.__setattr__(self, "markers", MappingProxyType(clean))
        ids = np.array(list(clean), dtype=np.int64)
        corners = np.stack([T.apply(marker_object_points(L)) for T, L in clean.values()])
        normals = np.stack([T.rotation[:, 2] for T, _ in clean.values()])
        centres = np.stack([T.translation for T, _ in clean.values()])
        for name, arr in (("_ids", ids), ("_corners", corners), ("_normals", normals), ("_centres", centres)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __hash__(self) -> int:
        return hash((self.name, self.dictionary, tuple(self.markers.items())))

    @property
    def ids(self) -> NDArray[np.int64]:
        """The body's marker ids, sorted, (M,)."""
        return self._ids

    def marker_length_m(self, marker_id: int) -> float:
        """Side of marker ``marker_id``'s black square in metres; :class:`InputError` if not on the body."""
        if int(marker_id) not in self.markers:
            self._unknown([marker_id])
        return self.markers[int(marker_id)][1]

    def T_body_marker(self, marker_id: int) -> Transform:
        """Pose of marker ``marker_id`` in the body frame; :class:`InputError` if not on the body."""
        if int(marker_id) not in self.markers:
            self._unknown([marker_id])
        return self.markers[int(marker_id)][0]

    def object_points(self, ids: ArrayLike | None = None) -> NDArray[np.float64]:
        """Corners (N, 4, 3) in the body frame (metres), TL, TR, BR, BL of each marker in ``ids`` (N,).

        ``ids`` defaults to all markers (sorted). Raises :class:`InputError` for an id not on the body.
        """
        if ids is None:
            return self._corners.copy()
        return self._corners[self._index(ids)]

    def normals(self, ids: ArrayLike | None = None) -> NDArray[np.float64]:
        """Unit normals (N, 3) in the body frame of each marker in ``ids`` (N,), default all (sorted): the
        marker's z axis, pointing out of its printed face. :class:`InputError` for an id not on the body."""
        return self._normals.copy() if ids is None else self._normals[self._index(ids)]

    def centres(self, ids: ArrayLike | None = None) -> NDArray[np.float64]:
        """Centres (N, 3) in the body frame (metres) of each marker in ``ids`` (N,), default all (sorted).
        :class:`InputError` for an id not on the body."""
        return self._centres.copy() if ids is None else self._centres[self._index(ids)]

    def contains(self, ids: ArrayLike) -> NDArray[np.bool_]:
        """Which of ``ids`` (N,) are markers of this body, (N,) bool."""
        q = np.asarray(ids, dtype=np.int64).reshape(-1)
        pos = np.clip(np.searchsorted(self._ids, q), 0, len(self._ids) - 1)
        return self._ids[pos] == q

    def _index(self, ids: ArrayLike) -> NDArray[np.intp]:
        q = np.asarray(ids, dtype=np.int64).reshape(-1)
        ok = self.contains(q)
        if not ok.all():
            self._unknown(q[~ok])
        return np.searchsorted(self._ids, q)

    def _unknown(self, ids: Any) -> Any:
        raise InputError(
            f"marker id(s) {sorted({int(i) for i in np.atleast_1d(ids)})} are not on body '{self.name}' "
            f"(its ids: {self._ids.tolist()})"
        )


def is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _dictionary_name(dictionary: cv2.aruco.Dictionary) -> str:
    """The robosight name of an OpenCV dictionary, found by content; :class:`InputError` if none."""
    for name in DICTIONARY_NAMES:
        d = get_dictionary(name)
        if (
            d.markerSize == dictionary.markerSize
            and d.bytesList.shape == dictionary.bytesList.shape
            and np.array_equal(d.bytesList, dictionary.bytesList)
        ):
            return name
    raise InputError(
        "the board's dictionary is not one of robosight's predefined dictionaries "
        f"({', '.join(DICTIONARY_NAMES)}); custom dictionaries are not supported"
    )


# ===================================================================================================
# Constructors for boards
# ===================================================================================================
def grid_board_body(
    dictionary: str,
    cols: int,
    rows: int,
    marker_length_m: float,
    separation_m: float,
    first_id: int = 0,
    name: str | None = None,
) -> MarkerBody:
    """The body of ``cv2.aruco.GridBoard((cols, rows), marker_length_m, separation_m, dict, ids)`` with
    ``ids = first_id, first_id + 1, ...`` row-major from the top-left marker, as OpenCV numbers them.

    Body frame: OpenCV's board frame (origin at the top-left corner of the top-left marker, x right,
    y down, z into the board; see the module docstring), so :meth:`MarkerBody.object_points` equals
    ``board.getObjPoints()`` (which OpenCV stores in float32). ``name`` defaults to ``grid_{cols}x{rows}``.
    Raises :class:`InputError` on non-positive sizes or separation, or ids beyond the dictionary.
    """
    for label, v in (("cols", cols), ("rows", rows)):
        if not is_int(v) or v < 1:
            raise InputError(f"{label} must be a positive integer, got {v!r}")
    if not (isinstance(marker_length_m, numbers.Real) and marker_length_m > 0):
        raise InputError(f"marker_length_m must be a positive length in metres, got {marker_length_m!r}")
    if not (isinstance(separation_m, numbers.Real) and separation_m > 0):
        # As OpenCV: touching markers would have no white border between them to be detected by.
        raise InputError(f"separation_m must be a positive length in metres, got {separation_m!r}")
    if not is_int(first_id) or first_id < 0:
        raise InputError(f"first_id must be an integer >= 0, got {first_id!r}")
    pitch = float(marker_length_m) + float(separation_m)
    half = float(marker_length_m) / 2
    markers = {}
    for r in range(rows):
        for c in range(cols):
            centre = [c * pitch + half, r * pitch + half, 0.0]
            markers[int(first_id) + r * cols + c] = (Transform.from_rt(_FLIP_X, centre), float(marker_length_m))
    return MarkerBody(name or f"grid_{cols}x{rows}", dictionary, markers)


def body_from_opencv_board(board: cv2.aruco.Board, name: str = "board") -> MarkerBody:
    """The :class:`MarkerBody` of any OpenCV board (``Board``, ``GridBoard``, ``CharucoBoard``: its markers).

    The body frame is the board's own (the frame of ``board.getObjPoints()``). OpenCV stores board
    geometry in float32; for ``GridBoard`` and ``CharucoBoard`` the markers are rebuilt from the board's
    parameters (each read back as the shortest decimal with the same float32, so ``0.04`` comes back as
    ``0.04``, not ``0.03999999910593033``) and checked against ``getObjPoints()``. For a general ``Board``
    each marker's pose is fitted to its 4 corners (which need not be coplanar with the other markers'),
    its length is the mean side, and coordinates are the shortest decimals of their float32 values.
    Raises :class:`InputError` if a marker's corners are not a square or the dictionary is not predefined.
    """
    dictionary = _dictionary_name(board.getDictionary())
    ids = [int(i) for i in np.asarray(board.getIds()).reshape(-1)]
    obj = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in board.getObjPoints()]
    if len(ids) != len(obj) or len(ids) == 0:
        raise InputError(f"board has {len(ids)} ids but {len(obj)} markers")
    if any(p.shape != (4, 3) for p in obj):
        raise InputError("every board marker must have 4 corners")
    markers: dict[int, tuple[Transform, float]] = {}
    if isinstance(board, (cv2.aruco.GridBoard, cv2.aruco.CharucoBoard)):
        length = _snap32(board.getMarkerLength())
        if isinstance(board, cv2.aruco.GridBoard):
            cell = length + _snap32(board.getMarkerSeparation())
            offset = length / 2  # marker centre from its cell's top-left corner
        else:
            cell = _snap32(board.getSquareLength())
            offset = cell / 2  # markers sit centred in their squares
        for mid, pts in zip(ids, obj):
            col, row = np.floor(pts[:, :2].mean(axis=0) / cell).astype(int)
            T = Transform.from_rt(_FLIP_X, [col * cell + offset, row * cell + offset, 0.0])
            markers[mid] = (T, length)
    else:
        for mid, pts in zip(ids, obj):
            corners = np.vectorize(_snap32)(pts)
            sides = np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1)
            length = _snap32(sides.mean())
            markers[mid] = (_fit_marker_frame(corners, length), length)
    for mid, pts in zip(ids, obj):
        T, length = markers[mid]
        err = np.abs(T.apply(marker_object_points(length)) - pts).max()
        scale = max(np.abs(pts).max(), length)
        if err > 1e-6 * scale:  # float32 geometry: ~1e-7 relative
            raise InputError(f"board marker {mid}'s corners are not a square (off by {err:.2g} m)")
    return MarkerBody(name, dictionary, markers)


def _snap32(value: float) -> float:
    """The shortest decimal that has the same float32 as ``value`` (undoes OpenCV's float32 storage)."""
    return float(str(np.float32(value)))


def _fit_marker_frame(corners: NDArray[np.float64], length: float) -> Transform:
    """``T_body_marker`` mapping ``marker_object_points(length)`` onto ``corners`` (4, 3) (Kabsch)."""
    model = marker_object_points(length)
    centre = corners.mean(axis=0)
    h = model.T @ (corners - centre)  # model is centred
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    # Snap float32 noise off exact axis-aligned rotations (boards are almost always axis-aligned).
    snapped = np.round(r)
    if np.abs(snapped - r).max() < 1e-6 and abs(np.linalg.det(snapped) - 1) < 1e-12:
        r = snapped
    return Transform.from_rt(r, centre)


# ===================================================================================================
# YAML I/O
# ===================================================================================================
RotationField = Literal["rpy_deg", "quat_xyzw"]

_TOP_FIELDS = ("format_version", "units", "name", "dictionary", "marker_length_m", "description", "markers")
_MARKER_FIELDS = ("id", "length_m", "xyz_m", "rpy_deg", "quat_xyzw")


def load_body(path: str | Path) -> MarkerBody:
    """Read a :class:`MarkerBody` from a YAML body file (format in the module docstring).

    Raises :class:`InputError` if the file does not exist or cannot be read, and
    :class:`~robosight.errors.FileFormatError` naming the field (``markers[2].length_m`` …) when the YAML is
    invalid, a field is missing, unknown, of the wrong type or out of range (duplicate ids, a missing
    length, a rotation that is not 3 angles or a non-zero quaternion, both or neither rotation given),
    the dictionary is unknown, ``units`` disagree with ``{length: m, angles: deg}``, or ``format_version``
    is newer than :data:`FORMAT_VERSION`.
    """
    p, text = ff.read_text_file(path, "body file")
    return body_from_fields(p, ff.load_yaml_mapping(p, text, "body"))


def save_body(body: MarkerBody, path: str | Path, rotation: RotationField = "rpy_deg", overwrite: bool = False) -> Path:
    """Write ``body`` to ``path`` as a YAML body file (atomically; an existing file only with ``overwrite``);
    return the path.

    ``rotation`` picks how marker orientations are written: ``"rpy_deg"`` (readable) or ``"quat_xyzw"``.
    Where roll/pitch/yaw would not reproduce the rotation to 1e-13 (never in practice) a quaternion is
    written for that marker. Numbers are written as :func:`robosight.fileformat.tidy` rounds them, so files
    read ``90.0``, not ``90.00000000000001``. Raises :class:`InputError` on a bad ``rotation``, a missing
    directory or a failed write.
    """
    if not isinstance(body, MarkerBody):
        raise InputError(f"save_body needs a MarkerBody, got {type(body).__name__}")
    markers = [{"id": int(mid), "length_m": ff.tidy(length), **ff.pose_fields(T, rotation)}
               for mid, (T, length) in body.markers.items()]
    data = {"format_version": FORMAT_VERSION, "units": dict(UNITS), "name": body.name,
            "dictionary": body.dictionary, "markers": markers}
    text = ff.dump_yaml(data, "robosight marker body: T_body_marker per marker (xyz_m metres; rpy_deg intrinsic Z-Y-X "
                           "degrees\nor quat_xyzw), marker frame x right / y up as printed / z out of the face; "
                           "length_m = black square.")
    return ff.write_text_atomic(path, text, "body file", overwrite)


def body_from_fields(path: Path, data: dict[str, Any], where: str = "") -> MarkerBody:
    """A :class:`MarkerBody` from the already parsed fields of a body file (``path`` names it in errors,
    ``where`` the fields' own path in it); also used for bodies written inline in an arm file.
    :class:`FileFormatError` on bad fields."""
    f = ff.Fields(path, data, where)
    f.check_keys(_TOP_FIELDS)
    ff.check_version(path, data, FORMAT_VERSION, where=where)
    ff.check_units(path, data, UNITS, where=where)
    name = f.text("name")
    dictionary = _dictionary_field(f)
    default_length = f.positive("marker_length_m") if "marker_length_m" in f else None
    markers: dict[int, tuple[Transform, float]] = {}
    first_seen: dict[int, int] = {}
    for i, entry in enumerate(f.mapping_entries("markers", "markers", _MARKER_FIELDS, nonempty=True)):
        mid = entry.integer("id", 0, dictionary_size(dictionary) - 1, f"an integer id of {dictionary}")
        if mid in first_seen:
            entry.fail("id", f"duplicate id {mid} (also markers[{first_seen[mid]}])")
        first_seen[mid] = i
        if "length_m" in entry or default_length is None:
            if "length_m" not in entry:
                entry.fail("length_m", "missing (and no top-level marker_length_m default)")
            length = entry.positive("length_m")
        else:
            length = default_length
        markers[mid] = (entry.pose(), length)
    return MarkerBody(name, dictionary, markers)


def _dictionary_field(f: ff.Fields) -> str:
    """The canonical name of the ``dictionary`` field's dictionary."""
    dictionary = f.need("dictionary")
    if not isinstance(dictionary, str):
        f.fail("dictionary", f"must be a dictionary name such as '6x6_250', got {dictionary!r}")
    try:
        return _dictionary_name(get_dictionary(dictionary))
    except InputError as exc:
        f.fail("dictionary", str(exc))
