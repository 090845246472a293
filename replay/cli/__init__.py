"""The ``replay`` command line.

Each command group lives in its own module here and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (called with the parsed arguments, returning an
exit code). A ``ReplayError`` is printed as one line and exits 1; ``--debug`` shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from replay import __version__
from replay.errors import ReplayError

# Command groups, in the order --help lists them.
GROUPS = ("bvh", "log", "animation", "render")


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
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ReplayError as err:
        if args.debug:
            raise
        print(f"replay: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        # A file-system failure no stage turned into a ReplayError: still one line.
        if args.debug:
            raise
        where = f": {err.filename}" if err.filename else ""
        print(f"replay: error: {err.strerror or err}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("replay: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into e.g. `head`, which closed early: not an error of ours. Point
        # stdout at devnull so the interpreter's final flush does not fail as well.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
