"""Hand-eye result files: :func:`save_hand_eye` writes a :class:`HandEyeResult` as YAML,
:func:`load_hand_eye` reads it back."""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from robosight import fileformat as ff
from robosight.calib.handeye.results import SETUPS, HandEyeResult, MethodResult
from robosight.errors import InputError
from robosight.geometry import Transform

FORMAT_VERSION = 1

#: What ``units`` records in every hand-eye file; ``length`` must be given, a unit that disagrees is refused.
UNITS: dict[str, str] = {"length": "m", "residual_rotation": "deg", "residual_translation": "mm", "reprojection": "px"}


# ===================================================================================================
# Result files
# ===================================================================================================
def _transform_fields(T: Transform) -> dict[str, Any]:
    return {"to_frame": T.to_frame, "from_frame": T.from_frame, **ff.pose_fields(T, "quat_xyzw", exact=True)}


def _transform_from(f: ff.Fields, key: str) -> Transform:
    """The pose in field ``key`` (``{to_frame, from_frame, xyz_m, quat_xyzw}``) with its frame names."""
    T = f.pose(key, extra=("to_frame", "from_frame"))
    sub = f.sub(key)
    frames = [sub.get(k) for k in ("to_frame", "from_frame")]
    for k, name in zip(("to_frame", "from_frame"), frames):
        if name is not None and not isinstance(name, str):
            sub.fail(k, f"must be a frame name, got {name!r}")
    return Transform(T.matrix, frames[0], frames[1])


def _floats(f: ff.Fields, key: str) -> np.ndarray:
    """A list of numbers (NaN allowed: a residual that could not be computed)."""
    value = f.need(key)
    try:
        return np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        f.fail(key, f"must be a list of numbers: {exc}")


def save_hand_eye(result: HandEyeResult, path: str | Path, overwrite: bool = False) -> Path:
    """Write ``result`` as YAML (format_version 1, lengths in metres, residuals in deg and mm), atomically;
    return the path. An existing file is refused unless ``overwrite``.

    Raises :class:`InputError` if ``result`` is not a :class:`HandEyeResult` or the file cannot be written.
    """
    if not isinstance(result, HandEyeResult):
        raise InputError(f"save_hand_eye needs a HandEyeResult, got {type(result).__name__}")
    x_name = "T_gripper_cam" if result.setup == "eye_in_hand" else "T_base_cam"
    y_name = "T_base_target" if result.setup == "eye_in_hand" else "T_gripper_target"
    data: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "units": dict(UNITS),
        "setup": result.setup,
        "method": result.method,
        x_name: _transform_fields(result.transform),
        y_name: _transform_fields(result.target_transform),
        "n_poses": result.n_poses,
        "residuals": {
            "rotation_deg": [float(v) for v in result.rotation_residual_deg],
            "translation_mm": [float(v) for v in result.translation_residual_mm],
        },
        "inconsistent_poses": [int(i) for i in result.inconsistent_poses],
        "pose_names": list(result.pose_names),
        "skipped": list(result.skipped),
        "warnings": list(result.warnings),
        "reprojection_rms_px": {"before": result.reprojection_rms_before_px, "after": result.reprojection_rms_after_px},
        "axis_spread_deg": float(result.axis_spread_deg),
        "max_relative_rotation_deg": float(result.max_relative_rotation_deg),
        "methods": {
            name: {
                "X": _transform_fields(m.X),
                "Y": _transform_fields(m.Y),
                "rotation_residual_deg": [float(v) for v in m.rotation_residual_deg],
                "translation_residual_mm": [float(v) for v in m.translation_residual_mm],
                "reprojection_rms_px": m.reprojection_rms_px,
            }
            for name, m in result.methods.items()
        },
    }
    header = (f"robosight hand-eye calibration: {x_name} (p_{x_name.split('_')[1]} = T @ p_{x_name.split('_')[2]}), "
              "metres, quaternion x, y, z, w")
    return ff.write_text_atomic(path, ff.dump_yaml(data, header, flow_scalars=True), "hand-eye file", overwrite)


def load_hand_eye(path: str | Path) -> HandEyeResult:
    """Read a file written by :func:`save_hand_eye`. Raises :class:`InputError` for a missing file and
    :class:`FileFormatError` (naming the field) for a malformed one or a newer ``format_version``."""
    p, text = ff.read_text_file(path, "hand-eye file")
    data = ff.load_yaml_mapping(p, text, "hand-eye result")
    ff.check_version(p, data, FORMAT_VERSION)
    ff.check_units(p, data, UNITS, required=("length",))
    f = ff.Fields(p, data)
    setup = f.choice("setup", SETUPS)
    x_name = "T_gripper_cam" if setup == "eye_in_hand" else "T_base_cam"
    y_name = "T_base_target" if setup == "eye_in_hand" else "T_gripper_target"
    residuals = f.sub("residuals")
    methods = {}
    listed = f.sub("methods", default={}) if f.get("methods") is not None else ff.Fields(p, {}, "methods")
    for name in listed.data:
        mf = listed.sub(name)
        methods[name] = MethodResult(
            name, _transform_from(mf, "X"), _transform_from(mf, "Y"),
            _floats(mf, "rotation_residual_deg"), _floats(mf, "translation_residual_mm"), mf.get("reprojection_rms_px"),
        )
    rp = f.get("reprojection_rms_px") or {}
    try:
        return HandEyeResult(
            setup=setup,
            method=str(data.get("method")),
            transform=_transform_from(f, x_name),
            target_transform=_transform_from(f, y_name),
            rotation_residual_deg=_floats(residuals, "rotation_deg"),
            translation_residual_mm=_floats(residuals, "translation_mm"),
            inconsistent_poses=tuple(int(i) for i in data.get("inconsistent_poses") or ()),
            warnings=tuple(str(w) for w in data.get("warnings") or ()),
            methods=MappingProxyType(methods),
            reprojection_rms_before_px=rp.get("before"),
            reprojection_rms_after_px=rp.get("after"),
            axis_spread_deg=float(data.get("axis_spread_deg", float("nan"))),
            max_relative_rotation_deg=float(data.get("max_relative_rotation_deg", float("nan"))),
            pose_names=tuple(None if v is None else str(v) for v in data.get("pose_names") or ()),
            skipped=tuple(str(v) for v in data.get("skipped") or ()),
        )
    except (TypeError, ValueError, AttributeError) as exc:
        f.fail(None, f"malformed: {exc}")
