"""SIGINT and SIGTERM as an exception, from the first statement of the command.

The console script and ``python -m gearsight.cli`` catch both signals before
they import anything heavy (numpy alone takes about 0.3 s), so that a signal
during start-up gives the same one line and exit code as one during the work.
"""

from __future__ import annotations

import signal
import threading

#: Exit codes of a run stopped by SIGINT (Ctrl-C) and SIGTERM: 128 + the signal number.
EXIT_SIGINT, EXIT_SIGTERM = 130, 143


class Interrupted(BaseException):
    """SIGTERM (or SIGINT) turned into an exception, so that every ``finally`` runs."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_interrupted(signum, frame) -> None:
    raise Interrupted(signum)


def catch_signals() -> dict:
    """Make SIGTERM, and SIGINT unless it is ignored, raise :class:`Interrupted`.

    SIGINT raises Interrupted too, not KeyboardInterrupt: CPython 3.11
    remembers a KeyboardInterrupt that crossed certain C frames (an import, a
    library's PyRun) as "unhandled" even after it is caught, and then ends the
    process by SIGINT (exit -2) instead of 130. A SIGINT that is ignored (a
    background job) stays ignored. Off the main thread nothing changes.

    Returns
    -------
    dict
        The handlers replaced, by signal number, for :func:`restore`.
    """
    old: dict = {}
    if threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            old[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupted)
        # SIGTERM last: once it is caught, both are (tests/test_faults.py waits for it)
        old[signal.SIGTERM] = signal.signal(signal.SIGTERM, _raise_interrupted)
    return old


def restore(old: dict) -> None:
    """Put back the handlers :func:`catch_signals` replaced."""
    for signum, handler in old.items():
        signal.signal(signum, handler)


def exit_code(e: BaseException) -> int:
    """130 for SIGINT (or a KeyboardInterrupt), 143 for SIGTERM."""
    signum = e.signum if isinstance(e, Interrupted) else signal.SIGINT
    return EXIT_SIGTERM if signum == signal.SIGTERM else EXIT_SIGINT
