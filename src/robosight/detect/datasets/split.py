"""A seeded train/val split of images and their YOLO labels (:func:`split_dataset`) and the Ultralytics
dataset file that points at it (:func:`write_data_yaml`)."""

from __future__ import annotations

import hashlib
import math
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import yaml

from robosight.detect.datasets.yolo import check_class_names
from robosight.errors import FrameError, InputError
from robosight.files import atomic_write
from robosight.imagefile import IMAGE_SUFFIXES as PROJECT_IMAGE_SUFFIXES
from robosight.imagefile import read_image

#: Image file suffixes (lower case) that Ultralytics trains on. Which files are images is decided by the
#: project's one list, :data:`robosight.imagefile.IMAGE_SUFFIXES` (:func:`find_images`); this set only
#: says which of those Ultralytics can use.
IMAGE_SUFFIXES = frozenset(
    {".avif", ".bmp", ".dng", ".heic", ".heif", ".jp2", ".jpeg", ".jpg", ".mpo", ".png", ".tif", ".tiff", ".webp"}
)


# --------------------------------------------------------------------------------------------------
# Which files are images
# --------------------------------------------------------------------------------------------------


def trainable_suffixes() -> tuple[str, ...]:
    """The image suffixes :func:`find_images` takes without complaint (the project's, that Ultralytics trains on)."""
    return tuple(s for s in PROJECT_IMAGE_SUFFIXES if s in IMAGE_SUFFIXES)


def find_images(images_dir: str | Path) -> list[Path]:
    """The images directly in ``images_dir``, sorted by name: every entry that is not a folder and whose
    suffix (any case) is one of the project's image suffixes (:data:`robosight.imagefile.IMAGE_SUFFIXES`,
    as every image folder source reads them). Other files (``notes.txt``, ``photo.heic``) are ignored.

    Raises :class:`InputError` when ``images_dir`` is not a folder, and for an image in a format the
    project reads but Ultralytics does not train on (``.pgm``, ``.ppm``, ``.pbm``), naming it. Whether
    the files decode is :func:`check_images`' job.
    """
    folder = Path(images_dir)
    if not folder.is_dir():
        raise InputError(f"images_dir is not a folder: {folder}")
    images = sorted(p for p in folder.iterdir() if p.suffix.lower() in PROJECT_IMAGE_SUFFIXES and not p.is_dir())
    for p in images:
        if p.suffix.lower() not in IMAGE_SUFFIXES:
            raise InputError(
                f"{p}: Ultralytics does not train on {p.suffix.lower()} images; convert it to .png (or remove it)"
            )
    return images


def check_images(images: Sequence[Path], where: str | Path) -> None:
    """Read every image in ``images`` with :func:`robosight.imagefile.read_image` (the project's one
    reader: empty, truncated, corrupt, 16-bit or transparent files are refused, and so is anything that is
    not a regular file). Raises one :class:`InputError` that gives the first problem, naming its file, and
    how many of the images in ``where`` are unreadable; a data set with an unreadable image is refused as
    a whole rather than trained on without it (its boxes would be lost without a word)."""
    problems: list[str] = []
    for p in images:
        try:
            read_image(p)
        except (FrameError, InputError) as exc:
            problems.append(str(exc))
    if problems:
        raise InputError(
            f"{problems[0]} ({len(problems)} of {len(images)} image files in {where} are not readable images; "
            "fix or remove them)"
        )


# --------------------------------------------------------------------------------------------------
# Reports
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SplitReport:
    """Where :func:`split_dataset` put each image (file names, sorted).

    ``background`` lists images that had no label file and were given an empty one (they are also in
    ``train`` or ``val``); ``skipped`` lists images left out because they had no label file
    (``missing_label="skip"``); ``orphan_labels`` lists label files with no image (ignored).
    """

    out_dir: Path
    train: tuple[str, ...]
    val: tuple[str, ...]
    background: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()
    orphan_labels: tuple[str, ...] = ()

    @property
    def n_train(self) -> int:
        return len(self.train)

    @property
    def n_val(self) -> int:
        return len(self.val)


# --------------------------------------------------------------------------------------------------
# Train/val split and data.yaml
# --------------------------------------------------------------------------------------------------


def _split_key(seed: int, name: str) -> bytes:
    # A hash rather than a NumPy permutation: the same on every platform and NumPy version, and adding
    # images to a folder leaves the others where they were (only the val count shifts).
    return hashlib.sha256(f"{seed}\0{name}".encode()).digest()


def _place(src: Path, dst: Path, link: str) -> None:
    if link == "copy":
        shutil.copy2(src, dst)
    elif link == "symlink":
        os.symlink(src.resolve(), dst)
    else:
        os.link(src, dst)


def check_split_arguments(
    val_fraction: float, seed: int, link: str = "copy", missing_label: str = "background"
) -> None:
    """:class:`InputError` naming the first of :func:`split_dataset`'s arguments that is out of range."""
    if isinstance(val_fraction, bool) or not isinstance(val_fraction, (int, float)) or not 0 < val_fraction < 1:
        raise InputError(f"val_fraction must be a number in (0, 1), got {val_fraction!r}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InputError(f"seed must be an integer, got {seed!r}")
    if link not in ("copy", "symlink", "hardlink"):
        raise InputError(f"link must be 'copy', 'symlink' or 'hardlink', got {link!r}")
    if missing_label not in ("background", "skip", "error"):
        raise InputError(f"missing_label must be 'background', 'skip' or 'error', got {missing_label!r}")


def _unique_stems(images: Sequence[Path]) -> set[str]:
    by_stem: dict[str, Path] = {}
    for p in images:
        if p.stem in by_stem:
            raise InputError(
                f"{by_stem[p.stem].name} and {p.name} share the stem {p.stem!r}; "
                "Ultralytics pairs images and labels by stem, so rename one"
            )
        by_stem[p.stem] = p
    return set(by_stem)


def _pair_labels(
    images: Sequence[Path], labels_dir: Path, missing_label: str
) -> tuple[list[Path], list[str], list[str]]:
    """``(usable, background, skipped)``: the images that go into the split, and those without a label."""
    background: list[str] = []
    skipped: list[str] = []
    usable: list[Path] = []
    for p in images:
        if (labels_dir / f"{p.stem}.txt").is_file():
            usable.append(p)
        elif missing_label == "error":
            raise InputError(f"no label file {labels_dir / (p.stem + '.txt')} for image {p.name}")
        elif missing_label == "skip":
            skipped.append(p.name)
        else:
            background.append(p.name)
            usable.append(p)
    return usable, background, skipped


def _clear_split_dirs(out: Path, overwrite: bool) -> None:
    split_dirs = [out / kind / split for kind in ("images", "labels") for split in ("train", "val")]
    busy = [d for d in split_dirs if d.exists() and (not d.is_dir() or any(d.iterdir()))]
    if busy and not overwrite:
        raise InputError(f"{busy[0]} already holds files; pass overwrite=True to replace the split in {out}")
    for d in split_dirs:
        if d.is_symlink() or d.is_file():
            d.unlink()
        elif d.is_dir():
            shutil.rmtree(d)
        d.mkdir(parents=True, exist_ok=True)
    for split in ("train", "val"):
        cache = out / "labels" / f"{split}.cache"
        if cache.is_file():
            cache.unlink()


def split_dataset(
    images_dir: str | Path,
    labels_dir: str | Path,
    out_dir: str | Path,
    val_fraction: float = 0.2,
    seed: int = 0,
    *,
    link: Literal["copy", "symlink", "hardlink"] = "copy",
    missing_label: Literal["background", "skip", "error"] = "background",
    overwrite: bool = False,
) -> SplitReport:
    """Split images and their YOLO labels into ``out_dir/images/{train,val}`` and ``out_dir/labels/{train,val}``.

    Images are the files directly in ``images_dir`` that :func:`find_images` names (the project's image
    suffixes, any case); each must be a readable image (:func:`check_images`). The label of ``NAME.jpg``
    is ``labels_dir/NAME.txt``. Every image goes to exactly one split:
    ``round(val_fraction * n)`` of them (at least 1, at most ``n - 1``) to ``val``, chosen by a seeded hash
    of the file name — the same seed and files give the same split on any machine, a different seed a
    different one. Images are copied, symlinked (absolute targets) or hard-linked (``link``); label files
    are always copied.

    An image without a label file is, by ``missing_label``: given an empty label file (``"background"``,
    the default — Ultralytics trains on it as an image with no objects; listed in
    ``report.background``), left out (``"skip"``, listed in ``report.skipped``) or an :class:`InputError`
    (``"error"``). Label files without an image are ignored and listed in ``report.orphan_labels``.

    Raises :class:`InputError` for a missing folder, ``val_fraction`` outside (0, 1), fewer than 2 images,
    an unreadable image, two images with the same stem, or an ``out_dir`` whose split folders already hold
    files (pass ``overwrite=True`` to delete those four folders and Ultralytics' ``labels/{train,val}.cache``
    first). Every check is made before anything in ``out_dir`` is deleted or written. The split folders are
    replaced in place; :func:`robosight.detect.datasets.prepare_dataset` replaces a whole data set all or
    nothing.
    """
    images_dir, labels_dir, out = Path(images_dir), Path(labels_dir), Path(out_dir)
    for what, p in (("images_dir", images_dir), ("labels_dir", labels_dir)):
        if not p.is_dir():
            raise InputError(f"{what} is not a folder: {p}")
    check_split_arguments(val_fraction, seed, link, missing_label)

    images = find_images(images_dir)
    stems = _unique_stems(images)
    usable, background, skipped = _pair_labels(images, labels_dir, missing_label)
    orphans = sorted(
        q.name for q in labels_dir.iterdir() if q.is_file() and q.suffix == ".txt" and q.stem not in stems
    )
    n = len(usable)
    if n < 2:
        raise InputError(f"need at least 2 images to split, found {n} in {images_dir}")
    check_images(usable, images_dir)
    n_val = min(max(math.floor(val_fraction * n + 0.5), 1), n - 1)
    order = sorted(usable, key=lambda p: _split_key(seed, p.name))
    val_set = {p.name for p in order[:n_val]}

    _clear_split_dirs(out, overwrite)
    no_label = set(background)
    for p in usable:
        split = "val" if p.name in val_set else "train"
        _place(p, out / "images" / split / p.name, link)
        dst_label = out / "labels" / split / f"{p.stem}.txt"
        if p.name in no_label:
            atomic_write(dst_label, "", overwrite=True)
        else:
            shutil.copyfile(labels_dir / f"{p.stem}.txt", dst_label)
    return SplitReport(
        out_dir=out,
        train=tuple(sorted(p.name for p in usable if p.name not in val_set)),
        val=tuple(sorted(val_set)),
        background=tuple(background),
        skipped=tuple(skipped),
        orphan_labels=tuple(orphans),
    )


def write_data_yaml(
    out_dir: str | Path,
    class_names: Sequence[str],
    train: str = "images/train",
    val: str = "images/val",
    *,
    filename: str = "data.yaml",
    overwrite: bool = False,
    root: str | Path | None = None,
) -> Path:
    """Write an Ultralytics dataset file ``out_dir/filename`` (atomically; an existing one is refused
    unless ``overwrite``) and return its path.

    Content: ``path`` (``root``, default ``out_dir``, made absolute, so Ultralytics does not resolve it
    against its own datasets folder; give ``root`` when ``out_dir`` is a staging folder that will be moved
    there), ``train`` and ``val`` (relative to ``path``), and ``names`` as ``{id: name}``.
    Raises :class:`InputError` for empty, non-string or duplicate class names.
    """
    names = check_class_names(class_names)
    if not names:
        raise InputError("class_names is empty; a detector needs at least one class")
    for what, value in (("train", train), ("val", val)):
        if not isinstance(value, str) or not value:
            raise InputError(f"{what} must be a non-empty path string, got {value!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = Path(root) if root is not None else out
    content = {"path": str(path.resolve()), "train": train, "val": val, "names": dict(enumerate(names))}
    target = out / filename
    atomic_write(target, yaml.safe_dump(content, sort_keys=False, allow_unicode=True), overwrite)
    return target
