"""Calibration: camera intrinsics from chessboard and ChArUco views, view selection and error reports;
hand-eye calibration (AX = XB)."""

from robosight.calib import handeye, intrinsics
from robosight.calib.handeye import *  # noqa: F403
from robosight.calib.intrinsics import *  # noqa: F403
from robosight.calib.report import report_markdown, save_report_images

# Each sub-package keeps its own list of public names; this package offers both, and the report.
__all__ = ["report_markdown", "save_report_images"]
__all__ += handeye.__all__
__all__ += intrinsics.__all__
