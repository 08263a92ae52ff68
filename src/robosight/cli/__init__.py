"""The ``robosight`` command line. User errors print one line and exit non-zero; never a traceback.

One module per command group; each only parses flags, calls the library (or an app) and prints.
"""

from __future__ import annotations

import sys

import typer

# Importing a command module registers its commands; this order is the order of `robosight --help`.
from robosight.cli import demo, markers, detect, track, arm, calib, bench  # noqa: F401, I001
from robosight.cli.app import EXIT_INTERRUPTED, EXIT_USER_ERROR, app
from robosight.errors import RobosightError

__all__ = ["app", "main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning library errors into one line on stderr and exit code 2."""
    try:
        app(args=argv, prog_name="robosight", standalone_mode=False)
    except RobosightError as exc:
        print(f"robosight: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        print("robosight: aborted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("robosight: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        print(f"robosight: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USER_ERROR
    except Exception as exc:
        # Typer vendors click; its usage errors carry format_message() and exit_code.
        if hasattr(exc, "format_message") and hasattr(exc, "exit_code"):
            if type(exc).__name__ == "NoArgsIsHelpError":
                exc.show()  # type: ignore[attr-defined]
                return 0
            print(f"robosight: error: {exc.format_message()} (see 'robosight --help')", file=sys.stderr)
            return int(exc.exit_code) or EXIT_USER_ERROR
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
