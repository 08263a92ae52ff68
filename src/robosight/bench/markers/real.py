"""The real-photo bench: the ids robosight and OpenCV's default detector find in OpenCV's ArUco tutorial
photographs (no ground truth), their times, and its table."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.bench.markers.common import opencv_method
from robosight.environment import environment, environment_line
from robosight.errors import InputError
from robosight.markers import MarkerDetector

#: OpenCV's ArUco tutorial photographs (all DICT_6X6_250). gboriginal.png is left out: its markers are a
#: custom dictionary (see tests/markers/test_real_images.py).
REAL_PHOTOS = ("singlemarkersoriginal.jpg", "choriginal.jpg", "chocclusion_original.jpg",
               "img_00.jpg", "img_01.jpg", "img_02.jpg", "img_03.jpg")


@dataclass(frozen=True)
class RealPhotoRow:
    name: str
    size: tuple[int, int]  # (width, height) px
    ids: tuple[int, ...]  # robosight, sorted, with multiplicity
    opencv_ids: tuple[int, ...]
    ms: float  # median over the repeats
    opencv_ms: float


@dataclass
class RealPhotoReport:
    folder: Path
    dictionary: str
    rows: list[RealPhotoRow]
    skipped: list[str]  # "name (why)"
    environment: dict[str, str]


def run_real_photo_bench(folder: str | Path, dictionary: str = "6x6_250", names: Sequence[str] = REAL_PHOTOS,
                         repeats: int = 3) -> RealPhotoReport:
    """The ids robosight's :class:`MarkerDetector` and OpenCV's default ``ArucoDetector`` find in the
    photographs ``names`` of ``folder`` (no ground truth: the table compares the two), and each one's
    median time over ``repeats`` runs (alternating order). Images that are absent or unreadable are listed
    as skipped. Raises :class:`InputError` when ``folder`` is not a folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"real-photo folder {folder} does not exist or is not a folder")
    ours = MarkerDetector(dictionary)
    opencv = opencv_method(dictionary, cv2.aruco.CORNER_REFINE_NONE)
    rows, skipped = [], []
    for name in names:
        path = folder / name
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if path.is_file() else None
        if gray is None:
            skipped.append(f"{name} ({'absent' if not path.is_file() else 'unreadable'})")
            continue
        gray = cast(NDArray[np.uint8], gray)  # IMREAD_GRAYSCALE: 8-bit
        times: dict[str, list[float]] = {"ours": [], "opencv": []}
        found: dict[str, NDArray] = {}
        for r in range(max(1, repeats)):
            for key in (("ours", "opencv") if r % 2 == 0 else ("opencv", "ours")):
                t0 = time.perf_counter()
                ids = ours(gray).ids if key == "ours" else opencv(gray)[0]
                times[key].append(1000 * (time.perf_counter() - t0))
                found[key] = np.asarray(ids).reshape(-1)
        rows.append(RealPhotoRow(name, (gray.shape[1], gray.shape[0]), tuple(sorted(int(i) for i in found["ours"])),
                                 tuple(sorted(int(i) for i in found["opencv"])), float(np.median(times["ours"])),
                                 float(np.median(times["opencv"]))))
    return RealPhotoReport(folder, dictionary, rows, skipped, environment())


def _ids_text(ids: Sequence[int] | Counter) -> str:
    if isinstance(ids, Counter):
        ids = sorted(ids.elements())
    return ", ".join(str(i) for i in ids) if len(ids) else "–"


def format_real_photo_report(rep: RealPhotoReport) -> str:
    """The real-photo bench as a Markdown table: ids per detector, the differences, time per image."""
    lines = [
        f"# Real photos: OpenCV's ArUco tutorial images in {rep.folder} ({rep.dictionary}); ids with multiplicity",
        "",
        "| image | size | robosight ids | OpenCV default ids | missed vs OpenCV | extra vs OpenCV | "
        "robosight ms | OpenCV ms | ms ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    missed_all = extra_all = 0
    for r in rep.rows:
        ours, base = Counter(r.ids), Counter(r.opencv_ids)
        missed, extra = base - ours, ours - base
        missed_all += sum(missed.values())
        extra_all += sum(extra.values())
        lines.append(f"| {r.name} | {r.size[0]}x{r.size[1]} | {_ids_text(r.ids)} | {_ids_text(r.opencv_ids)} | "
                     f"{_ids_text(missed)} | {_ids_text(extra)} | {r.ms:.1f} | {r.opencv_ms:.1f} | "
                     f"{r.ms / r.opencv_ms:.2f} |")
    if rep.rows:
        ms = sum(r.ms for r in rep.rows)
        base_ms = sum(r.opencv_ms for r in rep.rows)
        lines.append(f"| all {len(rep.rows)} | | {sum(len(r.ids) for r in rep.rows)} | "
                     f"{sum(len(r.opencv_ids) for r in rep.rows)} | {missed_all} | {extra_all} | {ms:.1f} | "
                     f"{base_ms:.1f} | {ms / base_ms:.2f} |")
    lines += ["", "No ground truth: \"missed\" are ids OpenCV's default detector found and robosight did not, "
              "\"extra\" the reverse (a real marker OpenCV missed, or a false positive). ms: median of repeated "
              "runs; ratio robosight / OpenCV."]
    if rep.skipped:
        lines += ["", "Skipped: " + ", ".join(rep.skipped) + "."]
    lines += ["", environment_line(rep.environment), ""]
    return "\n".join(lines)
