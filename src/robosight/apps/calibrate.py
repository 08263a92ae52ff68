"""Camera calibration from files and cameras: :func:`run_calibrate` opens the inputs through
:mod:`robosight.io` (:func:`~robosight.io.read_views`, i.e. :func:`~robosight.io.open_source` and
:class:`~robosight.io.CameraSource`) and hands the views to :func:`robosight.calib.run_calibration`
(what ``robosight calibrate`` runs)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import robosight.calib
from robosight.calib import CalibrationResult
from robosight.calib.intrinsics import ModelName
from robosight.io.views import is_video_input, read_views


def run_calibrate(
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
    """:func:`robosight.calib.run_calibration` on the views of ``inputs``: image files, folders, videos
    (every ``every``-th frame) and ``"camera:N"``, read by :func:`robosight.io.read_views`. ``select``
    (default: when an input is a video, by :data:`robosight.imagefile.VIDEO_SUFFIXES`, or ``max_views``
    is given) runs the view selection. Unreadable inputs are skipped and listed in the result's notes.
    Raises :class:`~robosight.errors.InputError` as ``run_calibration`` and ``read_views`` do."""
    skipped: list[tuple[str, str]] = []
    views = read_views(inputs, every=every, skipped=skipped)
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if select is None:
        select = any(is_video_input(p) for p in items) or max_views is not None
    return robosight.calib.run_calibration(  # looked up now: tests replace it
        views, pattern=pattern, cols=cols, rows=rows, square_m=square_m, marker_m=marker_m,
        dictionary=dictionary, model=model, n_dist=n_dist, max_views=max_views,
        reject_outliers=reject_outliers, out_path=out_path, report_dir=report_dir, flavour=flavour, sb=sb,
        select=select, flags=flags, overwrite=overwrite, skipped=skipped,
    )
