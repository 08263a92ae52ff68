"""Views are ``(name, image)`` pairs handed in by the caller (files, videos and cameras are opened by
:func:`robosight.io.read_views`, which sits above calib); :func:`to_gray` turns any supported image into
the 8-bit grey image detection needs."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.checks import as_gray


# ====================================================================================================
# Views
# ====================================================================================================
def to_gray(image: NDArray) -> NDArray[np.uint8]:
    """``image`` (grey, BGR or BGRA; uint8 or uint16) as a contiguous uint8 grey image; :class:`InputError`
    for any other shape or dtype."""
    img = np.asarray(image)
    if img.dtype == np.uint16:  # a 16-bit camera: grey at 16 bits first, then its top 8 bits
        if img.ndim == 3 and img.shape[2] in (3, 4):
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
        img = (img >> 8).astype(np.uint8)
    return np.ascontiguousarray(as_gray(img))
