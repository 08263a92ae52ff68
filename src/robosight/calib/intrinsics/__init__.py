"""Camera intrinsic calibration from chessboard or ChArUco views, honest about what the data determine.

Pipeline: ``(name, image)`` views (opened by :func:`robosight.io.read_views` from images, folders,
videos and cameras; calib opens no files) -> :func:`detect_views` (one :class:`Observation`
per view where the pattern is found) -> :func:`select_views` (clearly blurred views out; then a
``max_views`` cap, and for video frames only the views that add coverage or tilt) -> :func:`calibrate`
-> :class:`CalibrationResult` (camera, errors, 1-sigma uncertainties, correlations, outlier views,
warnings). :func:`run_calibration` chains them and writes the camera file and a report.

Conventions
-----------
* Pixels are the library's (OpenCV's): ``(0, 0)`` is the centre of the top-left pixel.
* Board frames are OpenCV's: origin at the first inner corner (chessboard) or at the chessboard's
  top-left outer corner (ChArUco, ``board.getChessboardCorners()``), x along the rows, y down, z into the
  board. Object points are metres (or "squares" when ``square_m=1``).
* **Reprojection RMS** (``rms_px``, ``per_view_rms_px``): ``sqrt(mean_i |e_i|^2)`` over the corners, with
  ``e_i`` the 2-D reprojection error of corner ``i`` — the RMS *point distance*. This is the definition
  of the RMS ``cv2.calibrateCamera`` returns and of its ``perViewErrors`` (``sqrt(||e||^2 / n_points)``
  per view); the per-coordinate RMS (what :mod:`robosight.markers` reports for poses) is smaller by
  ``sqrt(2)`` (``rms_per_coordinate_px``).
* Uncertainties are 1 sigma from the Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` of the full problem
  (intrinsics and every view's pose), with ``sigma^2 = sum |e|^2 / (2 n_points - n_params)``, the same
  estimate OpenCV uses for ``stdDeviationsIntrinsics``. They assume the model is right and the corner
  noise is independent; they are a lower bound on the real error, never an upper one.
"""

from robosight.calib.intrinsics.detect import CHARUCO_MIN_CORNERS, Observation, detect_pattern, detect_views
from robosight.calib.intrinsics.patterns import (
    ChessboardPattern,
    Pattern,
)
from robosight.calib.intrinsics.run import (
    CALIBRATION_DEFAULTS,
    CalibrationOptions,
    calibration_options,
    run_calibration,
)
from robosight.calib.intrinsics.selection import (
    COVERAGE_GRID,
    DecisionKind,
    ViewDecision,
    ViewSelection,
    blur_threshold,
    coverage_fraction,
    select_views,
    tilt_deg,
)
from robosight.calib.intrinsics.solve import (
    FISHEYE_PARAM_NAMES,
    PINHOLE_PARAM_NAMES,
    CalibrationResult,
    ModelName,
    ViewResult,
    calibrate,
)
from robosight.calib.intrinsics.views import to_gray
from robosight.markers.charuco import CharucoBoard

__all__ = [
    "CALIBRATION_DEFAULTS",
    "CHARUCO_MIN_CORNERS",
    "COVERAGE_GRID",
    "FISHEYE_PARAM_NAMES",
    "PINHOLE_PARAM_NAMES",
    "CalibrationOptions",
    "CalibrationResult",
    "CharucoBoard",
    "ChessboardPattern",
    "DecisionKind",
    "ModelName",
    "Observation",
    "Pattern",
    "ViewDecision",
    "ViewResult",
    "ViewSelection",
    "blur_threshold",
    "calibrate",
    "calibration_options",
    "coverage_fraction",
    "detect_pattern",
    "detect_views",
    "run_calibration",
    "select_views",
    "tilt_deg",
    "to_gray",
]
