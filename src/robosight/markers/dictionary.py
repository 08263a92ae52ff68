"""Marker dictionaries by name: ``6x6_250``, ``apriltag_36h11``, ``aruco_original``, ``aruco_mip_36h12``…"""

from __future__ import annotations

from functools import lru_cache

import cv2

from robosight.errors import InputError


def _build_table() -> dict[str, tuple[int, int]]:
    """name -> (OpenCV predefined dictionary constant, data bits per side)."""
    table: dict[str, tuple[int, int]] = {}
    for bits in (4, 5, 6, 7):
        for count in (50, 100, 250, 1000):
            table[f"{bits}x{bits}_{count}"] = (getattr(cv2.aruco, f"DICT_{bits}X{bits}_{count}"), bits)
    table["aruco_original"] = (cv2.aruco.DICT_ARUCO_ORIGINAL, 5)
    table["aruco_mip_36h12"] = (cv2.aruco.DICT_ARUCO_MIP_36H12, 6)
    table["apriltag_16h5"] = (cv2.aruco.DICT_APRILTAG_16H5, 4)
    table["apriltag_25h9"] = (cv2.aruco.DICT_APRILTAG_25H9, 5)
    table["apriltag_36h10"] = (cv2.aruco.DICT_APRILTAG_36H10, 6)
    table["apriltag_36h11"] = (cv2.aruco.DICT_APRILTAG_36H11, 6)
    return table


_TABLE = _build_table()

#: Every dictionary name robosight accepts.
DICTIONARY_NAMES: tuple[str, ...] = tuple(_TABLE)


def _canonical(name: str) -> str:
    key = name.strip().lower().replace("-", "_")
    if key.startswith("dict_"):
        key = key[5:]
    if key not in _TABLE:
        raise InputError(f"unknown marker dictionary '{name}'; valid names: {', '.join(DICTIONARY_NAMES)}")
    return key


@lru_cache(maxsize=None)
def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The OpenCV dictionary called ``name`` (case-insensitive; ``DICT_6X6_250`` also accepted)."""
    return cv2.aruco.getPredefinedDictionary(_TABLE[_canonical(name)][0])


def marker_bits(name: str) -> int:
    """Data bits per side of a marker of dictionary ``name`` (6 for ``6x6_250``), without the border."""
    return _TABLE[_canonical(name)][1]


def dictionary_size(name: str) -> int:
    """How many marker IDs dictionary ``name`` holds."""
    return int(get_dictionary(name).bytesList.shape[0])
