"""Marker dictionaries by name: ``6x6_250``, ``apriltag_36h11``, ``aruco_original``, ``aruco_mip_36h12``…

Wherever a dictionary is asked for, three spellings are accepted: our name (``"6x6_250"``, any case),
OpenCV's constant name (``"DICT_6X6_250"``), or OpenCV's integer constant itself
(``cv2.aruco.DICT_6X6_250``, i.e. ``10``); plus a path to a custom dictionary file (.yml/.yaml/.json/.xml).

>>> import cv2
>>> canonical_name(cv2.aruco.DICT_APRILTAG_36h11), canonical_name("DICT_4X4_50")
('apriltag_36h11', '4x4_50')
"""

from __future__ import annotations

import numbers
import os
from functools import cache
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

#: OpenCV's predefined dictionary constant (``cv2.aruco.DICT_*``) -> our name. OpenCV spells some twice
#: (``DICT_APRILTAG_36H11`` and ``DICT_APRILTAG_36h11`` are both 20); the value is what counts.
OPENCV_CONSTANTS: dict[int, str] = {int(constant): name for name, (constant, _) in _TABLE.items()}

#: A dictionary as callers may give it: a name (ours or OpenCV's), a file path, or a ``cv2.aruco.DICT_*``.
DictionaryLike = str | int | os.PathLike[str]


def _as_name(dictionary: object) -> str:
    """``dictionary`` as a string: an OpenCV ``DICT_*`` integer becomes our name; a string or path is
    returned as given (a predefined name or a file name, resolved by the caller)."""
    if isinstance(dictionary, str):
        return dictionary
    if isinstance(dictionary, os.PathLike):
        return os.fspath(dictionary)  # a dictionary file
    if isinstance(dictionary, numbers.Integral) and not isinstance(dictionary, bool):
        name = OPENCV_CONSTANTS.get(int(dictionary))
        if name is None:
            raise InputError(
                f"unknown OpenCV marker dictionary constant {int(dictionary)}: cv2.aruco.DICT_* constants are "
                f"{min(OPENCV_CONSTANTS)}-{max(OPENCV_CONSTANTS)}; names: {', '.join(DICTIONARY_NAMES)}"
            )
        return name
    raise InputError(
        f"a marker dictionary is a name (e.g. '6x6_250'), a dictionary file or a cv2.aruco.DICT_* constant, "
        f"got {type(dictionary).__name__} {dictionary!r}"
    )


def _canonical(name: str) -> str:
    key = name.strip().lower().replace("-", "_")
    key = key.removeprefix("dict_")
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
    d = cv2.aruco.Dictionary()
    try:
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
        ok = fs.isOpened() and d.readDictionary(fs.root()) and len(d.bytesList) > 0
    except (cv2.error, SystemError):  # OpenCV's parser raises on bytes that are not YAML/JSON/XML at all
        ok = False
    if not ok:
        raise InputError(f"'{path}' is not an OpenCV marker dictionary (nmarkers, markersize, marker_<i> bits)")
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


def canonical_name(name: DictionaryLike) -> str:
    """The canonical spelling of a predefined dictionary (``DICT_6X6_250`` or ``cv2.aruco.DICT_6X6_250``
    -> ``6x6_250``); a dictionary file name is returned as given. :class:`InputError` on an unknown name
    or constant, or on anything that is neither a string nor an integer."""
    text = _as_name(name)
    return text if _is_file_name(text) else _canonical(text)


def get_dictionary(name: DictionaryLike) -> cv2.aruco.Dictionary:
    """The OpenCV dictionary called ``name`` (case-insensitive; ``DICT_6X6_250`` and the integer
    ``cv2.aruco.DICT_6X6_250`` also accepted), or a custom one read from an OpenCV dictionary file when
    ``name`` ends in .yml/.yaml/.json/.xml. Every spelling of one dictionary returns the same object.

    >>> import cv2
    >>> get_dictionary(cv2.aruco.DICT_6X6_250) is get_dictionary("6x6_250")
    True
    """
    return _dictionary(canonical_name(name))


@cache
def _dictionary(name: str) -> cv2.aruco.Dictionary:
    if _is_file_name(name):
        return _read_dictionary_file(name)
    return cv2.aruco.getPredefinedDictionary(_TABLE[name][0])


def marker_bits(name: DictionaryLike) -> int:
    """Data bits per side of a marker of dictionary ``name`` (6 for ``6x6_250``), without the border."""
    key = canonical_name(name)
    if _is_file_name(key):
        return int(get_dictionary(key).markerSize)
    return _TABLE[key][1]


def dictionary_size(name: DictionaryLike) -> int:
    """How many marker IDs dictionary ``name`` holds."""
    return int(get_dictionary(name).bytesList.shape[0])
