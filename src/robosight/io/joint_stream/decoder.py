"""Bytes of a joint stream to lines to counted :class:`~robosight.io.joint_stream.protocol.JointState` s; no I/O."""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable

from robosight.errors import InputError
from robosight.io.joint_stream.protocol import (
    LINE_TOO_LONG,
    MAX_LINE_BYTES,
    PARTIAL_LINE,
    UNEXPECTED_ERROR,
    JointState,
    MessageError,
    parse_joint_line,
)


class JointStreamDecoder:
    """Turns the bytes of a joint stream into :class:`JointState` s; no input makes it raise.

    :meth:`feed` takes bytes as they arrive (any chunking), :meth:`handle_line` one line, and
    :meth:`end_of_stream` marks a connection's end (bytes after the last newline are a ``PARTIAL_LINE``).
    ``latest``: the last valid state (None until one); a bad line never replaces it. ``received``: valid
    lines; ``rejected``: every other non-blank line, by reason in ``rejections`` (a Counter), the last one
    explained in ``last_rejection``; blank lines are keep-alives and neither. A line over
    ``max_line_bytes`` bytes is dropped up to its newline without being held in memory, and counted once.
    ``on_message`` is called with each valid state; its exceptions are counted in ``callback_errors``.
    ``changed`` (a Condition) is notified after every count changes.
    """

    def __init__(
        self,
        n_joints: int | None = None,
        max_line_bytes: int = MAX_LINE_BYTES,
        on_message: Callable[[JointState], None] | None = None,
        changed: threading.Condition | None = None,
    ) -> None:
        if not max_line_bytes > 0:
            raise InputError(f"max_line_bytes must be > 0, got {max_line_bytes}")
        self.n_joints = n_joints
        self.max_line_bytes = int(max_line_bytes)
        self.on_message = on_message
        self.changed = changed if changed is not None else threading.Condition()
        self.latest: JointState | None = None
        self.received = 0
        self.rejected = 0
        self.rejections: collections.Counter[str] = collections.Counter()
        self.last_rejection: str | None = None
        self.callback_errors = 0
        self.last_callback_error = ""
        self._buf = bytearray()  # the current line's bytes so far, at most max_line_bytes
        self._skipping = False  # inside an over-long line (already counted): drop up to its newline

    @property
    def pending_bytes(self) -> int:
        """Bytes of the current, unfinished line held so far (never more than ``max_line_bytes``: a longer
        line is dropped as it arrives)."""
        return len(self._buf)

    def reject(self, reason: str, detail: str) -> None:
        """Count one rejected line."""
        with self.changed:
            self.rejected += 1
            self.rejections[reason] += 1
            self.last_rejection = f"{reason}: {detail[:300]}"
            self.changed.notify_all()

    def handle_line(self, line: bytes | str) -> JointState | None:
        """Parse one line (newline optional); returns its state, or None for a blank or rejected line."""
        try:
            if not line.strip():
                return None  # blank lines are keep-alives, not messages
            state = parse_joint_line(line, self.n_joints, self.max_line_bytes)
        except MessageError as exc:
            self.reject(exc.reason, exc.detail)
            return None
        except Exception as exc:  # no check foresaw it (MemoryError, a bug): count it, the reader goes on
            self.reject(UNEXPECTED_ERROR, f"{type(exc).__name__}: {exc}")
            return None
        with self.changed:
            self.latest = state
            self.received += 1
            self.changed.notify_all()
        if self.on_message is not None:
            try:
                self.on_message(state)
            except Exception as exc:  # a user's callback must not end the receiver: count it, keep reading
                self.callback_errors += 1
                self.last_callback_error = f"{type(exc).__name__}: {exc}"
        return state

    def feed(self, data: bytes) -> None:
        """Take the next bytes of the stream; each complete line is handled as it completes."""
        try:
            self._feed(bytes(data))
        except Exception as exc:  # a reader must outlive anything; start the next line afresh
            self._buf.clear()
            self._skipping = True
            self.reject(UNEXPECTED_ERROR, f"{type(exc).__name__}: {exc}")

    def _feed(self, data: bytes) -> None:
        start = 0
        while (nl := data.find(b"\n", start)) >= 0:
            piece = data[start:nl]
            start = nl + 1
            if self._skipping:
                self._skipping = False  # the newline that ends an over-long line: resynchronised
            elif self._buf:
                if len(self._buf) + len(piece) > self.max_line_bytes:
                    self.reject(LINE_TOO_LONG, f"a line longer than {self.max_line_bytes} bytes")
                else:
                    self.handle_line(bytes(self._buf) + piece)
                self._buf.clear()
            else:
                self.handle_line(piece)  # it checks the length itself
        if self._skipping:
            return
        rest = data[start:]
        if len(self._buf) + len(rest) > self.max_line_bytes:
            # Never buffer more than one line's limit: count the line now, drop it up to its newline.
            self.reject(LINE_TOO_LONG, f"a line longer than {self.max_line_bytes} bytes")
            self._buf.clear()
            self._skipping = True
        else:
            self._buf += rest

    def end_of_stream(self) -> None:
        """The connection ended: bytes after the last newline are a ``PARTIAL_LINE``; the next connection
        starts with an empty line buffer."""
        if self._buf.strip() and not self._skipping:
            self.reject(PARTIAL_LINE, f"{len(self._buf)} bytes without a newline when the connection ended")
        self._buf.clear()
        self._skipping = False
