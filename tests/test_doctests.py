"""The ``>>>`` examples in the public API's docstrings run and pass (robosight.quick and
robosight.markers.dictionary have theirs in tests/test_quick.py).

Every example asserts a value that is known independently of the code: a hand-computed pixel, an analytic
forward kinematics, a rendered marker's own id and corners. A module whose examples need an optional
package is skipped when that package is missing.
"""

from __future__ import annotations

import doctest
import importlib

import pytest

#: Module -> the optional package its examples need (None: only the core dependencies).
DOCTEST_MODULES: dict[str, str | None] = {
    "robosight.checks": None,
    "robosight.jsontext": None,
    "robosight.cvlog": None,
    "robosight.lazy": None,
    "robosight.fileformat": None,
    "robosight.geometry.transform": None,
    "robosight.camera.model": None,
    "robosight.camera.io": None,
    "robosight.imagefile": None,
    "robosight.tables": None,
    "robosight.markers.detect": None,
    "robosight.markers.pose": None,
    "robosight.markers.printing.generate": None,
    "robosight.detect.detections": None,
    "robosight.detect.color": None,
    "robosight.track.sort": None,
    "robosight.track.botsort": None,
    "robosight.track.offline": None,
    "robosight.io.sinks": None,
    "robosight.io.records.reader": None,
    "robosight.io.video_writer": None,
    "robosight.io.streams.wire": None,
    "robosight.io.ros.messages": "rosbags",
    "robosight.robot.dh": None,
}

#: The public functions and classes a user meets first, each of which must keep an example.
MUST_HAVE_EXAMPLES: dict[str, tuple[str, ...]] = {
    "robosight.checks": ("check_number",),
    "robosight.fileformat": ("tidy", "pose_fields", "Fields.num", "Fields.pose"),
    "robosight.geometry.transform": (
        "rpy_to_matrix", "matrix_to_rpy", "Transform", "Transform.from_rpy", "Transform.as_rpy",
        "Transform.inverse",
    ),
    "robosight.camera.model": (
        "CameraModel.from_intrinsics", "CameraModel.project", "CameraModel.unproject",
        "CameraModel.undistort_points",
    ),
    "robosight.camera.io": ("load_camera", "save_camera"),
    "robosight.markers.detect": ("MarkerDetector.__call__",),
    "robosight.markers.pose": ("solve_marker_pose", "marker_object_points"),
    "robosight.markers.printing.generate": ("generate",),
    "robosight.detect.detections": ("Detections", "Detections.empty", "box_iou"),
    "robosight.detect.color": ("ColorBlobDetector",),
    "robosight.track.sort": ("SORT",),
    "robosight.track.botsort": ("BoTSORT",),
    "robosight.track.offline": ("interpolate_tracks", "link_tracklets"),
    "robosight.io.sinks": ("JsonlSink",),
    "robosight.io.records.reader": ("read_records",),
    "robosight.io.streams.wire": ("encode_frame", "decode_message"),
    "robosight.io.ros.messages": ("model_to_camera_info", "array_to_image", "seconds_to_nanoseconds"),
    "robosight.robot.dh": ("DHChain", "DHChain.jacobian"),
}


def _import(name: str):
    extra = DOCTEST_MODULES[name]
    if extra is not None:
        pytest.importorskip(extra)
    return importlib.import_module(name)


@pytest.mark.parametrize("name", list(DOCTEST_MODULES))
def test_docstring_examples_run_and_pass(name):
    module = _import(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no >>> examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {name} failed"


@pytest.mark.parametrize("name", list(MUST_HAVE_EXAMPLES))
def test_main_public_api_keeps_its_examples(name):
    module = _import(name)
    finder = doctest.DocTestFinder()
    found = {t.name.removeprefix(name + ".") for t in finder.find(module) if t.examples}
    missing = [f for f in MUST_HAVE_EXAMPLES[name] if f not in found]
    assert not missing, f"{name}: no >>> example in {missing}"
