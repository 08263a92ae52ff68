"""Robot pose files: :func:`load_robot_poses` reads ``T_base_gripper`` per pose from CSV or YAML.

The file formats are described in the :mod:`robosight.calib.handeye` package docstring.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from robosight.errors import FileFormatError, InputError
from robosight.fileformat import Fields, check_units, load_yaml, read_text_file
from robosight.geometry import Transform

# ===================================================================================================
# Robot pose files
# ===================================================================================================
LengthUnit = Literal["m", "mm"]
RotationFormat = Literal["quat_xyzw", "rotvec", "rpy_deg", "rpy_rad"]

_LENGTH_SCALE = {"m": 1.0, "mm": 1e-3}
_CSV_ROTATION_COLUMNS: dict[str, tuple[str, ...]] = {
    "quat_xyzw": ("qx", "qy", "qz", "qw"),
    "rotvec": ("rx", "ry", "rz"),
    "rpy_deg": ("roll", "pitch", "yaw"),
    "rpy_rad": ("roll", "pitch", "yaw"),
}
_QUAT_NORM_TOL = 1e-2  # |norm - 1| up to this is rounding in a printed quaternion; beyond it, a wrong value


@dataclass(frozen=True)
class RobotPoses:
    """Robot poses ``T_base_gripper`` read from a file, with the optional image name of each."""

    transforms: tuple[Transform, ...]
    names: tuple[str | None, ...]
    path: str | None = None

    def __len__(self) -> int:
        return len(self.transforms)

    def __getitem__(self, i: int) -> Transform:
        return self.transforms[i]

    def __iter__(self) -> Iterator[Transform]:
        return iter(self.transforms)


def load_robot_poses(
    path: str | Path,
    unit: LengthUnit | None = None,
    rotation: RotationFormat | None = None,
) -> RobotPoses:
    """Read robot poses ``T_base_gripper`` from a CSV or YAML file (formats in the package docstring).

    ``unit``: the length unit of the file's positions; for CSV it defaults to metres, for YAML it comes
    from the file's ``units`` (giving a different one here is an error). ``rotation``: which rotation
    columns or field to read; None picks the one present (an error if the columns are ambiguous, e.g.
    ``roll,pitch,yaw`` in a CSV without saying ``rpy_deg`` or ``rpy_rad``). Quaternions within 1% of unit
    norm are normalised. Returns :class:`RobotPoses` (``T_base_gripper`` in metres, named ``base``/``gripper``).

    Raises :class:`InputError` for a missing file or a bad ``unit``/``rotation`` argument, and
    :class:`FileFormatError` naming the row (``row 3``) for malformed rows: a wrong number of values, a
    non-numeric or non-finite value, a quaternion far from unit norm, a missing column or field, an
    unknown unit in the file, or no poses at all.
    """
    if unit is not None and unit not in _LENGTH_SCALE:
        raise InputError(f"unknown length unit '{unit}' (valid: m, mm)")
    if rotation is not None and rotation not in _CSV_ROTATION_COLUMNS:
        raise InputError(f"unknown rotation format '{rotation}' (valid: {', '.join(_CSV_ROTATION_COLUMNS)})")
    p, text = read_text_file(path, "robot pose file")
    if p.suffix.lower() in (".yaml", ".yml"):
        return _load_yaml_poses(p, text, unit, rotation)
    if p.suffix.lower() in (".csv", ".txt"):
        return _load_csv_poses(p, text, unit, rotation)
    raise InputError(f"robot pose file {p}: unknown extension '{p.suffix}' (use .csv or .yaml)")


def _pose_from_values(p: Path, where: str, xyz, rot, kind: str, scale: float, deg: bool) -> Transform:
    xyz = np.asarray(xyz, dtype=np.float64) * scale
    rot = np.asarray(rot, dtype=np.float64)
    if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(rot))):
        raise FileFormatError(p, where, "values must be finite numbers")
    if kind == "quat_xyzw":
        norm = float(np.linalg.norm(rot))
        if abs(norm - 1.0) > _QUAT_NORM_TOL:
            raise FileFormatError(
                p, where, f"quaternion (x, y, z, w) has norm {norm:.4g}, not 1 (is it a quaternion? in x, y, z, w order?)"
            )
        R = Rotation.from_quat(rot / norm).as_matrix()
    elif kind == "rotvec":
        R = Rotation.from_rotvec(np.radians(rot) if deg else rot).as_matrix()
    else:  # rpy: intrinsic Z-Y-X, R = Rz(yaw) Ry(pitch) Rx(roll)
        roll, pitch, yaw = np.radians(rot) if deg else rot
        R = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    return Transform.from_rt(R, xyz, "base", "gripper")


def _load_csv_poses(p: Path, text: str, unit, rotation) -> RobotPoses:
    rows = [r for r in csv.reader(text.splitlines()) if r and not (len(r) == 1 and not r[0].strip())]
    rows = [r for r in rows if not r[0].lstrip().startswith("#")]
    if not rows:
        raise FileFormatError(p, None, "empty file: expected a header row (x,y,z,...) and one row per pose")
    header = [h.strip().lower() for h in rows[0]]
    if len(set(header)) != len(header):
        raise FileFormatError(p, "header", f"duplicate column names in {rows[0]}")
    for c in ("x", "y", "z"):
        if c not in header:
            raise FileFormatError(p, "header", f"missing column '{c}' (header: {','.join(rows[0])})")
    present = [k for k, cols in _CSV_ROTATION_COLUMNS.items() if all(c in header for c in cols)]
    if rotation is None:
        groups = {_CSV_ROTATION_COLUMNS[k] for k in present}
        if not groups:
            raise FileFormatError(
                p, "header", "no rotation columns: expected qx,qy,qz,qw or rx,ry,rz or roll,pitch,yaw"
            )
        if len(groups) > 1:
            raise FileFormatError(p, "header", "several rotation column groups; pass rotation= to pick one")
        if present[0] in ("rpy_deg", "rpy_rad"):
            raise FileFormatError(
                p, "header", "roll,pitch,yaw columns: pass rotation='rpy_deg' or 'rpy_rad' to say their unit"
            )
        rotation = present[0]
    elif rotation not in present:
        raise FileFormatError(
            p, "header", f"rotation='{rotation}' needs columns {','.join(_CSV_ROTATION_COLUMNS[rotation])}"
        )
    name_col = next((header.index(c) for c in ("name", "image") if c in header), None)
    idx_xyz = [header.index(c) for c in ("x", "y", "z")]
    idx_rot = [header.index(c) for c in _CSV_ROTATION_COLUMNS[rotation]]
    scale = _LENGTH_SCALE[unit or "m"]
    poses, names = [], []
    for k, row in enumerate(rows[1:], start=1):
        where = f"row {k}"
        if len(row) != len(header):
            raise FileFormatError(p, where, f"{len(row)} values but the header has {len(header)} columns")
        try:
            xyz = [float(row[i]) for i in idx_xyz]
            rot = [float(row[i]) for i in idx_rot]
        except ValueError:
            bad = next(header[i] for i in idx_xyz + idx_rot if not _is_float(row[i]))
            raise FileFormatError(p, where, f"column '{bad}' is not a number: {row[header.index(bad)]!r}") from None
        poses.append(_pose_from_values(p, where, xyz, rot, rotation, scale, rotation == "rpy_deg"))
        names.append(row[name_col].strip() or None if name_col is not None else None)
    if not poses:
        raise FileFormatError(p, None, "no poses: the file has a header but no data rows")
    return RobotPoses(tuple(poses), tuple(names), str(p))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


_YAML_ROTATIONS = ("quat_xyzw", "rotvec", "rpy")


def _load_yaml_poses(p: Path, text: str, unit, rotation) -> RobotPoses:
    data = load_yaml(p, text)
    if isinstance(data, dict):
        if "poses" not in data:
            raise FileFormatError(p, "poses", "missing: expected a list of {xyz, quat_xyzw | rotvec | rpy}")
        entries = data["poses"]
    else:
        data, entries = {}, data
    default = unit or "m"
    units = check_units(p, data, {"length": (default, *(u for u in _LENGTH_SCALE if u != default)),
                                  "angles": ("rad", "deg")})
    length = units["length"]
    if unit is not None and unit != length:
        raise InputError(f"{p}: unit='{unit}' given but the file says units.length: {length}")
    if not isinstance(entries, list) or not entries:
        raise FileFormatError(p, "poses", "expected a non-empty list of pose entries")
    want = None
    if rotation is not None:
        want = "rpy" if rotation.startswith("rpy") else rotation
    poses, names = [], []
    for k, e in enumerate(entries, start=1):
        if not isinstance(e, dict):
            raise FileFormatError(p, f"row {k}", f"expected a mapping with xyz and a rotation, got {e!r}")
        row = Fields(p, e, f"row {k}")
        row.check_keys(("xyz", "name", "image", *_YAML_ROTATIONS))
        kind = str(row.pick(_YAML_ROTATIONS, required=True))
        if want is not None and kind != want:
            row.fail(None, f"has {kind} but rotation='{rotation}' was asked for")
        xyz, rot = row.nums("xyz", 3), row.nums(kind, 4 if kind == "quat_xyzw" else 3)
        poses.append(_pose_from_values(p, row.where, xyz, rot, kind, _LENGTH_SCALE[length], units["angles"] == "deg"))
        nm = e.get("name", e.get("image"))
        names.append(None if nm is None else str(nm))
    return RobotPoses(tuple(poses), tuple(names), str(p))
