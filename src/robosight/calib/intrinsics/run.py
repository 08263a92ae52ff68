"""Top level: :func:`run_calibration` detects, selects, calibrates, saves and reports in one call."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robosight.calib.intrinsics.detect import detect_views
from robosight.calib.intrinsics.patterns import (
    ChessboardPattern,
    Pattern,
)
from robosight.calib.intrinsics.selection import select_views
from robosight.calib.intrinsics.solve import CalibrationResult, ModelName, calibrate
from robosight.camera import save_camera
from robosight.errors import InputError
from robosight.files import atomic_write, check_all_writable
from robosight.markers.charuco import CharucoBoard


# ====================================================================================================
# Top level
# ====================================================================================================
def run_calibration(
    views: Iterable[tuple[str, NDArray[np.uint8]]],
    pattern: Literal["chessboard", "charuco"] = "chessboard",
    cols: int = 9,
    rows: int = 6,
    square_m: float = 1.0,
    marker_m: float | None = None,
    dictionary: str | None = None,
    model: ModelName = "pinhole",
    n_dist: int | None = None,
    max_views: int | None = None,
    reject_outliers: bool = False,
    out_path: str | Path | None = None,
    report_dir: str | Path | None = None,
    flavour: str = "opencv",
    sb: bool = False,
    select: bool | None = None,
    flags: int = 0,
    overwrite: bool = False,
    skipped: Sequence[tuple[str, str]] = (),
) -> CalibrationResult:
    """Detect, select, calibrate, save and report in one call (what ``robosight calibrate`` runs).

    ``views`` are ``(name, image)`` pairs (grey, BGR or BGRA), read lazily: calib opens no files, so
    files, folders, videos and cameras come through :func:`robosight.io.read_views` (what
    :func:`robosight.apps.calibrate.run_calibrate` and ``robosight calibrate`` do); ``skipped`` lists
    ``(name, reason)`` for inputs that could not be read (it is read after the views, so the list
    ``read_views`` fills works). ``pattern="chessboard"``: ``cols`` x ``rows`` inner corners;
    ``"charuco"``: a :class:`~robosight.markers.CharucoBoard` of ``cols`` x ``rows`` squares with
    ``marker_m`` markers of ``dictionary`` (default ``6x6_250``). ``select`` (default: only when
    ``max_views`` is given; the app also selects for video input) runs :func:`select_views`. The camera
    is written to ``out_path`` with :func:`robosight.camera.save_camera`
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
        spec = CharucoBoard(cols, rows, square_m, marker_m, dictionary or "6x6_250")
    else:
        raise InputError(f"unknown pattern '{pattern}' (chessboard or charuco)")
    if flavour not in ("opencv", "ros", "json"):
        raise InputError(f"unknown camera file flavour '{flavour}' (opencv, ros or json)")
    report_files = [Path(report_dir) / n for n in ("report.md", "coverage.png", "view_errors.png")] if report_dir else []
    check_all_writable(([Path(out_path)] if out_path is not None else []) + report_files, overwrite, make_parents=True)
    if isinstance(views, (str, Path)):
        raise InputError(f"run_calibration takes (name, image) views, got the path {views}; "
                         "open files with robosight.io.read_views")
    observations, log = detect_views(views, spec)
    n_images = len(log)
    if not observations:
        hint = ("check cols and rows (the inner corners across and down)" if pattern == "chessboard"
                else "check cols and rows (the squares across and down), the dictionary and marker_m")
        extra = f" ({len(skipped)} more could not be read)" if skipped else ""
        raise InputError(f"pattern not found in any of {n_images} images{extra}: {hint}")
    selection = None
    if select if select is not None else max_views is not None:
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
