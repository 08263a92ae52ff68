"""Writing files so that nothing good is ever lost, and reading only what is a regular file.

Every file robosight writes goes through :func:`atomic_write` (bytes or text at once) or
:class:`AtomicFile` (written as it goes, e.g. a JSONL log or a video): the data go to a temporary file in
the same folder, are flushed and fsynced, and only then moved over the target with ``os.replace``. A
full disk, a crash, Ctrl-C or SIGTERM therefore leave either the old file or the new one, never a mix.

The overwrite convention is the same everywhere: an existing output is never replaced unless the caller
says ``overwrite=True`` (the CLI's ``--overwrite``); otherwise :class:`OutputExistsError`, raised
*before* anything is computed or written (:func:`check_writable`) and again at the moment of the move
(a file that appeared meanwhile is not replaced either).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

from robosight.errors import InputError


class OutputExistsError(InputError):
    """An output file exists and ``overwrite`` was not given. ``path`` names it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        super().__init__(f"{self.path} exists; refusing to overwrite it (pass overwrite=True to replace it)")


def check_writable(path: str | Path, overwrite: bool = False, make_parents: bool = False) -> Path:
    """Check, before any work, that ``path`` can be written: its folder exists (or is made where
    ``make_parents``), it is not a folder, and it does not exist unless ``overwrite``. Returns it."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a folder")
    if not path.parent.is_dir():
        if make_parents and not path.parent.exists():
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputError(f"cannot create folder {path.parent}: {exc.strerror or exc}") from None
        else:
            raise InputError(f"cannot write {path}: folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK):
        raise InputError(f"cannot write {path}: folder {path.parent} is not writable")
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise OutputExistsError(path)
    return path


def check_all_writable(paths: Iterable[str | Path], overwrite: bool = False, make_parents: bool = False) -> list[Path]:
    """:func:`check_writable` for every path, all before the first write (so that a bad last path does
    not fail after the first file was replaced)."""
    return [check_writable(p, overwrite, make_parents) for p in paths]


class AtomicFile:
    """A file written as it goes into a temporary sibling and moved over ``path`` on :meth:`commit`
    (``close()`` commits too). :meth:`discard` (or an exception inside ``with``) removes the temporary
    file and leaves ``path`` as it was.

    ``mode`` ``"w"`` (text, UTF-8) or ``"wb"``. ``tmp_suffix`` keeps the file's suffix on the temporary
    name for writers that choose the format by suffix (video encoders)."""

    def __init__(self, path: str | Path, mode: str = "w", overwrite: bool = False, make_parents: bool = False,
                 keep_suffix: bool = False) -> None:
        if mode not in ("w", "wb"):
            raise ValueError("mode must be 'w' or 'wb'")
        self.path = check_writable(path, overwrite, make_parents)
        self.overwrite = overwrite
        suffix = self.path.suffix if keep_suffix else ".tmp"
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=suffix, dir=self.path.parent)
        self.tmp_path = Path(tmp)
        self._file: IO[Any] | None = os.fdopen(fd, mode, encoding="utf-8" if mode == "w" else None)
        self.closed = False

    @property
    def file(self) -> IO[Any]:
        if self._file is None:
            raise ValueError(f"{self.path}: already closed")
        return self._file

    def write(self, data: Any) -> int:
        return self.file.write(data)

    def flush(self) -> None:
        self.file.flush()

    def commit(self) -> Path:
        """Flush, fsync and move the temporary file over ``path``. Idempotent."""
        if self.closed:
            return self.path
        f = self.file
        try:
            f.flush()
            os.fsync(f.fileno())
        except BaseException:
            self.discard()  # a full disk at the end: the target stays as it was, no temporary file left
            raise
        f.close()
        self._file = None
        self.closed = True
        publish(self.tmp_path, self.path, self.overwrite)
        return self.path

    close = commit

    def discard(self) -> None:
        """Drop what was written; ``path`` is untouched."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self.closed = True
        _unlink(self.tmp_path)

    def __enter__(self) -> AtomicFile:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()

    def __del__(self) -> None:  # never committed (an error path that forgot it): leave no temporary file
        if not getattr(self, "closed", True):
            try:
                self.discard()
            except Exception:
                pass


def temp_sibling(path: str | Path, overwrite: bool = False, make_parents: bool = False) -> Path:
    """A fresh, empty temporary file beside ``path`` with the same suffix (for writers that open files
    themselves, such as video encoders); move it into place with :func:`publish`."""
    path = check_writable(path, overwrite, make_parents)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    return Path(tmp)


def publish(tmp: str | Path, path: str | Path, overwrite: bool = False) -> Path:
    """Move the finished temporary file ``tmp`` over ``path`` (fsynced first, then ``os.replace``;
    without ``overwrite`` a hard link, so a ``path`` that appeared meanwhile is not replaced)."""
    tmp, path = Path(tmp), Path(path)
    try:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, 0o644)
        if overwrite:
            os.replace(tmp, path)
            return path
        try:
            os.link(tmp, path)  # fails if path exists: never replaced silently
        except FileExistsError:
            raise OutputExistsError(path) from None
        except OSError:  # a filesystem without hard links
            if path.exists():
                raise OutputExistsError(path) from None
            os.replace(tmp, path)
    finally:
        _unlink(tmp)
    _fsync_dir(path.parent)
    return path


def atomic_write(path: str | Path, data: str | bytes, overwrite: bool = False, make_parents: bool = False) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically (see the module docstring)."""
    with AtomicFile(path, "w" if isinstance(data, str) else "wb", overwrite, make_parents) as f:
        f.write(data)
    return Path(path)


def regular_file(path: str | Path, what: str = "file") -> Path:
    """``path`` if it is an existing regular file (not a folder, FIFO, socket or device, which would
    hang or mislead a reader), else :class:`InputError` saying what it is."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if stat.S_ISREG(mode):
        return path
    kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else \
        "a socket" if stat.S_ISSOCK(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file"
    raise InputError(f"{what} {path} is {kind}, not a regular file")


def is_regular_file(path: str | Path) -> bool:
    """True for an existing regular file (a symlink to one counts)."""
    try:
        return stat.S_ISREG(Path(path).stat().st_mode)
    except OSError:
        return False


def _unlink(p: Path) -> None:
    try:
        os.unlink(p)
    except FileNotFoundError:
        pass


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
