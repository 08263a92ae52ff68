"""Top level: :func:`run_calibration` detects, selects, calibrates, saves and reports in one call."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal, TypedDict

import numpy as np
from numpy.typing import NDArray

from robosight.calib.intrinsics.detect import detect_views
from robosight.calib.intrinsics.patterns import (
    ChessboardPattern,
    Pattern,
)
from robosight.calib.intrinsics.selection import ViewSelection, select_views
from robosight.calib.intrinsics.solve import CalibrationResult, ModelName, calibrate
from robosight.camera import save_camera
from robosight.errors import InputError
from robosight.files import atomic_write, check_all_writable
from robosight.markers.charuco import CharucoBoard

if TYPE_CHECKING:
    from typing import Unpack  # only read by type checkers: Python 3.10 has no typing.Unpack


# ====================================================================================================
# Options
# ====================================================================================================
class CalibrationOptions(TypedDict, total=False):
    """The keyword options of :func:`run_calibration` (see there for their meaning), stated once: the
    app's :func:`robosight.apps.calibrate.run_calibrate` takes the same ones and passes them on, so the
    two signatures cannot drift apart. An option left out takes its value in :data:`CALIBRATION_DEFAULTS`."""

    pattern: Literal["chessboard", "charuco"]
    cols: int
    rows: int
    square_m: float
    marker_m: float | None
    dictionary: str | None
    model: ModelName
    n_dist: int | None
    max_views: int | None
    reject_outliers: bool
    out_path: str | Path | None
    report_dir: str | Path | None
    flavour: str
    sb: bool
    flags: int
    overwrite: bool
    option_names: Mapping[str, str] | None


_DEFAULTS = CalibrationOptions(
    pattern="chessboard", cols=9, rows=6, square_m=1.0, marker_m=None, dictionary=None, model="pinhole",
    n_dist=None, max_views=None, reject_outliers=False, out_path=None, report_dir=None, flavour="opencv",
    sb=False, flags=0, overwrite=False, option_names=None,
)
#: The value of every :class:`CalibrationOptions` option that a call leaves out (read-only).
CALIBRATION_DEFAULTS: Mapping[str, Any] = MappingProxyType(_DEFAULTS)


def calibration_options(options: CalibrationOptions, caller: str = "run_calibration") -> CalibrationOptions:
    """``options`` with every option they leave out at its default (:data:`CALIBRATION_DEFAULTS`). A name
    that is no option raises :class:`TypeError`, worded as Python words an unknown keyword of ``caller``
    (what the explicit signatures these options replace raised)."""
    unknown = [name for name in options if name not in _DEFAULTS]
    if unknown:
        raise TypeError(f"{caller}() got an unexpected keyword argument '{unknown[0]}'")
    return {**_DEFAULTS, **options}


# ====================================================================================================
# Top level
# ====================================================================================================
def run_calibration(
    views: Iterable[tuple[str, NDArray[np.uint8]]],
    *,
    select: bool = True,
    drop_redundant: bool = False,
    skipped: Sequence[tuple[str, str]] = (),
    **options: Unpack[CalibrationOptions],
) -> CalibrationResult:
    """Detect, select, calibrate, save and report in one call (what ``robosight calibrate`` runs).

    ``views`` are ``(name, image)`` pairs (grey, BGR or BGRA), read lazily: calib opens no files, so
    files, folders, videos and cameras come through :func:`robosight.io.read_views` (what
    :func:`robosight.apps.calibrate.run_calibrate` and ``robosight calibrate`` do); ``skipped`` lists
    ``(name, reason)`` for inputs that could not be read (it is read after the views, so the list
    ``read_views`` fills works). ``pattern="chessboard"``: ``cols`` x ``rows`` inner corners;
    ``"charuco"``: a :class:`~robosight.markers.CharucoBoard` of ``cols`` x ``rows`` squares with
    ``marker_m`` markers of ``dictionary`` (default ``6x6_250``).

    View selection (:func:`select_views`, unless ``select=False``, which calibrates every view where the
    pattern was found): clearly blurred views are dropped; at most ``max_views`` are kept (None: no cap,
    or 40 with ``drop_redundant``); with ``drop_redundant`` (video frames, where consecutive frames are
    near-duplicates; the app sets it for video input) views that add no image cell or tilt are dropped
    too. So still images with no ``max_views``, or one at least the number found, calibrate every view
    that is not blurred. The result's ``selection``, ``n_views_found`` and ``dropped`` say what was
    dropped and why, and the report's "Views used: N of M found" counts against the views found.

    The camera is written to ``out_path`` with :func:`robosight.camera.save_camera`
    (``flavour``), the report (``report.md`` and PNGs) into ``report_dir``; ``option_names`` (parameter
    name -> the caller's own name, e.g. the CLI's ``{"max_views": "--max-views"}``) respells the options
    the report names (see :func:`robosight.calib.report.spell_options`). Every output is checked
    before any image is read (existing files refused unless ``overwrite``) and written atomically. The
    keyword options and their types are those of :class:`CalibrationOptions`, their defaults
    :data:`CALIBRATION_DEFAULTS` (chessboard, 9 x 6, ``square_m=1``: one square as the unit, pinhole).

    Raises :class:`InputError` when the pattern is found in no image, on bad sizes or an unknown
    dictionary.
    """
    o = calibration_options(options)
    pattern, out_path, report_dir = o["pattern"], o["out_path"], o["report_dir"]
    spec: Pattern
    if pattern == "chessboard":
        spec = ChessboardPattern(o["cols"], o["rows"], o["square_m"], sb=o["sb"])
    elif pattern == "charuco":
        marker_m = o["marker_m"]
        if marker_m is None:
            raise InputError("a ChArUco board needs marker_m (the marker side, metres)")
        spec = CharucoBoard(o["cols"], o["rows"], o["square_m"], marker_m, o["dictionary"] or "6x6_250")
    else:
        raise InputError(f"unknown pattern '{pattern}' (chessboard or charuco)")
    flavour = o["flavour"]
    if flavour not in ("opencv", "ros", "json"):
        raise InputError(f"unknown camera file flavour '{flavour}' (opencv, ros or json)")
    report_files = [Path(report_dir) / n for n in ("report.md", "coverage.png", "view_errors.png")] if report_dir else []
    outputs = ([Path(out_path)] if out_path is not None else []) + report_files
    new_folders = absent_folders(outputs)  # noted before check_all_writable makes them
    try:
        return _calibrate_and_save(views, spec, o, outputs, select=select, drop_redundant=drop_redundant,
                                   skipped=skipped)
    finally:  # done, failed or interrupted: a folder this call made and left empty is removed again
        remove_empty_folders(new_folders)


def absent_folders(paths: Iterable[str | Path]) -> list[Path]:
    """The folders that writing ``paths`` would create (each path's parent and its parents up to the first
    that exists), deepest first: what :func:`remove_empty_folders` may remove again."""
    absent: set[Path] = set()
    for path in paths:
        folder = Path(path).absolute().parent
        while not os.path.lexists(folder) and folder != folder.parent:
            absent.add(folder)
            folder = folder.parent
    return sorted(absent, key=lambda f: len(f.parts), reverse=True)


def remove_empty_folders(folders: Iterable[Path]) -> None:
    """Remove each of ``folders`` (deepest first) that is a folder, not a link, and empty; a folder
    that holds anything (a written file, someone else's) is kept (``os.rmdir`` refuses it)."""
    for folder in folders:
        try:
            if folder.is_dir() and not folder.is_symlink():
                folder.rmdir()
        except OSError:
            pass  # not empty, or not ours to remove


def _calibrate_and_save(
    views: Iterable[tuple[str, NDArray[np.uint8]]],
    spec: Pattern,
    o: CalibrationOptions,
    outputs: list[Path],
    *,
    select: bool,
    drop_redundant: bool,
    skipped: Sequence[tuple[str, str]],
) -> CalibrationResult:
    """The body of :func:`run_calibration` once its options are checked: outputs, views, solve, files."""
    from robosight.calib.report import report_markdown, save_report_images

    pattern, out_path, report_dir, overwrite = o["pattern"], o["out_path"], o["report_dir"], o["overwrite"]
    flavour = o["flavour"]
    check_all_writable(outputs, overwrite, make_parents=True)
    if isinstance(views, (str, Path)):
        raise InputError(f"run_calibration takes (name, image) views, got the path {views}; "
                         "open files with robosight.io.read_views")
    observations, log = detect_views(views, spec)
    n_images = len(log)
    if not observations:
        names = o["option_names"] or {}
        cols, rows = names.get("cols", "cols"), names.get("rows", "rows")
        hint = (f"check {cols} and {rows} (the inner corners across and down)" if pattern == "chessboard"
                else f"check {cols} and {rows} (the squares across and down), "
                     f"{names.get('dictionary', 'the dictionary')} and {names.get('marker_m', 'marker_m')}")
        extra = f" ({len(skipped)} more could not be read)" if skipped else ""
        raise InputError(f"pattern not found in any of {n_images} images{extra}: {hint}")
    selection = None
    max_views = o["max_views"]
    if select:
        if max_views is None and drop_redundant:
            max_views = 40
        selection = select_views(observations, max_views=max_views, drop_redundant=drop_redundant)
        observations = list(selection.kept)
    result = calibrate(observations, None, model=o["model"], n_dist=o["n_dist"], flags=o["flags"],
                       reject_outliers=o["reject_outliers"])
    notes = [f"pattern: {spec.describe()}", (f"images read: {n_images}, pattern found in "
             f"{sum(f for _, f, _ in log)}")]
    notes += [f"skipped {name}: {why}" for name, why in skipped]
    notes += [f"no pattern in {name}" for name, found, _ in log if not found]
    result = _with_notes(result, notes, selection)
    result = replace(result, n_images=n_images, no_pattern=tuple(name for name, found, _ in log if not found))
    if out_path is not None:
        save_camera(result.camera, out_path, flavour=flavour, overwrite=overwrite)  # type: ignore[arg-type, call-arg]
    if report_dir is not None:
        d = Path(report_dir)
        atomic_write(d / "report.md", report_markdown(result, option_names=o["option_names"]), overwrite,
                     make_parents=True)
        save_report_images(result, observations, d, overwrite)
    return result


def _with_notes(result: CalibrationResult, notes: list[str], selection: ViewSelection | None) -> CalibrationResult:
    return replace(result, notes=tuple(result.notes) + tuple(notes), selection=selection)
