"""The ``replay`` command line.

Each command group lives in its own module here and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (called with the parsed arguments, returning an
exit code). A ``ReplayError`` is printed as one line and exits 1; ``--debug`` shows the
traceback instead. Every command takes ``--limit NAME=VALUE`` (:mod:`replay.limits`).

Interrupts (docs/reliability.md): Ctrl-C, SIGTERM and SIGHUP end a command with status
128 + the signal's number and no output, or -- once the output is committed -- are held
until the command has finished with status 0. A signal ignored when replay started
stays ignored (a background job's SIGINT, ``nohup``'s SIGHUP).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import signal
import sys

from replay import __version__, files, limits
from replay.errors import ReplayError, echo, one_line

# Command groups, in the order --help lists them.
GROUPS = ("bvh", "log", "animation", "render", "explain", "view")
LIMIT_HELP = (
    f"raise (or lower) a limit on what input may ask for; NAME: {', '.join(limits.NAMES)} "
    "(repeatable; docs/reliability.md)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="replay",
        description="Offline evacuation replay renderer: simulation logs and motion "
        "capture to skeletal animation, frames and video.",
    )
    parser.add_argument("--version", action="version", version=f"replay {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show full tracebacks instead of one-line errors"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for group in GROUPS:
        importlib.import_module(f"{__name__}.{group}").register(sub)
    for leaf in _commands(parser):
        leaf.add_argument(
            "--limit", action="append", default=[], metavar="NAME=VALUE", help=LIMIT_HELP
        )
    return parser


def _commands(parser: argparse.ArgumentParser):
    """The parsers that run a command (the leaves below the groups)."""
    groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        yield parser
    for action in groups:
        for child in dict.fromkeys(action.choices.values()):  # aliases share a parser
            yield from _commands(child)


def finite(text: str) -> float:
    """argparse type: a finite number (``float`` alone takes nan and inf)."""
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {echo(text)}")
    return number


def say(text: str) -> None:
    """One line of news on stderr (``replay: ...``)."""
    print(f"replay: {one_line(text)}", file=sys.stderr)


def prepare_output(path, *, force: bool, folder: bool = False, inputs=()) -> None:
    """:func:`replay.files.prepare_output`, saying which stale temporaries it removed."""
    for stale in files.prepare_output(path, overwrite=force, folder=folder, inputs=inputs):
        say(f"removed {stale.name}, left beside {path} by an interrupted replay run")


def _unraisable(report) -> None:
    """An interrupt raised where Python cannot pass it on (a weakref callback of the
    import machinery, when Ctrl-C lands in an import) is pending already: say nothing
    of it here (main reports it); anything else as Python would."""
    if isinstance(report.exc_value, KeyboardInterrupt) and files.interrupt_pending():
        return
    sys.__unraisablehook__(report)


def main(argv: list[str] | None = None, *, early=()) -> int:
    """Run the command line; ``early``: signals noted before it took over
    (:mod:`replay.__main__`)."""
    previous_hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        with files.handling_signals(early):
            try:
                files.check_interrupt()
                code = _run(argv)
            except KeyboardInterrupt:  # never a traceback, even with --debug
                code = None
            signum = files.interrupt_pending()
            if code is None and signum is None:
                signum = signal.SIGINT  # a KeyboardInterrupt no signal of ours raised
            if signum is not None and not files.committed():
                name = "interrupted" if signum == signal.SIGINT else "terminated"
                say(f"{name} ({signal.Signals(signum).name}); no output was written")
                return 128 + signum
            return code or 0
    finally:  # in-process callers (the tests) get their own hook back
        sys.unraisablehook = previous_hook


def _run(argv) -> int:
    try:
        parser = build_parser()  # imports numpy and the command modules
    except Exception:
        if files.interrupt_pending() is not None:
            return 1  # Ctrl-C inside an import that turned it into another error
        raise
    args = parser.parse_args(argv)
    try:
        with limits.command_line(args.limit):
            code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except ReplayError as err:
        if files.interrupt_pending() is not None:
            return 1  # an interrupt a library swallowed became this error: main says so
        if args.debug:
            raise
        say(f"error: {type(err).__name__}: {err}")
        return 1
    except BrokenPipeError:
        # Output piped into e.g. `head`, which closed early: not an error of ours. Point
        # stdout at devnull so the interpreter's final flush does not fail as well.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as err:
        # A file-system failure no stage turned into a ReplayError: still one line.
        if args.debug:
            raise
        where = f": {err.filename}" if err.filename else ""
        say(f"error: {err.strerror or err}{where}")
        return 1
    except Exception:
        # A library that swallowed an interrupt inside an import can fail later in any
        # way (a half-imported module): with the interrupt pending, main says what
        # happened; without one, a bug shows its traceback.
        if files.interrupt_pending() is not None:
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
