"""Reader options: what each reader takes, which of them are file paths, and how a
message names one.

A reader's options are the keyword-only parameters of its ``read`` (their defaults are
the documented defaults); a reader lists the ones that name files in ``PATH_OPTIONS``, so
a scene can resolve them against its own folder (docs/scenes.md) while the command line
resolves them against the current one.

Every command that reads a log takes the same options (``--format NAME`` and
``-O KEY=VALUE``, repeated) and a scene takes ``log_format`` and ``[log_options]``; a
message that asks for an option names it in both spellings (:func:`option_hint`), so the
hint is true wherever it is printed.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

#: How a message tells the user to force a reader.
FORMAT_HINT = "force one with --format NAME, log_format = NAME in a scene or format= in Python"


def option_hint(key: str, example: object) -> str:
    """``'give the reader option fps (-O fps=16; fps = 16 under a scene's [log_options])'``."""
    toml = f'"{example}"' if isinstance(example, str) and not _is_number(example) else example
    return (
        f"give the reader option {key} (-O {key}={example}; "
        f"{key} = {toml} under a scene's [log_options])"
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def reader_options(reader: ModuleType) -> dict[str, object]:
    """The options a reader takes, each with its default (``inspect.Parameter.empty``
    where there is none), in the order ``read`` declares them."""
    params = inspect.signature(reader.read).parameters.values()
    return {p.name: p.default for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY}


def path_options(reader: ModuleType) -> tuple[str, ...]:
    """Names of the reader's options whose values are file paths."""
    return tuple(getattr(reader, "PATH_OPTIONS", ()))


def resolve_paths(options: dict, base: Path, keys: Iterable[str]) -> dict:
    """``options`` with every relative path under ``keys`` made relative to ``base``
    (a string or a list of strings; other values are left for the reader to judge)."""
    out = dict(options)
    for key in set(keys) & set(out):
        value = out[key]
        if isinstance(value, str | Path):
            out[key] = base / value
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            out[key] = [base / v for v in value]
    return out
