"""Limits on the sizes input implies, checked before anything of that size is allocated.

A small file can ask for an enormous amount of work: a BVH ``Frame Time: 1e-300``, a
log whose last tick is 10^18, a 100,000 x 100,000 grid, a 1e9 fps frame rate. Every
stage computes such a size first (as a float, so that it cannot overflow) and calls
:func:`check` before allocating; past the limit the input is refused with one line
that says what was asked, the limit, and how to raise it::

    LimitError: walk.bvh: 93,312,000,000 frames (31,104 s at 3,000,000 fps); the limit
    is 1,000,000 frames (raise it with --limit frames=N)

The limits (docs/reliability.md lists them with their reasons):

========== ================= ==========================================================
name       default           what it bounds
========== ================= ==========================================================
frames     1,000,000         frames of a clip, an animation or a render (duration x fps)
fps        10,000            any frame rate: BVH Frame Time, scene, catalog, ``--fps``
joints     1,000             joints of a skeleton (so also its depth)
cells      4,000,000         cells of a grid log (columns x rows)
vertices   100,000           vertices of the building made from a log's geometry
pixels     150,000,000       pixels rendered per frame (width x height x antialias^2)
extent     10,000,000        metres: the largest coordinate of a log, mesh or building
========== ================= ==========================================================

They change for a block of code with :func:`using` (a context variable, so threads and
nested calls see their own): the command line's ``--limit NAME=VALUE`` (repeatable,
on every command) and a scene's ``[limits]`` table both go through it; the command
line wins over the scene.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from replay.errors import LimitError, echo


@dataclass(frozen=True)
class Limits:
    """The limits in force (defaults in the module docstring)."""

    frames: int = 1_000_000
    fps: float = 10_000.0
    joints: int = 1_000
    cells: int = 4_000_000
    vertices: int = 100_000
    pixels: int = 150_000_000
    extent: float = 1e7


NAMES = tuple(f.name for f in fields(Limits))
#: Unit each limit is counted in, for messages.
UNITS = {
    "frames": "frames",
    "fps": "fps",
    "joints": "joints",
    "cells": "cells",
    "vertices": "vertices",
    "pixels": "pixels",
    "extent": "m",
}
_COMMAND_LINE = "--limit"
# The limits in force and, per name, who set it (absent: the default).
_current: contextvars.ContextVar[tuple[Limits, Mapping[str, str]]] = contextvars.ContextVar(
    "replay_limits", default=(Limits(), {})
)


def current() -> Limits:
    """The limits in force here."""
    return _current.get()[0]


def value(name: str) -> float:
    """The limit ``name`` in force (``frames``, ``fps``, ...)."""
    return getattr(current(), name)


def parse(text: str) -> tuple[str, float]:
    """``"frames=2e6"`` -> ``("frames", 2000000)``; a LimitError says what is wrong."""
    name, eq, number = text.partition("=")
    name = name.strip()
    if not eq or name not in NAMES:
        raise LimitError(
            f"--limit {echo(text)}: expected NAME=VALUE with NAME one of {', '.join(NAMES)}"
        )
    return name, _checked(name, number.strip(), f"--limit {name}")


def _checked(name: str, raw, where: str) -> float:
    try:
        number = float(raw)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(raw, bool) or not (math.isfinite(number) and number > 0):
        raise LimitError(f"{where}: expected a positive number, got {echo(raw)}")
    return int(number) if isinstance(getattr(Limits(), name), int) else number


@contextlib.contextmanager
def using(
    values: Mapping[str, object] | None = None,
    *,
    origin: str = "",
    weak: bool = False,
    **more: object,
) -> Iterator[Limits]:
    """Limits changed inside the ``with`` block: ``with limits.using(frames=5_000_000):``.

    Parameters
    ----------
    values : mapping of name -> number
        Limits to set (names as in :class:`Limits`); numbers as such or as text.
    **more
        More limits, by keyword.
    origin : str, keyword-only
        Who sets them, for messages: ``"--limit"`` for the command line, a scene's
        ``"demo.toml [limits]"``.
    weak : bool, keyword-only
        Leave the limits the command line has set alone (a scene's values are weak).
    """
    limits, origins = _current.get()
    changed: dict[str, Any] = {}
    origins = dict(origins)
    where = origin or "limits"
    for name, raw in {**(values or {}), **more}.items():
        if name not in NAMES:
            raise LimitError(f"{where}: unknown limit {echo(name)}; known: {', '.join(NAMES)}")
        number = _checked(name, raw, f"{where}: {name}")
        if weak and origins.get(name) == _COMMAND_LINE:
            continue
        changed[name] = number
        origins[name] = origin
    token = _current.set((replace(limits, **changed), origins))
    try:
        yield current()
    finally:
        _current.reset(token)


def command_line(pairs: Iterator[str] | list[str]) -> contextlib.AbstractContextManager[Limits]:
    """``using`` for the values of ``--limit NAME=VALUE`` options."""
    return using(dict(parse(p) for p in pairs), origin=_COMMAND_LINE)


def count(n: float) -> str:
    """A size for a message: ``93,312,000,000``, ``0.5``, ``1e+300``."""
    if not math.isfinite(n):
        return str(n)
    if abs(n) >= 1e15 or (n != 0 and abs(n) < 1e-3):
        return f"{n:.3g}"
    if abs(n) >= 1 or n == 0:
        return f"{round(n):,}"
    return f"{n:.3g}"


def check(name: str, size: float, *, where: str, asked: str = "", what: str = "") -> None:
    """Raise ``LimitError`` when ``size`` is over the limit ``name`` (NaN counts as over).

    Parameters
    ----------
    name : str
        The limit (``frames``, ``fps`` ...).
    size : float
        The size asked for, computed before allocating anything of it.
    where : str, keyword-only
        The place, as messages begin (``walk.bvh``, ``run.rlog:4``, ``demo.toml [render]``).
    asked : str, keyword-only
        Where the size comes from (``31,104 s at 3,000,000 fps``).
    what : str, keyword-only
        The noun for ``size`` if not the limit's unit (``frames of the resampled clip``).
    """
    limit = value(name)
    if size <= limit:  # False for NaN
        return
    origin = _current.get()[1].get(name)
    now = f" (set by {origin})" if origin and origin != _COMMAND_LINE else ""
    noun = what or UNITS[name]
    detail = f" ({asked})" if asked else ""
    raise LimitError(
        f"{where}: {count(size)} {noun}{detail}; the limit is {count(limit)} "
        f"{UNITS[name]}{now} (raise it with --limit {name}=N)"
    )
