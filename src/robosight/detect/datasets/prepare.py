"""Annotations and a folder of images -> a complete YOLO data set folder, all or nothing:
:func:`prepare_dataset`.

Every input is checked before the output folder is touched, the new data set is built in a temporary
folder beside it, and only then are its entries moved into place (the previous ones moved aside first,
and put back if a move fails). An error therefore leaves the output folder exactly as it was.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from robosight.detect.datasets.coco import coco_to_yolo
from robosight.detect.datasets.split import (
    SplitReport,
    check_split_arguments,
    find_images,
    split_dataset,
    trainable_suffixes,
    write_data_yaml,
)
from robosight.detect.datasets.voc import voc_to_yolo
from robosight.detect.datasets.yolo import ConversionReport
from robosight.errors import InputError, RobosightError
from robosight.files import check_writable

#: What :func:`prepare_dataset` writes in its output folder, and so replaces; anything else there (the
#: ``runs/`` that training writes beside ``data.yaml``, notes) is left alone.
DATASET_ENTRIES = (
    "all_labels",
    "images/train",
    "images/val",
    "labels/train",
    "labels/val",
    "labels/train.cache",
    "labels/val.cache",
    "data.yaml",
)
# Any of these in the output folder means a previous data set is there (replaced only with overwrite).
_PREVIOUS = ("data.yaml", "all_labels", "images", "labels")


@dataclass(frozen=True)
class PrepareReport:
    """What :func:`prepare_dataset` wrote: the conversion (label files under ``out_dir/all_labels``), the
    split (``out_dir/images|labels/train|val``) and the ``data.yaml`` to train on."""

    conversion: ConversionReport
    split: SplitReport
    data_yaml: Path


class _RestoreFailed(RobosightError):
    """A failed replacement whose previous entries could not all be put back (they are kept, not deleted)."""


def _exists(p: Path) -> bool:
    return p.exists() or p.is_symlink()


def _move(src: Path, dst: Path) -> None:
    os.replace(src, dst)


def _check_arguments(
    voc: object, coco: object, class_names: Sequence[str] | None, val_fraction: float, seed: int
) -> None:
    if (voc is None) == (coco is None):
        raise InputError("give exactly one of voc and coco")
    if coco is not None and class_names is not None:
        raise InputError("class_names applies to VOC annotations only (a COCO file names its own categories)")
    check_split_arguments(val_fraction, seed)


def _check_out(out: Path, overwrite: bool) -> None:
    """``out`` can take a data set: a folder (or nothing yet) whose previous data set may be replaced."""
    if not out.name:
        raise InputError(f"cannot write a data set into {out}: name a folder")
    if _exists(out) and not out.is_dir():
        raise InputError(f"cannot write a data set into {out}: it is not a folder")
    if out.is_dir():
        previous = [out / n for n in _PREVIOUS if _exists(out / n)]
        if previous and not overwrite:
            raise InputError(f"{previous[0]} exists (a previous data set in {out}); pass overwrite=True to replace it")
        for name in ("images", "labels"):
            if _exists(out / name) and not (out / name).is_dir():
                raise InputError(f"cannot write the data set: {out / name} is not a folder")
        check_writable(out / "data.yaml", overwrite=True)  # not a folder, and out is writable
    ancestor = out.parent
    while not _exists(ancestor):
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK):
        raise InputError(f"cannot write a data set into {out}: {ancestor} is not a writable folder")


def _check_apart(out: Path, inputs: dict[str, Path]) -> None:
    """No input lies in what the new data set replaces (it would be deleted with the previous one)."""
    replaced = [(out / name).resolve() for name in DATASET_ENTRIES]
    for what, p in inputs.items():
        q = p.resolve()
        for r in replaced:
            if q == r or r in q.parents:
                raise InputError(
                    f"the {what} {p} lie inside {r}, which the new data set replaces; copy them elsewhere first"
                )


def _make_dirs(folder: Path) -> list[Path]:
    """Make ``folder`` and its missing parents; return those made, outermost first."""
    missing: list[Path] = []
    p = folder
    while not _exists(p):
        missing.append(p)
        p = p.parent
    made: list[Path] = []
    for q in reversed(missing):
        q.mkdir()
        made.append(q)
    return made


def _remove_dirs(made: list[Path]) -> None:
    for d in reversed(made):
        try:
            d.rmdir()
        except OSError:
            pass  # not empty (someone else's file appeared): leave it


def _undo(done: list[tuple[Path, Path]]) -> bool:
    """Move every ``(src, dst)`` of ``done`` back, newest first; False if one could not be moved."""
    ok = True
    for src, dst in reversed(done):
        try:
            _move(dst, src)
        except OSError:
            ok = False
    return ok


def _swap_in(staging: Path, out: Path) -> None:
    """Replace the data set entries of ``out`` by those built in ``staging`` (the previous ones go to
    ``staging/.previous``); on any error every move is undone and ``out`` is as it was."""
    made: list[Path] = []
    trash = staging / ".previous"
    done: list[tuple[Path, Path]] = []
    try:
        made += _make_dirs(out / "images")
        made += _make_dirs(out / "labels")
        trash.mkdir()
        for i, name in enumerate(DATASET_ENTRIES):
            if _exists(out / name):
                _move(out / name, trash / str(i))
                done.append((out / name, trash / str(i)))
        for name in DATASET_ENTRIES:
            if _exists(staging / name):
                _move(staging / name, out / name)
                done.append((staging / name, out / name))
    except BaseException:
        if not _undo(done):
            raise _RestoreFailed(
                f"replacing the data set in {out} failed and not every previous file could be put back: "
                f"the previous ones are kept in {trash}"
            ) from None
        _remove_dirs(made)
        raise


def _build(
    staging: Path,
    out: Path,
    images_dir: Path,
    voc: str | Path | None,
    coco: str | Path | None,
    class_names: Sequence[str] | None,
    val_fraction: float,
    seed: int,
) -> PrepareReport:
    """The whole data set, written into ``staging``; the report names the paths it will have in ``out``."""
    labels = staging / "all_labels"
    if voc is not None:
        conversion = voc_to_yolo(voc, labels, class_names=class_names, images_dir=images_dir)
    elif coco is not None:
        conversion = coco_to_yolo(coco, labels, images_dir=images_dir)
    else:
        raise InputError("give exactly one of voc and coco")
    split = split_dataset(images_dir, labels, staging, val_fraction=val_fraction, seed=seed)
    write_data_yaml(staging, conversion.class_names, root=out)
    label_files = tuple(out / "all_labels" / p.name for p in conversion.label_files)
    return PrepareReport(
        conversion=dataclasses.replace(conversion, label_files=label_files),
        split=dataclasses.replace(split, out_dir=out),
        data_yaml=out / "data.yaml",
    )


def prepare_dataset(
    images_dir: str | Path,
    out_dir: str | Path,
    *,
    voc: str | Path | None = None,
    coco: str | Path | None = None,
    class_names: Sequence[str] | None = None,
    val_fraction: float = 0.2,
    seed: int = 0,
    overwrite: bool = False,
) -> PrepareReport:
    """Convert VOC (``voc``: an XML file or folder, :func:`voc_to_yolo` with ``class_names``) or COCO
    (``coco``: an instances JSON file, :func:`coco_to_yolo`) annotations of the images in ``images_dir``
    to YOLO labels, split them (:func:`split_dataset`, seeded) and write ``data.yaml``: a data set in
    ``out_dir`` (the entries :data:`DATASET_ENTRIES`; other files there are left alone).

    Every annotation must name an image in ``images_dir`` (:func:`find_images`; a COCO ``file_name``
    that leaves the folder is refused), and every image must be readable (:func:`check_images`); images
    without annotations become background images. All or nothing: the inputs are checked first, the data
    set is built in a temporary folder beside ``out_dir`` and moved into place at the end, so any error
    (bad input, a full disk, Ctrl-C) leaves ``out_dir`` exactly as it was and no temporary folder behind.

    Raises :class:`InputError` (or :class:`~robosight.errors.FileFormatError`, naming file and field) for
    bad arguments or input, and for an ``out_dir`` that holds a previous data set unless ``overwrite``.
    """
    images_dir, out = Path(images_dir), Path(out_dir)
    _check_arguments(voc, coco, class_names, val_fraction, seed)
    if not find_images(images_dir):
        raise InputError(f"no images ({', '.join(trainable_suffixes())}) in {images_dir}")
    work = Path(os.path.abspath(out))  # '.' and '..' resolved, links kept: the folder beside it is real
    _check_out(work, overwrite)
    given = (("VOC annotations", voc), ("COCO annotations", coco))
    inputs = {"images": images_dir, **{what: Path(p) for what, p in given if p is not None}}
    _check_apart(work, inputs)
    made = _make_dirs(work.parent)
    staging = Path(tempfile.mkdtemp(prefix=f".{work.name}.prepare-", dir=work.parent))
    try:
        report = _build(staging, out, images_dir, voc, coco, class_names, val_fraction, seed)
        _swap_in(staging, work)
    except _RestoreFailed:
        raise  # the previous files are in the staging folder: never delete it
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_dirs(made)
        raise
    shutil.rmtree(staging, ignore_errors=True)
    return report
