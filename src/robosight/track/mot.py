"""MOTChallenge data on disk: ``<sequence>/seqinfo.ini``, ``det/det.txt``, ``gt/gt.txt`` and tracker
result files.

Rows are ``frame, id, left, top, width, height, conf, x, y, z`` (det: ``id = -1``, ``conf`` the detector
score; MOT15 gt: ``conf`` 1 = score the box, 0 = ignore it, ``x, y, z`` world coordinates or -1). MOT16,
MOT17 and MOT20 ground truth has 9 columns instead: ``frame, id, left, top, width, height, conf, class,
visibility`` (see :data:`GT_FORMATS`). Frames count from 1. Boxes become ``xyxy = (left, top, left +
width, top + height)`` and are written back the same way, so a box read and written is unchanged (to
1e-3 px).

Every row is validated when read (:func:`read_mot_rows`): a bad row raises
:class:`~robosight.errors.FileFormatError` naming the file, the field, the line and the column (both
from 1). Blank lines are skipped, a trailing comma is allowed; everything else must be numbers.
"""

from __future__ import annotations

import configparser
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from robosight.checks import NUMBERS, check_number
from robosight.detect.detections import Detections
from robosight.errors import FileFormatError, InputError, ParameterError
from robosight.files import atomic_write, check_writable

MOT_COLUMNS = ("frame", "id", "left", "top", "width", "height", "conf", "x", "y", "z")
"""The columns of det, MOT15 gt and tracker result files (the last three may be left out)."""

GT_CLASS_COLUMNS = ("frame", "id", "left", "top", "width", "height", "conf", "class", "visibility")
"""The columns of MOT16 / MOT17 / MOT20 ground truth."""

GT_FORMATS = {
    "MOT15": "MOT15 layout: 7 or 10 columns, no class column",
    "MOT16": "MOT16/17/20 layout: 9 columns, with class and visibility",
}
"""Ground-truth layouts, by :func:`gt_format` name."""

GT_CLASSES = range(1, 14)
"""MOT16+ ground-truth classes (1 pedestrian … 13 crowd, TrackEval's numbering)."""

MAX_COORDINATE_PX = 1e7
"""Largest absolute box coordinate or size accepted, px (float32 keeps 1 px precision below it)."""

_MAX_ID = 2**53  # ids are read as float64: whole numbers are exact up to here


@dataclass(frozen=True)
class MOTRows:
    """The validated rows of one MOT text file: ``values`` (N, C) float64 in file order, ``line`` (N,) the
    1-based line number of each row, ``columns`` the C column names."""

    path: Path
    values: NDArray[np.float64]
    line: NDArray[np.int64]
    columns: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.values.shape[0])

    @property
    def frames(self) -> NDArray[np.int64]:
        return self.values[:, 0].astype(np.int64)


@dataclass(frozen=True)
class MOTSequence:
    """One MOTChallenge sequence folder: ``name``, ``path``, ``frame_rate`` (frames/s), ``length``
    (frames), ``image_size`` (width, height) in pixels; ``image_dir`` and ``image_ext``
    (``seqinfo.ini``'s ``imDir`` and ``imExt``; default ``img1`` and ``.jpg``) say where frame ``f``'s
    image would be: ``image_dir/{f:06d}{image_ext}`` (MOT15's public release has none; MOT16/17/20's do)."""

    name: str
    path: Path
    frame_rate: float
    length: int
    image_size: tuple[int, int]
    image_dir: str = "img1"
    image_ext: str = ".jpg"

    @property
    def det_path(self) -> Path:
        return self.path / "det" / "det.txt"

    @property
    def gt_path(self) -> Path:
        return self.path / "gt" / "gt.txt"

    def detections(self, min_confidence: float | None = None) -> list[Detections]:
        """``det/det.txt`` as one :class:`Detections` per frame (index 0 = frame 1), class 0. Errors as
        :func:`read_mot_file`."""
        return read_mot_file(self.det_path, self.length, min_confidence=min_confidence)

    def ground_truth(self) -> list[Detections]:
        """``gt/gt.txt`` per frame: ``tracker_id`` = the gt id, ``confidence`` = the consider flag (0 or
        1), ``class_id`` = the class column in MOT16+ ground truth (9 columns), else 0."""
        return read_mot_file(self.gt_path, self.length, ground_truth=True)

    def ground_truth_rows(self) -> MOTRows:
        """``gt/gt.txt``'s validated rows (frames within ``length``), see :func:`read_mot_rows`."""
        return read_mot_rows(self.gt_path, self.length, ground_truth=True)

    def image_paths(self) -> list[Path]:
        """Where each frame's image is (index 0 = frame 1), by the MOTChallenge naming, whether or not the
        files exist. :class:`FileFormatError` naming the field for an ``imDir`` or ``imExt`` that
        :func:`image_fields_problem` refuses (checked once, here)."""
        problem = image_fields_problem(self.image_dir, self.image_ext)
        if problem is not None:
            raise FileFormatError(self.path / "seqinfo.ini", *problem)
        folder = self.path / self.image_dir
        return [folder / f"{f:06d}{self.image_ext}" for f in range(1, self.length + 1)]

    def missing_image(self) -> Path | None:
        """The first frame image that is not a file (None: every one of the ``length`` frames has one).
        :class:`FileFormatError` as :meth:`image_paths`."""
        return next((p for p in self.image_paths() if not p.is_file()), None)

    def images(self) -> Iterator[NDArray[np.uint8]]:
        """The frames' images in order, read one at a time as grey (what camera-motion compensation uses;
        decoding grey skips the colour conversion). :class:`FileFormatError` for a missing file, one
        OpenCV cannot read, or one whose size is not ``image_size``."""
        import cv2

        for f, p in enumerate(self.image_paths(), start=1):
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) if p.is_file() else None
            if img is None:
                raise FileFormatError(p, None, "missing or not an image OpenCV can read (frame "
                                      f"{f} of sequence {self.name}; pass --no-cmc to track without images)")
            if (img.shape[1], img.shape[0]) != self.image_size:
                raise FileFormatError(p, None, f"is {img.shape[1]}x{img.shape[0]} but seqinfo.ini says "
                                      f"{self.image_size[0]}x{self.image_size[1]}")
            yield np.asarray(img, dtype=np.uint8)


# --- seqinfo.ini and sequence folders -------------------------------------------------------------------


def read_sequence(path: str | Path) -> MOTSequence:
    """A sequence from its folder's ``seqinfo.ini``. :class:`InputError` if the folder or file is
    missing; :class:`FileFormatError` (naming the key) if the ``[Sequence]`` section or one of
    ``seqLength``, ``imWidth``, ``imHeight``, ``frameRate`` is missing or not a positive number (whole
    for the first three), if the file is not an ini file, or if ``name`` differs from the folder's name
    (scorers find a sequence's files by its folder name). A missing ``name`` is the folder's."""
    folder = Path(path)
    ini = folder / "seqinfo.ini"
    if not ini.is_file():
        raise InputError(f"{folder} is not a MOTChallenge sequence: no seqinfo.ini")
    sec = _sequence_section(ini)

    def number(key: str, check: str) -> float | int:
        if key.lower() not in sec:
            raise FileFormatError(ini, key, "missing from section [Sequence]")
        try:
            return check_number(key, sec[key.lower()], NUMBERS[check])
        except ParameterError as exc:
            raise FileFormatError(ini, key, exc.problem) from None

    name = sec.get("name", folder.name).strip()
    if name != folder.name:
        raise FileFormatError(
            ini, "name", f"is {name!r} but the sequence folder is named {folder.name!r}; rename one so they match"
        )
    return MOTSequence(
        name=name,
        path=folder,
        frame_rate=float(number("frameRate", "fps")),
        length=int(number("seqLength", "seq_length")),
        image_size=(int(number("imWidth", "width")), int(number("imHeight", "height"))),
        image_dir=sec.get("imdir", "img1").strip(),  # checked where images are used (image_fields_problem)
        image_ext=sec.get("imext", ".jpg").strip(),
    )


def image_fields_problem(image_dir: str, image_ext: str) -> tuple[str, str] | None:
    """``(field, problem)`` for ``seqinfo.ini``'s ``imDir`` (one folder name inside the sequence folder,
    never a path out of it) or ``imExt`` (a suffix such as ``.jpg``), or None when both are sound."""
    if not image_dir or image_dir in (".", "..") or any(c in image_dir for c in "/\\:"):
        return "imDir", f"must be one folder name inside the sequence folder, got {image_dir!r}"
    if not re.fullmatch(r"\.[A-Za-z0-9]{1,8}", image_ext):
        return "imExt", f"must be a file suffix such as .jpg, got {image_ext!r}"
    return None


def _sequence_section(ini: Path) -> dict[str, str]:
    """The ``[Sequence]`` section of ``ini`` as a dict with lower-case keys; :class:`FileFormatError`
    for a file that is not ini text or has no such section."""
    parser = configparser.ConfigParser(interpolation=None)  # '%' in a value is text, not a template
    try:
        parser.read_string(ini.read_text(encoding="utf-8-sig"), source=str(ini))
    except UnicodeDecodeError:
        raise FileFormatError(ini, None, "not a text file") from None
    except configparser.Error as exc:
        problem = " ".join(str(exc).split())  # one line
        raise FileFormatError(ini, None, f"not an ini file: {problem}") from None
    if "Sequence" not in parser:
        found = ", ".join(f"[{s}]" for s in parser.sections()) or "none"
        raise FileFormatError(ini, "Sequence", f"section [Sequence] missing (sections found: {found})")
    return {k.lower(): v for k, v in parser["Sequence"].items()}


def _sequence_folders(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.is_dir() and (p / "seqinfo.ini").is_file())


def find_sequence_root(data_dir: str | Path) -> Path:
    """The folder whose subfolders are the sequences: ``data_dir`` itself if some of its subfolders
    have a ``seqinfo.ini``, else its one subfolder that has such subfolders (``MOT17/train``). An
    :class:`InputError` says where sequences were looked for: when ``data_dir`` does not exist, when no
    sequence is found two levels down, or when several subfolders hold sequences (``train`` and
    ``test``: name one)."""
    root = Path(data_dir)
    if not root.is_dir():
        raise InputError(f"MOT data folder {root} does not exist")
    if _sequence_folders(root):
        return root
    subs = sorted(p for p in root.iterdir() if p.is_dir())
    holders = [p for p in subs if _sequence_folders(p)]
    if len(holders) == 1:
        return holders[0]
    if holders:
        names = ", ".join(str(p) for p in holders)
        raise InputError(f"{root} holds sequence folders in several subfolders ({names}): pass one of them")
    if (root / "seqinfo.ini").is_file():
        raise InputError(f"{root} is itself a sequence folder: pass its parent {root.parent} "
                         f"(and the sequence name {root.name!r} to score only this one)")
    hint = ""
    no_ini = [p.name for p in subs if (p / "gt").is_dir() or (p / "det").is_dir()]
    if no_ini:
        hint = f"; {', '.join(no_ini[:5])}{' …' if len(no_ini) > 5 else ''} ha{'s' if len(no_ini) == 1 else 've'} gt/ or det/ but no seqinfo.ini"
    raise InputError(
        f"no MOTChallenge sequences in {root}: looked for {root}/*/seqinfo.ini and {root}/*/*/seqinfo.ini{hint}"
    )


def list_sequences(data_dir: str | Path, names: Sequence[str] | None = None) -> list[MOTSequence]:
    """The sequences under ``data_dir`` (see :func:`find_sequence_root`; folders with a
    ``seqinfo.ini``, sorted by name), or the ones named, in the order given. :class:`InputError` for a
    name that is not there (the message lists those that are), a repeated name, an empty list or a
    single string instead of a list, and (listing all) for a folder with ``gt/`` or ``det/`` but no
    ``seqinfo.ini`` file, which would silently be left out; errors of :func:`read_sequence` for a bad
    ``seqinfo.ini``."""
    if names is not None:
        names = _check_names(names)
    root = find_sequence_root(data_dir)
    found = _sequence_folders(root)
    if names is None:
        _refuse_left_out(root, found)
        return [read_sequence(p) for p in found]
    known = {p.name for p in found}
    out = []
    for name in names:
        if name not in known:
            have = sorted(known)
            listing = ", ".join(have[:20]) + (" …" if len(have) > 20 else "")
            raise InputError(f"no sequence {name!r} (with a seqinfo.ini) in {root}; its sequences are: {listing}")
        out.append(read_sequence(root / name))
    return out


def _refuse_left_out(root: Path, found: Sequence[Path]) -> None:
    """:class:`InputError` for a folder of ``root`` that looks like a sequence (it has ``gt/`` or ``det/``)
    but has no ``seqinfo.ini`` file: scoring "all sequences" without it would silently score fewer."""
    have = set(found)
    for p in sorted(root.iterdir()):
        if p.is_dir() and p not in have and ((p / "gt").is_dir() or (p / "det").is_dir()):
            raise InputError(
                f"{p} has gt/ or det/ but no seqinfo.ini file, so it would be left out of all sequences of {root}: "
                "add its seqinfo.ini ([Sequence] with seqLength, imWidth, imHeight, frameRate), move the folder "
                "out, or name the sequences to use"
            )


def _check_names(names: Sequence[str]) -> list[str]:
    if isinstance(names, (str, bytes)):
        raise InputError(f"sequences must be a list of sequence names, got the string {names!r}")
    out = list(names)
    if not out:
        raise InputError("sequences is empty: name at least one sequence, or pass None for all")
    bad = [n for n in out if not isinstance(n, str) or not n.strip()]
    if bad:
        raise InputError(f"sequences must be non-empty names, got {bad[0]!r}")
    seen: set[str] = set()
    for n in out:
        if n in seen:
            raise InputError(f"sequences: {n!r} is named twice")
        seen.add(n)
    return out


# --- MOT text files -------------------------------------------------------------------------------------


def gt_format(n_columns: int) -> str:
    """The ground-truth layout of a file with ``n_columns`` columns: ``"MOT15"`` (7 or 10) or ``"MOT16"``
    (9: class and visibility, used by MOT16, MOT17 and MOT20); :class:`InputError` for other counts."""
    if n_columns in (7, 10):
        return "MOT15"
    if n_columns == 9:
        return "MOT16"
    raise InputError(f"ground truth with {n_columns} columns is neither of {'; '.join(GT_FORMATS.values())}")


def column_names(n_columns: int, ground_truth: bool = False) -> tuple[str, ...]:
    """The names of a MOT file's ``n_columns`` columns (MOT16+ names for 9-column ground truth)."""
    if ground_truth and n_columns == 9:
        return GT_CLASS_COLUMNS
    return MOT_COLUMNS[:n_columns]


def _split_rows(path: Path) -> tuple[list[int], list[list[str]]]:
    """The non-blank lines of ``path`` as (1-based line numbers, cells split at commas)."""
    if not path.is_file():
        what = ("is a folder, not a text file" if path.is_dir() else
                "is a symbolic link to nothing (broken, or a loop)" if path.is_symlink() else "does not exist")
        raise InputError(f"MOT file {path} {what}")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FileFormatError(path, None, f"not a text file (byte {exc.start} is not UTF-8)") from None
    numbers: list[int] = []
    cells: list[list[str]] = []
    for i, line in enumerate(text.split("\n"), start=1):
        s = line.strip()
        if not s:
            continue
        parts = [c.strip() for c in s.split(",")]
        if len(parts) > 1 and parts[-1] == "":
            parts.pop()  # a trailing comma, as some writers leave
        numbers.append(i)
        cells.append(parts)
    return numbers, cells


def _parse_numbers(path: Path, numbers: list[int], cells: list[list[str]], names: tuple[str, ...]) -> NDArray[np.float64]:
    """The cells as an (N, C) float64 array; :class:`FileFormatError` at the first cell that is not a
    finite number (NaN, inf, text, empty, or too large for float32)."""
    try:
        values = np.array(cells, dtype=np.float64)
    except (ValueError, OverflowError):  # find the cell, with Python's parser (the slow path)
        values = np.array([[_cell(path, ln, j, c, names) for j, c in enumerate(row)]
                           for ln, row in zip(numbers, cells)], dtype=np.float64)
    with np.errstate(over="ignore"):
        bad = ~np.isfinite(values.astype(np.float32))
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad)[0])
        raise FileFormatError(
            path, names[c], f"line {numbers[r]}, column {c + 1}: {cells[r][c]!r} is not a finite number"
        )
    return values


def _cell(path: Path, line: int, col: int, cell: str, names: tuple[str, ...]) -> float:
    try:
        return float(cell)
    except ValueError:
        what = "empty" if cell == "" else f"not a number: {cell!r}"
        raise FileFormatError(path, names[col], f"line {line}, column {col + 1}: {what}") from None


def _fail_at(rows: MOTRows, mask: NDArray[np.bool_], col: int, problem: str) -> None:
    """:class:`FileFormatError` at the first row in ``mask`` (if any), in column ``col``; ``problem``
    may use ``{v}`` for the offending value."""
    hit = np.flatnonzero(mask)
    if hit.size:
        k = int(hit[0])
        v = rows.values[k, col]
        text = f"{v:g}" if abs(v) < 1e15 else repr(float(v))
        raise FileFormatError(
            rows.path, rows.columns[col], f"line {int(rows.line[k])}, column {col + 1}: {problem.format(v=text)}"
        )


def _whole(x: NDArray[np.float64]) -> NDArray[np.bool_]:
    return (x == np.round(x)) & (np.abs(x) <= _MAX_ID)


def _check_rows(rows: MOTRows, length: int | None, ground_truth: bool) -> None:
    """Row-level rules (see :func:`read_mot_rows`); the first broken one raises."""
    v = rows.values
    frame, ids = v[:, 0], v[:, 1]
    limit = length if length is not None else int(NUMBERS["seq_length"].hi or 0)
    _fail_at(rows, ~_whole(frame) | (frame < 1), 0, "frames are whole numbers from 1 (MOT counts frames from 1), got {v}")
    beyond = "is beyond the sequence length {n} (seqLength)" if length is not None else "is beyond the largest supported frame {n}"
    _fail_at(rows, frame > limit, 0, "frame {v} " + beyond.format(n=limit))
    _fail_at(rows, ~_whole(ids), 1, "ids are whole numbers, got {v}")
    if ground_truth:
        _fail_at(rows, ids < 0, 1, "ground-truth ids are whole numbers >= 0, got {v}")
    else:
        _fail_at(rows, ids < -1, 1, "ids are -1 (a detection) or whole numbers >= 0 (a track), got {v}")
        det = ids == -1
        if det.any() and not det.all():
            first_track = int(rows.line[np.flatnonzero(~det)[0]])
            _fail_at(rows, det, 1, f"id {{v}} (a detection) in a file of tracks (line {first_track} has an id): "
                     "a file holds either detections (every id -1) or tracks (ids >= 0)")
    for c in (2, 3, 4, 5):
        _fail_at(rows, np.abs(v[:, c]) > MAX_COORDINATE_PX, c, f"{{v}} px is beyond ±{MAX_COORDINATE_PX:g} px")
    _fail_at(rows, v[:, 4] < 0, 4, "negative width {v} px")
    _fail_at(rows, v[:, 5] < 0, 5, "negative height {v} px")
    if ground_truth:
        _fail_at(rows, (v[:, 6] != 0) & (v[:, 6] != 1), 6,
                 "ground truth marks a box to score with 1 and one to ignore with 0, got {v}")
        if rows.columns == GT_CLASS_COLUMNS:
            cls = v[:, 7]
            _fail_at(rows, ~_whole(cls) | (cls < GT_CLASSES.start) | (cls >= GT_CLASSES.stop), 7,
                     "MOT16+ classes are whole numbers 1 to 13 (1 = pedestrian), got {v}")
            _fail_at(rows, (v[:, 8] < 0) | (v[:, 8] > 1), 8, "visibility is a fraction in [0, 1], got {v}")
    _check_unique_ids(rows, ids != -1)


def _check_unique_ids(rows: MOTRows, tracked: NDArray[np.bool_]) -> None:
    """Each (frame, id) at most once among the ``tracked`` rows (an id is one box in a frame)."""
    sel = np.flatnonzero(tracked)
    if sel.size < 2:
        return
    frame, ids = rows.values[sel, 0], rows.values[sel, 1]
    order = sel[np.lexsort((ids, frame))]  # stable: of two equal keys the earlier row comes first
    f, i = rows.values[order, 0], rows.values[order, 1]
    same = np.flatnonzero((f[1:] == f[:-1]) & (i[1:] == i[:-1]))
    if same.size:
        first, again = order[same[0]], order[same[0] + 1]
        raise FileFormatError(
            rows.path, "id",
            f"line {int(rows.line[again])}, column 2: frame {int(f[same[0]])} has id {int(i[same[0]])} twice "
            f"(also on line {int(rows.line[first])}); an id names one box per frame",
        )


def read_mot_rows(path: str | Path, length: int | None = None, *, ground_truth: bool = False) -> MOTRows:
    """Every row of a MOT text file, validated (see :class:`MOTRows`). ``length`` (frames) bounds the
    frame column (default: no bound below 1,000,000).

    :class:`InputError` for a missing file or a bad ``length``; :class:`FileFormatError` naming the
    line and column for: a row with fewer than 7 or more than 10 columns, or with a different number of
    columns than the first row; a cell that is not a finite number (text, empty, NaN, inf); a frame that
    is not a whole number in ``[1, length]``; an id that is not whole (ground truth: >= 0; other files:
    all -1 for detections or all >= 0 for tracks); a negative width or height; a coordinate beyond
    :data:`MAX_COORDINATE_PX`; the same (frame, id) twice. Ground truth must have 7, 9 or 10 columns
    (:data:`GT_FORMATS`), a ``conf`` of 0 or 1 and, with 9 columns, a class 1-13 and a visibility in
    [0, 1]. An empty file gives no rows (the scorer refuses empty ground truth)."""
    p = Path(path)
    if length is not None:
        length = int(check_number("length", length, NUMBERS["seq_length"]))
    numbers, cells = _split_rows(p)
    if not cells:
        return MOTRows(p, np.zeros((0, 10)), np.zeros(0, np.int64), MOT_COLUMNS)
    width = np.fromiter(map(len, cells), np.int64, len(cells))
    n = int(width[0])
    if not 7 <= n <= 10:
        raise FileFormatError(p, None, f"line {numbers[0]}: {n} column(s); a MOT row has 7 to 10 comma-separated "
                              "columns (frame, id, left, top, width, height, conf[, x, y, z])")
    ragged = np.flatnonzero(width != n)
    if ragged.size:
        k = int(ragged[0])
        raise FileFormatError(p, None, f"line {numbers[k]}: {int(width[k])} columns, but line {numbers[0]} has {n}; "
                              "every row needs the same number of columns")
    if ground_truth:
        try:
            gt_format(n)
        except InputError as exc:
            raise FileFormatError(p, None, f"line {numbers[0]}: {exc}") from None
    names = column_names(n, ground_truth)
    rows = MOTRows(p, _parse_numbers(p, numbers, cells, names), np.asarray(numbers, np.int64), names)
    _check_rows(rows, length, ground_truth)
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
    below ``min_confidence`` (any finite number, else :class:`~robosight.errors.ParameterError`) are
    dropped. Every row is validated first: the errors of :func:`read_mot_rows`."""
    if min_confidence is not None:
        min_confidence = float(check_number("min_confidence", min_confidence, NUMBERS["mot_min_confidence"]))
    table = read_mot_rows(path, length, ground_truth=ground_truth)
    rows, frames = table.values, table.frames
    n = int(length) if length is not None else int(frames.max(initial=0))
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
    if ground_truth and table.columns == GT_CLASS_COLUMNS:
        cls = rows[:, 7].astype(np.int32)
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


def write_mot_file(path: str | Path, tracks: Iterable[Detections], overwrite: bool = False) -> None:
    """Tracker output in MOTChallenge format: ``frame, id, left, top, width, height, conf, -1, -1, -1``,
    one item of ``tracks`` per frame starting at frame 1; every non-empty item needs ``tracker_id``
    (:class:`InputError` naming the frame otherwise). Written atomically; an existing file is refused
    (before anything is computed) unless ``overwrite``."""
    check_writable(path, overwrite, make_parents=True)
    lines: list[str] = []
    for f, det in enumerate(tracks, start=1):
        if len(det) == 0:
            continue
        if det.tracker_id is None:
            raise InputError(f"frame {f}: Detections without tracker_id cannot be written as tracks")
        b = det.xyxy.astype(np.float64)
        for tid, (x1, y1, x2, y2), c in zip(det.tracker_id.tolist(), b.tolist(), det.confidence.tolist()):
            lines.append(f"{f},{tid},{x1:.3f},{y1:.3f},{x2 - x1:.3f},{y2 - y1:.3f},{c:.4f},-1,-1,-1")
    atomic_write(path, "\n".join(lines) + ("\n" if lines else ""), overwrite, make_parents=True)
