"""Depth images from files: 16-bit PNG/TIFF in millimetres (RealSense, Azure Kinect, TUM RGB-D use a
scale), float TIFF or ``.npy`` in metres. Returned as (H, W) float32 metres, 0 = no reading."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import FileFormatError, InputError
from robosight.frames import Frame

DEPTH_SUFFIXES = (".png", ".tif", ".tiff", ".npy", ".pgm")  # OpenCV wheels read no EXR by default


def read_depth(path: str | Path, depth_scale: float | None = None) -> NDArray[np.float32]:
    """Read a depth image as metres. ``depth_scale`` (metres per unit) applies to integer images and
    defaults to 0.001 (millimetres); float images are taken as metres unless a scale is given."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"depth image not found: {p}")
    if p.suffix.lower() == ".npy":
        try:
            raw = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise FileFormatError(p, None, f"not a NumPy array file: {exc}") from None
    else:
        raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)  # not GRAYSCALE: a colour image must be refused
        if raw is None:
            raise FileFormatError(p, None, "cannot be read as a depth image (16-bit PNG/TIFF, float TIFF, .npy)")
    if raw.ndim != 2:
        raise FileFormatError(p, None, f"a depth image must have one channel, got shape {raw.shape}")
    if raw.dtype == bool or not (np.issubdtype(raw.dtype, np.integer) or np.issubdtype(raw.dtype, np.floating)):
        raise FileFormatError(p, None, f"depth must be integers or floats, got {raw.dtype}")
    if np.issubdtype(raw.dtype, np.integer):
        if raw.dtype == np.uint8:
            raise FileFormatError(p, None, "8-bit image: depth needs 16-bit integers or floats")
        scale = 0.001 if depth_scale is None else float(depth_scale)
        return (raw.astype(np.float32) * np.float32(scale)).astype(np.float32)
    depth = raw.astype(np.float32)
    if depth_scale is not None:
        depth = depth * np.float32(depth_scale)
    depth[~(np.isfinite(depth) & (depth > 0))] = 0.0  # NaN, inf and negative values are "no reading"
    return depth


class DepthLookup:
    """Finds the depth image of a frame: one file for every frame, or in a folder the file with the same
    stem as the frame's source image, else the ``index``-th file in name order (for videos)."""

    def __init__(self, path: str | Path, depth_scale: float | None = None) -> None:
        self.path = Path(path)
        self.depth_scale = depth_scale
        if self.path.is_dir():
            self.files = sorted(q for q in self.path.iterdir() if q.suffix.lower() in DEPTH_SUFFIXES)
            if not self.files:
                raise InputError(f"no depth images ({', '.join(DEPTH_SUFFIXES)}) in {self.path}")
            self.by_stem = {q.stem: q for q in self.files}
        elif self.path.is_file():
            self.files = [self.path]
            self.by_stem = {}
        else:
            raise InputError(f"--depth not found: {self.path}")
        self.missing = 0

    def __call__(self, frame: Frame) -> NDArray[np.float32] | None:
        if not self.by_stem:
            return read_depth(self.files[0], self.depth_scale)
        from robosight.imagefile import IMAGE_SUFFIXES

        source = Path(frame.source) if frame.source else Path()
        p = self.by_stem.get(source.stem)
        if p is None and source.suffix.lower() not in IMAGE_SUFFIXES and 0 <= frame.index < len(self.files):
            p = self.files[frame.index]  # a video or camera: depth files in frame order
        if p is None:
            self.missing += 1
            return None
        return read_depth(p, self.depth_scale)
