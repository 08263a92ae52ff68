"""The ``robosight`` command line. User errors print one line and exit non-zero; never a traceback.

One module per command group; each only parses flags, calls the library (or an app) and prints.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

# FFmpeg (inside OpenCV's VideoCapture) prints its own lines on stderr for a corrupt video ("moov atom not
# found"), before robosight's one-line error; quiet unless the user asks for them (e.g. =24: warnings).
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import typer

# Importing a command module registers its commands; this order is the order of `robosight --help`.
# isort: off
from robosight.cli import demo, markers, detect, track, arm, calib, run, bench, records  # noqa: F401
# isort: on
from robosight.cli.app import EXIT_USER_ERROR, SignalExit, app
from robosight.cli.common import user_message
from robosight.errors import RobosightError
from robosight.pipeline import raise_on_sigterm

app.add_typer(records.records_app, name="records")

__all__ = ["app", "main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app; library errors become one line on stderr and exit code 2, a run that
    processed nothing 1, SIGINT 130 and SIGTERM 143 (after a clean shutdown: every sink closed)."""
    previous = raise_on_sigterm() if threading.current_thread() is threading.main_thread() else None
    try:
        rv = app(args=argv, prog_name="robosight", standalone_mode=False)
        return rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
    except RobosightError as exc:
        print(f"robosight: error: {user_message(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except SignalExit as exc:  # outside a pipeline (which says how far it got itself)
        return _interrupted(exc.__cause__)
    except (typer.Abort, KeyboardInterrupt) as exc:
        cause = exc if isinstance(exc, KeyboardInterrupt) else exc.__cause__ or exc.__context__
        return _interrupted(cause)
    except OSError as exc:
        print(f"robosight: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USER_ERROR
    except RecursionError:
        print("robosight: error: input nested too deeply to read", file=sys.stderr)
        return EXIT_USER_ERROR
    except Exception as exc:
        if _is_validation_error(exc):  # a config a command built from its flags (checked flags never get here)
            print(f"robosight: error: {_validation_message(exc)}", file=sys.stderr)
            return EXIT_USER_ERROR
        # Typer vendors click; its usage errors carry format_message() and exit_code.
        if hasattr(exc, "format_message") and hasattr(exc, "exit_code"):
            if type(exc).__name__ == "NoArgsIsHelpError":
                exc.show()  # type: ignore[attr-defined]
                return 0
            print(f"robosight: error: {exc.format_message()} (see 'robosight --help')", file=sys.stderr)
            return int(exc.exit_code) or EXIT_USER_ERROR
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _interrupted(cause: BaseException | None) -> int:
    """Say that a signal ended the command (SIGTERM carries its number, see ``raise_on_sigterm``; else
    SIGINT) and return its exit code, 128 + the signal."""
    signum = getattr(cause, "signum", signal.SIGINT)
    print(f"robosight: {'terminated' if signum == signal.SIGTERM else 'interrupted'}", file=sys.stderr)
    return 128 + int(signum)


def _is_validation_error(exc: BaseException) -> bool:
    """A pydantic ValidationError, recognised without importing pydantic (a light command never does)."""
    return type(exc).__name__ == "ValidationError" and type(exc).__module__.startswith("pydantic")


def _validation_message(exc: BaseException) -> str:
    """``Model field: problem`` of a pydantic ValidationError's first error, on one line (the problem
    alone for a rule of the whole model, which has no field)."""
    first = exc.errors()[0]  # type: ignore[attr-defined]
    where = ".".join(str(p) for p in first.get("loc", ()))
    problem = str(first.get("msg", exc)).removeprefix("Value error, ")
    if not where:
        return problem
    return f"{getattr(exc, 'title', 'config')} {where}: {problem}".replace("  ", " ")


if __name__ == "__main__":
    sys.exit(main())
