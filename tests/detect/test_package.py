"""The backends are reachable from ``robosight.detect`` as README names them, loaded only when asked for."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest


def test_backends_are_importable_from_the_package_and_are_the_modules_classes():
    from robosight.detect import ColorBlobDetector, HogPeopleDetector, OnnxDetector, UltralyticsDetector
    from robosight.detect.color import ColorBlobDetector as Color
    from robosight.detect.hog import HogPeopleDetector as Hog
    from robosight.detect.onnx import OnnxDetector as Onnx
    from robosight.detect.ultralytics import UltralyticsDetector as Ultra

    assert (ColorBlobDetector, HogPeopleDetector, OnnxDetector, UltralyticsDetector) == (Color, Hog, Onnx, Ultra)
    image = np.zeros((120, 160, 3), np.uint8)
    image[40:80, 50:110] = (0, 0, 255)  # a red rectangle, BGR
    found = ColorBlobDetector("red")(image)
    assert len(found) == 1 and np.allclose(found.xyxy[0], [50, 40, 110, 80], atol=2)


def test_importing_the_package_loads_no_backend_and_an_unknown_name_is_an_attribute_error():
    code = ("import sys, robosight.detect as d; "
            "print(sorted(m for m in ('robosight.detect.onnx', 'robosight.detect.ultralytics', 'onnxruntime') "
            "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "[]", done.stderr
    import robosight.detect as detect

    with pytest.raises(AttributeError, match="NoSuchDetector"):
        detect.NoSuchDetector  # noqa: B018
