"""One exception hierarchy for the whole library.

Every error a user can cause (a bad file, a bad value, a missing optional dependency) is a
:class:`RobosightError`; the CLI prints its message on one line and exits non-zero. Messages say what
was wrong and what to do about it.
"""

from __future__ import annotations

from pathlib import Path


class RobosightError(Exception):
    """Base class of every error robosight raises on purpose."""


class InputError(RobosightError, ValueError):
    """A value, argument or path given by the caller is invalid (wrong shape, range, missing file)."""


class FileFormatError(RobosightError):
    """A file exists but its content is malformed or inconsistent.

    ``path`` and ``field`` name where the problem is, so the message can be acted on.
    """

    def __init__(self, path: str | Path, field: str | None, problem: str) -> None:
        self.path = str(path)
        self.field = field
        self.problem = problem
        where = f"{self.path}: field '{field}'" if field else self.path
        super().__init__(f"{where}: {problem}")


class CameraFileError(FileFormatError):
    """A camera calibration file (OpenCV YAML, ROS camera_info, JSON) is malformed or inconsistent."""


class MissingDependencyError(RobosightError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""

    def __init__(self, package: str, extra: str, purpose: str) -> None:
        super().__init__(
            f"{purpose} needs the optional package '{package}': pip install 'robosight[{extra}]'"
        )


class FrameError(RobosightError):
    """One frame could not be processed (corrupt, wrong shape). The runner skips it and counts it."""


class RejectedMessageError(InputError):
    """A message a socket reader refused: ``reason`` is the short code it is counted under (each protocol
    module lists its own), ``detail`` says what was wrong. Each protocol subclasses it and names its
    messages in :attr:`what` (the message reads ``"<what> rejected (<reason>): <detail>"``)."""

    what = "message"

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{self.what} rejected ({reason}): {detail}")


class ParameterError(InputError):
    """A named parameter has a bad value; ``field`` is its name (used to point into files)."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


def require_int(name: str, value: object, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int >= ``minimum`` (and <= ``maximum`` if given; bools refused); :class:`InputError`
    naming ``name`` otherwise."""
    import numbers

    if (isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum
            or (maximum is not None and int(value) > maximum)):
        bound = f">= {minimum}" if maximum is None else f"from {minimum} to {maximum}"
        raise InputError(f"{name} must be an integer {bound}, got {value!r}")
    return int(value)


MAX_BOARD_SIDE = 1000
"""Most squares, corners or markers along one side of a printed board or calibration pattern (far more
than any printer or dictionary allows; a larger count is a typo that would overflow OpenCV's sizes)."""


def require_float(
    name: str,
    value: object,
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    above: float | None = None,
) -> float:
    """``value`` as a float with ``minimum <= value <= maximum`` and ``value > above`` (each bound only
    when given; bools and non-numbers refused, NaN fails any bound); :class:`InputError` naming ``name``
    otherwise."""
    import numbers

    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = (above is None or v > above) and (minimum is None or v >= minimum) and (maximum is None or v <= maximum)
    if not ok:
        low = f"({above:g}" if above is not None else (f"[{minimum:g}" if minimum is not None else None)
        if low is not None and maximum is not None:
            need = f"in {low}, {maximum:g}]"
        elif above is not None:
            need = f"> {above:g}"
        elif minimum is not None:
            need = f">= {minimum:g}"
        elif maximum is not None:
            need = f"<= {maximum:g}"
        else:
            need = "a real number"
        raise InputError(f"{name} must be {need}, got {value!r}")
    return v


def require_length_m(name: str, value: object) -> float:
    """``value`` as a finite length > 0 in metres (anything ``float()`` reads, so ``"0.05"`` too);
    :class:`InputError` naming ``name`` otherwise."""
    import math

    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive number (metres), got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive number (metres), got {value!r}")
    return v
