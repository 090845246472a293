"""The command line's entry point: ``replay`` (the installed script) and ``python -m replay``.

This module imports nothing heavy before it starts noting SIGINT, SIGTERM and SIGHUP
(each unless ignored when the program started), so a Ctrl-C that arrives while Python
is still importing replay, numpy and the rest is noted instead of raising a
``KeyboardInterrupt`` out of some import; :func:`replay.cli.main` takes the note over
and ends the command as interrupted, with no traceback and no output.
"""

import signal
import sys

#: Signals that arrived before the command line took over.
EARLY: list[int] = []


def _note(signum, frame) -> None:
    EARLY.append(signum)


def run() -> int:
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, _note)
    from replay.cli import main

    code = main(early=EARLY)
    # The exit status is decided. The interpreter's shutdown puts the default handlers
    # back, so a signal arriving then would end the process by signal instead: ignore.
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(s) is _note:
            signal.signal(s, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(run())
