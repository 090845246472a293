"""Simulation logs of every kind read into one :class:`Tracks` structure.

Each format is a module here exposing ``NAME``, ``sniff(path, head) -> bool`` (a cheap
look at the file's first 64 KiB) and ``read(path, **options) -> Tracks``. :func:`read_log`
picks the reader by content (in the order of :data:`READERS`, unless ``format=`` names
one), derives ``idle`` / ``walk`` / ``run`` from speed when the log records no actions,
and warns (:class:`LogWarning`) about what the motion says was read wrong: agents that
jump faster than a person can move, a unit that is not metres, agents outside the
walkable area for their whole life, a log spanning several storeys.

A reader's options are the keyword-only parameters of its ``read``; those naming files
are listed in its ``PATH_OPTIONS`` (:func:`path_options`).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType
from typing import Any

from replay.errors import LogError, echo, place
from replay.simlog import options as _options
from replay.simlog.actions import DERIVED_VOCABULARY, SpeedThresholds, derive_actions
from replay.simlog.native import write_native
from replay.simlog.options import FORMAT_HINT
from replay.simlog.plausibility import warn_outside, warn_storeys, warn_units
from replay.simlog.tracks import Geometry, Grid, Network, Tracks
from replay.simlog.validate import DEFAULT_MAX_SPEED, LogWarning, check_structure, warn_teleports

__all__ = [
    "DERIVED_VOCABULARY",
    "READERS",
    "Geometry",
    "Grid",
    "LogWarning",
    "Network",
    "SpeedThresholds",
    "Tracks",
    "detect_format",
    "path_options",
    "read_log",
    "reader_options",
    "write_native",
]

#: Reader modules, in the order auto-detection tries them.
READERS = ("native", "jupedsim", "hdf5", "jpscore", "vadere", "pedpy")

# Enough for a header, a column line or an SQLite page with the schema.
_HEAD_BYTES = 64 * 1024


def _reader(name: str) -> ModuleType:
    return importlib.import_module(f"{__name__}.{name}")


def reader_options(format: str) -> dict[str, object]:
    """The options the named reader takes, with their defaults (see its ``read``)."""
    return _options.reader_options(_reader(format))


def path_options(format: str | None = None) -> frozenset[str]:
    """Names of the options of the named reader (of any reader, without one) whose values
    are file paths: a scene resolves them against its own folder."""
    names = READERS if format is None or format not in READERS else (format,)
    return frozenset(k for name in names for k in _options.path_options(_reader(name)))


def _check_file(path: Path) -> None:
    if not path.exists():
        raise LogError(f"{place(path)}: no such file ({path})")
    if not path.is_file():
        raise LogError(f"{place(path)}: not a file ({path})")


def detect_format(path: str | os.PathLike[str]) -> str:
    """Name of the first reader in :data:`READERS` that recognises the file's content.

    Raises
    ------
    LogError
        The file is missing, or no reader recognises it (the message lists the formats).
    """
    path = Path(path)
    _check_file(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(_HEAD_BYTES)
    except OSError as err:
        raise LogError(f"{place(path)}: cannot read: {err.strerror}") from err
    for name in READERS:
        if _reader(name).sniff(path, head):
            return name
    raise LogError(
        f"{place(path)}: not a simulation log this version can read; known "
        f"formats: {', '.join(READERS)} ({FORMAT_HINT})"
    )


def read_log(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    thresholds: SpeedThresholds | dict | None = None,
    max_speed: float = DEFAULT_MAX_SPEED,
    **options: Any,
) -> Tracks:
    """Read any supported simulation log.

    Parameters
    ----------
    path : str or Path
    format : str, keyword-only
        A name from :data:`READERS`; default: detected from the content.
    thresholds : SpeedThresholds or dict, keyword-only
        Speeds for deriving idle / walk / run when the log has no actions (a dict takes
        the field names of ``SpeedThresholds``).
    max_speed : float, keyword-only
        m/s; faster moves between consecutive ticks are reported as a ``LogWarning``.
    **options
        Passed to the reader (see its ``read``).

    Returns
    -------
    Tracks
        ``actions_derived`` is True when the actions came from speed.

    Raises
    ------
    LogError
        Unknown format, unreadable or malformed log (naming file and line or record).
    """
    path = Path(path)
    _check_file(path)
    if isinstance(max_speed, bool) or not isinstance(max_speed, int | float) or not max_speed > 0:
        raise LogError(
            f"{place(path)}: max_speed must be a positive number of m/s, got {echo(max_speed)}"
        )
    if format is None:
        format = detect_format(path)
    elif format not in READERS:
        raise LogError(
            f"{place(path)}: unknown log format {echo(format)}; known formats: {', '.join(READERS)}"
        )
    reader = _reader(format)
    takes = _options.reader_options(reader)
    unknown = [k for k in options if k not in takes]
    if unknown:
        raise LogError(
            f"{place(path)}: the {format} reader does not take the option(s) "
            f"{', '.join(unknown)}; it takes {', '.join(takes) or 'none'}"
        )
    try:
        tracks = reader.read(path, **options)
    except OSError as err:
        raise LogError(f"{place(path)}: cannot read: {err.strerror or err}") from err
    check_structure(tracks)
    if isinstance(thresholds, dict):  # e.g. a scene file's [actions] table
        thresholds = SpeedThresholds.from_dict(thresholds)
    if not tracks.vocabulary:
        codes = derive_actions(tracks, thresholds=thresholds)
        tracks = tracks.with_actions(codes, DERIVED_VOCABULARY, derived=True)
    unit_doubted = warn_units(tracks, options=takes)
    if not unit_doubted:  # every step of a misread unit would be a "jump"
        warn_teleports(tracks, max_speed=max_speed)
    warn_outside(tracks, options=takes, path_options=_options.path_options(reader))
    warn_storeys(tracks, use_z=not unit_doubted)
    return tracks
