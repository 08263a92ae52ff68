"""Camera calibration from files and cameras: :func:`run_calibrate` opens the inputs through
:mod:`robosight.io` (:func:`~robosight.io.read_views`, i.e. :func:`~robosight.io.open_source` and
:class:`~robosight.io.CameraSource`) and hands the views to :func:`robosight.calib.run_calibration`
(what ``robosight calibrate`` runs)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import robosight.calib
from robosight.calib import CalibrationResult
from robosight.calib.intrinsics import CalibrationOptions, calibration_options
from robosight.io.views import is_video_input, read_views

if TYPE_CHECKING:
    from typing import Unpack  # only read by type checkers: Python 3.10 has no typing.Unpack


def run_calibrate(
    inputs: str | Path | Sequence[str | Path],
    *,
    every: int = 1,
    select: bool = True,
    drop_redundant: bool | None = None,
    **options: Unpack[CalibrationOptions],
) -> CalibrationResult:
    """:func:`robosight.calib.run_calibration` on the views of ``inputs``: image files, folders, videos
    (every ``every``-th frame) and ``"camera:N"``, read by :func:`robosight.io.read_views`; ``options``
    are run_calibration's (:class:`~robosight.calib.CalibrationOptions`), passed on as given. ``select``
    runs the view selection (False: every view where the pattern is found is calibrated);
    ``drop_redundant`` (default: when an input is a video, by :data:`robosight.imagefile.VIDEO_SUFFIXES`,
    a folder holding one, or a live camera: frames that are near-duplicates) also drops views that add no
    image coverage or tilt; still images lose only clearly blurred views, and views over ``max_views``.
    Unreadable inputs are skipped and listed in the result's notes. Raises
    :class:`~robosight.errors.InputError` as ``run_calibration`` and ``read_views`` do."""
    calibration_options(options, "run_calibrate")  # an unknown option fails first
    skipped: list[tuple[str, str]] = []
    views = read_views(inputs, every=every, skipped=skipped)
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if drop_redundant is None:
        drop_redundant = any(_holds_video(p) for p in items)
    return robosight.calib.run_calibration(  # looked up now: tests replace it
        views, select=select, drop_redundant=drop_redundant, skipped=skipped, **options,
    )


def _holds_video(item: str | Path) -> bool:
    """A video file, a folder with a video in it, or a live camera: input whose frames repeat each other."""
    if isinstance(item, str) and item.startswith("camera:"):
        return True
    p = Path(item)
    if p.is_dir():
        return any(is_video_input(q) for q in p.iterdir() if not q.is_dir())
    return is_video_input(p)
