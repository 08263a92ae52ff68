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
    select: bool | None = None,
    **options: Unpack[CalibrationOptions],
) -> CalibrationResult:
    """:func:`robosight.calib.run_calibration` on the views of ``inputs``: image files, folders, videos
    (every ``every``-th frame) and ``"camera:N"``, read by :func:`robosight.io.read_views`; ``options``
    are run_calibration's (:class:`~robosight.calib.CalibrationOptions`), passed on as given. ``select``
    (default: when an input is a video, by :data:`robosight.imagefile.VIDEO_SUFFIXES`, or ``max_views``
    is given) runs the view selection. Unreadable inputs are skipped and listed in the result's notes.
    Raises :class:`~robosight.errors.InputError` as ``run_calibration`` and ``read_views`` do."""
    max_views = calibration_options(options, "run_calibrate")["max_views"]  # an unknown option fails first
    skipped: list[tuple[str, str]] = []
    views = read_views(inputs, every=every, skipped=skipped)
    items = [inputs] if isinstance(inputs, (str, Path)) else list(inputs)
    if select is None:
        select = any(is_video_input(p) for p in items) or max_views is not None
    return robosight.calib.run_calibration(  # looked up now: tests replace it
        views, select=select, skipped=skipped, **options,
    )
