"""The reader options every command that reads a log takes, defined once.

``--format NAME`` forces a reader, ``-O KEY=VALUE`` (repeated) passes an option to it and
``--max-speed`` sets the jump warning's threshold. On a scene they override its
``log_format`` and ``[log_options]``; paths given here are relative to the current
folder (a scene's are relative to the scene file). Messages that ask for an option spell
it as these flags do (:func:`replay.simlog.options.option_hint`), so every command that
can print such a message takes the option it names.
"""

from __future__ import annotations

import math

from replay.cli import finite
from replay.errors import LogError, echo
from replay.simlog import READERS
from replay.simlog.validate import DEFAULT_MAX_SPEED


def add_reader_options(parser) -> None:
    """Add ``--format``, ``-O/--option`` and ``--max-speed`` to a command's parser."""
    group = parser.add_argument_group("reading the log")
    group.add_argument(
        "--format",
        choices=READERS,
        metavar="NAME",
        help=f"reader to use instead of detecting it ({', '.join(READERS)})",
    )
    group.add_argument(
        "-O",
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="reader option, repeatable (e.g. -O fps=25, -O unit=cm, "
        "-O columns=frame,id,x,y, -O scenario=run.scenario; docs/readers.md lists them)",
    )
    group.add_argument(
        "--max-speed",
        type=finite,
        metavar="M/S",
        help="warn about agents moving faster than this between ticks "
        f"(default {DEFAULT_MAX_SPEED:g})",
    )
    parser.set_defaults(reads_log=True)


def parse_options(pairs: list[str]) -> dict:
    """``['fps=25', 'unit=cm']`` -> ``{'fps': 25, 'unit': 'cm'}`` (numbers where they parse)."""
    out = {}
    for pair in pairs:
        key, eq, text = pair.partition("=")
        if not eq or not key.strip().isidentifier():
            raise LogError(f"reader option {echo(pair)}: expected KEY=VALUE, e.g. fps=25")
        value: object = text
        for kind in (int, float):
            try:
                value = kind(text)
                break
            except ValueError:
                continue
        if isinstance(value, float) and not math.isfinite(value):
            raise LogError(f"reader option {echo(pair)}: expected a finite number")
        out[key.strip()] = value
    return out


def reader_arguments(args) -> tuple[str | None, dict]:
    """The reader (None: detect) and the options the command line gives, ``max_speed``
    among them when ``--max-speed`` was given."""
    options = parse_options(args.option)
    if args.max_speed is not None:
        options["max_speed"] = args.max_speed
    return args.format, options
