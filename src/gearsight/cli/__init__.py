"""The ``gearsight`` command line: argument parsing and the subcommands.

Owns nothing but the translation between words on a command line and calls
into the library (:mod:`gearsight.jobs` and the stages below it). It may
import every other stage; nothing imports it.

:func:`main` is the console script's entry point. It catches SIGINT and
SIGTERM (:mod:`gearsight.cli.signals`) before it imports the command line and
the library, so that a signal during start-up also ends with one line and
exit 130 or 143.
"""

from __future__ import annotations

import sys

from gearsight.cli.signals import Interrupted, catch_signals, exit_code, restore


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: :func:`gearsight.cli.app.main`.

    Returns its exit code, or 130 and 143 when SIGINT or SIGTERM arrive while
    it is imported.
    """
    old = catch_signals()
    try:
        from gearsight.cli.app import main as run

        return run(argv)
    except (Interrupted, KeyboardInterrupt) as e:
        print("gearsight: interrupted", file=sys.stderr)
        return exit_code(e)
    finally:
        restore(old)


def __getattr__(name: str):
    if name == "build_parser":  # imported on demand: it pulls in the library
        from gearsight.cli.app import build_parser

        return build_parser
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["build_parser", "main"]
