"""Hand-eye result files: :func:`save_hand_eye` writes a :class:`HandEyeResult` as YAML,
:func:`load_hand_eye` reads it back."""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml

from robosight.calib.handeye.results import SETUPS, HandEyeResult, MethodResult
from robosight.errors import FileFormatError, InputError
from robosight.files import atomic_write
from robosight.geometry import Transform
from robosight.yamlio import Yaml12SafeLoader

FORMAT_VERSION = 1


# ===================================================================================================
# Result files
# ===================================================================================================
def _transform_fields(T: Transform) -> dict[str, Any]:
    return {
        "to_frame": T.to_frame,
        "from_frame": T.from_frame,
        "xyz_m": [float(v) for v in T.translation],
        "quat_xyzw": [float(v) for v in T.as_quaternion()],
    }


def _transform_from(p: Path, where: str, d: Any) -> Transform:
    try:
        return Transform.from_quaternion(d["quat_xyzw"], d["xyz_m"], d.get("to_frame"), d.get("from_frame"))
    except (KeyError, TypeError, InputError) as exc:
        raise FileFormatError(p, where, f"expected {{xyz_m: [3], quat_xyzw: [4]}}: {exc}") from None


def save_hand_eye(result: HandEyeResult, path: str | Path, overwrite: bool = False) -> Path:
    """Write ``result`` as YAML (format_version 1, lengths in metres, residuals in deg and mm), atomically;
    return the path. An existing file is refused unless ``overwrite``.

    Raises :class:`InputError` if ``result`` is not a :class:`HandEyeResult` or the file cannot be written.
    """
    if not isinstance(result, HandEyeResult):
        raise InputError(f"save_hand_eye needs a HandEyeResult, got {type(result).__name__}")
    p = Path(path)
    x_name = "T_gripper_cam" if result.setup == "eye_in_hand" else "T_base_cam"
    y_name = "T_base_target" if result.setup == "eye_in_hand" else "T_gripper_target"
    data: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "units": {"length": "m", "residual_rotation": "deg", "residual_translation": "mm", "reprojection": "px"},
        "setup": result.setup,
        "method": result.method,
        x_name: _transform_fields(result.transform),
        y_name: _transform_fields(result.target_transform),
        "n_poses": result.n_poses,
        "residuals": {
            "rotation_deg": [float(v) for v in result.rotation_residual_deg],
            "translation_mm": [float(v) for v in result.translation_residual_mm],
        },
        "inconsistent_poses": list(result.inconsistent_poses),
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
    text = (
        f"# robosight hand-eye calibration: {x_name} (p_{x_name.split('_')[1]} = T @ p_{x_name.split('_')[2]}), "
        "metres, quaternion x, y, z, w\n" + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    )
    try:
        atomic_write(p, text, overwrite)
    except OSError as exc:
        raise InputError(f"cannot write hand-eye file {p}: {exc.strerror or exc}") from None
    return p


def load_hand_eye(path: str | Path) -> HandEyeResult:
    """Read a file written by :func:`save_hand_eye`. Raises :class:`InputError` for a missing file and
    :class:`FileFormatError` (naming the field) for a malformed one or a newer ``format_version``."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"hand-eye file not found: {p}")
    try:
        data = yaml.load(p.read_text(encoding="utf-8-sig"), Loader=Yaml12SafeLoader)
    except yaml.YAMLError as exc:
        raise FileFormatError(p, None, f"not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise FileFormatError(p, None, "expected a mapping at the top level")
    version = data.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
        raise FileFormatError(p, "format_version", f"unsupported version {version!r} (this code reads {FORMAT_VERSION})")
    units = data.get("units")
    if not isinstance(units, dict) or units.get("length") != "m":
        raise FileFormatError(p, "units", f"expected units.length: m, got {units!r}")
    setup = data.get("setup")
    if setup not in SETUPS:
        raise FileFormatError(p, "setup", f"expected one of {', '.join(SETUPS)}, got {setup!r}")
    x_name = "T_gripper_cam" if setup == "eye_in_hand" else "T_base_cam"
    y_name = "T_base_target" if setup == "eye_in_hand" else "T_gripper_target"
    X = _transform_from(p, x_name, data.get(x_name))
    Y = _transform_from(p, y_name, data.get(y_name))
    try:
        res = data["residuals"]
        rot = np.asarray(res["rotation_deg"], dtype=np.float64)
        trans = np.asarray(res["translation_mm"], dtype=np.float64)
        methods = {}
        for name, m in (data.get("methods") or {}).items():
            methods[name] = MethodResult(
                name,
                _transform_from(p, f"methods.{name}.X", m["X"]),
                _transform_from(p, f"methods.{name}.Y", m["Y"]),
                np.asarray(m["rotation_residual_deg"], dtype=np.float64),
                np.asarray(m["translation_residual_mm"], dtype=np.float64),
                m.get("reprojection_rms_px"),
            )
        rp = data.get("reprojection_rms_px") or {}
        return HandEyeResult(
            setup=setup,
            method=str(data.get("method")),
            transform=X,
            target_transform=Y,
            rotation_residual_deg=rot,
            translation_residual_mm=trans,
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
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(p, "residuals", f"malformed: {exc}") from None
