"""Depth image files: units, scale, no-reading values and refused formats."""

import cv2
import numpy as np
import pytest

from robosight.errors import FileFormatError
from robosight.io.depth import read_depth


def test_depth_files(tmp_path):
    d = np.array([[1000, 0], [2500, 65535]], np.uint16)
    cv2.imwrite(str(tmp_path / "d.png"), d)
    np.testing.assert_allclose(read_depth(tmp_path / "d.png"), [[1.0, 0.0], [2.5, 65.535]], rtol=1e-6)
    np.testing.assert_allclose(read_depth(tmp_path / "d.png", depth_scale=0.0001), [[0.1, 0.0], [0.25, 6.5535]], rtol=1e-6)
    f = np.array([[1.5, np.nan], [-2.0, np.inf]], np.float32)
    np.save(tmp_path / "f.npy", f)
    np.testing.assert_allclose(read_depth(tmp_path / "f.npy"), [[1.5, 0], [0, 0]])
    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((4, 4, 3), np.uint16))
    with pytest.raises(FileFormatError, match="one channel"):
        read_depth(tmp_path / "c.png")
    cv2.imwrite(str(tmp_path / "g.png"), np.zeros((4, 4), np.uint8))
    with pytest.raises(FileFormatError, match="8-bit"):
        read_depth(tmp_path / "g.png")
    np.save(tmp_path / "b.npy", np.zeros((2, 2), bool))
    with pytest.raises(FileFormatError, match="integers or floats"):
        read_depth(tmp_path / "b.npy")
