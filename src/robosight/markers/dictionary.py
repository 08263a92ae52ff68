"""Marker dictionaries by name: ``6x6_250``, ``apriltag_36h11``, ``aruco_original``, ``aruco_mip_36h12``…"""

from __future__ import annotations

from functools import lru_cache

from pathlib import Path

import cv2
import numpy as np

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


_FILE_SUFFIXES = (".yml", ".yaml", ".json", ".xml")


def _is_file_name(name: str) -> bool:
    return name.lower().endswith(_FILE_SUFFIXES)


def _read_dictionary_file(path: str) -> cv2.aruco.Dictionary:
    """A custom dictionary in OpenCV's format (``nmarkers``, ``markersize``, ``marker_<i>`` bit strings,
    optional ``maxCorrectionBits``), e.g. OpenCV's ``tutorial_dict.yml`` for the tutorial GridBoard."""
    if not Path(path).is_file():
        raise InputError(f"marker dictionary file '{path}' not found")
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    d = cv2.aruco.Dictionary()
    if not fs.isOpened() or not d.readDictionary(fs.root()) or len(d.bytesList) == 0:
        raise InputError(f"'{path}' is not an OpenCV marker dictionary")
    if d.maxCorrectionBits == 0 and fs.getNode("maxCorrectionBits").empty():
        d.maxCorrectionBits = max(0, (_min_distance(d) - 1) // 2)  # what the codes' spacing allows
    return d


def _min_distance(d: cv2.aruco.Dictionary) -> int:
    """Smallest Hamming distance between two codes (any rotation) or a code and its own rotations."""
    n = d.markerSize
    bits = np.stack([cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[i:i + 1], n).ravel()
                     for i in range(len(d.bytesList))]).astype(bool)
    rots = [np.stack([np.rot90(b.reshape(n, n), k).ravel() for b in bits]) for k in range(4)]
    best = n * n
    for k, r in enumerate(rots):
        dist = (bits[:, None, :] != r[None, :, :]).sum(axis=2)
        if k == 0:
            np.fill_diagonal(dist, n * n)
        best = min(best, int(dist.min()))
    return best


def canonical_name(name: str) -> str:
    """The canonical spelling of a predefined dictionary name (``DICT_6X6_250`` -> ``6x6_250``); a
    dictionary file name is returned as given."""
    return name if _is_file_name(name) else _canonical(name)


@lru_cache(maxsize=None)
def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The OpenCV dictionary called ``name`` (case-insensitive; ``DICT_6X6_250`` also accepted), or a
    custom one read from an OpenCV dictionary file when ``name`` ends in .yml/.yaml/.json/.xml."""
    if _is_file_name(name):
        return _read_dictionary_file(name)
    return cv2.aruco.getPredefinedDictionary(_TABLE[_canonical(name)][0])


def marker_bits(name: str) -> int:
    """Data bits per side of a marker of dictionary ``name`` (6 for ``6x6_250``), without the border."""
    if _is_file_name(name):
        return int(get_dictionary(name).markerSize)
    return _TABLE[_canonical(name)][1]


def dictionary_size(name: str) -> int:
    """How many marker IDs dictionary ``name`` holds."""
    return int(get_dictionary(name).bytesList.shape[0])
