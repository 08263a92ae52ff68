"""MOTChallenge data on disk: ``<sequence>/seqinfo.ini``, ``det/det.txt``, ``gt/gt.txt`` and tracker
result files.

Rows are ``frame, id, left, top, width, height, conf, x, y, z`` (det: ``id = -1``, ``conf`` the detector
score; gt: ``conf`` 0 marks a box to ignore; MOT16+ gt puts the class in column 8). Frames count from 1.
Boxes become ``xyxy = (left, top, left + width, top + height)`` and are written back the same way, so a
box read and written is unchanged (to 1e-3 px).
"""

from __future__ import annotations

import configparser
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import FileFormatError, InputError


@dataclass(frozen=True)
class MOTSequence:
    """One MOTChallenge sequence folder: ``name``, ``path``, ``frame_rate`` (frames/s), ``length``
    (frames), ``image_size`` (width, height) in pixels."""

    name: str
    path: Path
    frame_rate: float
    length: int
    image_size: tuple[int, int]

    @property
    def det_path(self) -> Path:
        return self.path / "det" / "det.txt"

    @property
    def gt_path(self) -> Path:
        return self.path / "gt" / "gt.txt"

    def detections(self, min_confidence: float | None = None) -> list[Detections]:
        """``det/det.txt`` as one :class:`Detections` per frame (index 0 = frame 1), class 0."""
        return read_mot_file(self.det_path, self.length, min_confidence=min_confidence)

    def ground_truth(self) -> list[Detections]:
        """``gt/gt.txt`` per frame: ``tracker_id`` = the gt id, ``confidence`` = the consider flag (0 or
        1), ``class_id`` = the class column where the file has integer classes (MOT16+), else 0."""
        return read_mot_file(self.gt_path, self.length, ground_truth=True)


def read_sequence(path: str | Path) -> MOTSequence:
    """A sequence from its folder's ``seqinfo.ini``; :class:`InputError` if the folder or file is
    missing, :class:`FileFormatError` if a field is missing or not a number."""
    folder = Path(path)
    ini = folder / "seqinfo.ini"
    if not ini.is_file():
        raise InputError(f"{folder} is not a MOTChallenge sequence: no seqinfo.ini")
    parser = configparser.ConfigParser()
    parser.read(ini)
    if "Sequence" not in parser:
        raise FileFormatError(ini, "Sequence", "section missing")
    sec = parser["Sequence"]

    def number(key: str) -> float:
        if key not in sec:
            raise FileFormatError(ini, key, "missing")
        try:
            return float(sec[key])
        except ValueError:
            raise FileFormatError(ini, key, f"not a number: {sec[key]!r}") from None

    return MOTSequence(
        name=sec.get("name", folder.name),
        path=folder,
        frame_rate=number("frameRate"),
        length=int(number("seqLength")),
        image_size=(int(number("imWidth")), int(number("imHeight"))),
    )


def list_sequences(data_dir: str | Path, names: Sequence[str] | None = None) -> list[MOTSequence]:
    """The sequences under ``data_dir`` (folders with a ``seqinfo.ini``, sorted by name), or the ones
    named, in the order given; :class:`InputError` for a name that is not there."""
    root = Path(data_dir)
    if not root.is_dir():
        raise InputError(f"MOT data folder {root} does not exist")
    if names is None:
        return [read_sequence(p) for p in sorted(root.iterdir()) if (p / "seqinfo.ini").is_file()]
    out = []
    for name in names:
        if not (root / name / "seqinfo.ini").is_file():
            raise InputError(f"no sequence {name!r} (with a seqinfo.ini) in {root}")
        out.append(read_sequence(root / name))
    return out


def _load_rows(path: Path) -> NDArray[np.float64]:
    if not path.is_file():
        raise InputError(f"MOT file {path} does not exist")
    text = path.read_text().strip()
    if not text:
        return np.zeros((0, 10))
    try:
        rows = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise FileFormatError(path, None, f"not comma-separated numbers ({exc})") from None
    if rows.shape[1] < 7:
        raise FileFormatError(path, None, f"needs at least 7 columns per row, got {rows.shape[1]}")
    return rows


def read_mot_file(
    path: str | Path,
    length: int | None = None,
    *,
    ground_truth: bool = False,
    min_confidence: float | None = None,
) -> list[Detections]:
    """A MOT text file as one :class:`Detections` per frame, index ``f - 1`` for frame ``f``; ``length``
    frames (default: the last frame in the file), empty where a frame has no rows. Tracker files and gt
    files carry their ids in ``tracker_id`` (``ground_truth`` also reads the class column, see
    :meth:`MOTSequence.ground_truth`); det files (all ids -1) have ``tracker_id`` None. Rows scoring
    below ``min_confidence`` are dropped. :class:`FileFormatError` for frames < 1 or beyond ``length``
    and negative sizes."""
    p = Path(path)
    rows = _load_rows(p)
    frames = rows[:, 0].astype(np.int64)
    if rows.shape[0] and (frames.min() < 1 or np.any(frames != rows[:, 0])):
        raise FileFormatError(p, "frame", "frames must be integers >= 1")
    n = int(length) if length is not None else int(frames.max(initial=0))
    if rows.shape[0] and frames.max() > n:
        raise FileFormatError(p, "frame", f"frame {int(frames.max())} is beyond the sequence length {n}")
    if np.any(rows[:, 4:6] < 0):
        raise FileFormatError(p, "width/height", "negative box size")
    if min_confidence is not None:
        keep = rows[:, 6] >= min_confidence
        rows, frames = rows[keep], frames[keep]
    order = np.argsort(frames, kind="stable")
    rows, frames = rows[order], frames[order]
    xyxy = np.empty((rows.shape[0], 4), np.float32)
    xyxy[:, :2] = rows[:, 2:4]
    xyxy[:, 2:] = rows[:, 2:4] + rows[:, 4:6]
    conf = rows[:, 6].astype(np.float32)
    ids = rows[:, 1].astype(np.int64)
    has_ids = bool(rows.shape[0]) and bool(np.any(ids != -1))
    cls = np.zeros(rows.shape[0], np.int32)
    if ground_truth and rows.shape[1] >= 8:
        c = rows[:, 7]
        if np.all(c == np.round(c)) and np.all(c >= 1):
            cls = c.astype(np.int32)
    bounds = np.searchsorted(frames, np.arange(1, n + 2))
    out = []
    for f in range(n):
        a, b = bounds[f], bounds[f + 1]
        out.append(
            Detections(
                xyxy=xyxy[a:b],
                confidence=conf[a:b],
                class_id=cls[a:b],
                tracker_id=ids[a:b] if (has_ids or ground_truth) else None,
            )
        )
    return out


def write_mot_file(path: str | Path, tracks: Iterable[Detections]) -> None:
    """Tracker output in MOTChallenge format: ``frame, id, left, top, width, height, conf, -1, -1, -1``,
    one item of ``tracks`` per frame starting at frame 1; every item needs ``tracker_id``."""
    lines: list[str] = []
    for f, det in enumerate(tracks, start=1):
        if len(det) == 0:
            continue
        if det.tracker_id is None:
            raise InputError(f"frame {f}: Detections without tracker_id cannot be written as tracks")
        b = det.xyxy.astype(np.float64)
        for tid, (x1, y1, x2, y2), c in zip(det.tracker_id.tolist(), b.tolist(), det.confidence.tolist()):
            lines.append(f"{f},{tid},{x1:.3f},{y1:.3f},{x2 - x1:.3f},{y2 - y1:.3f},{c:.4f},-1,-1,-1")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + ("\n" if lines else ""))
