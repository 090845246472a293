"""Simulation logs of every kind read into one :class:`Tracks` structure.

Each format is a module here exposing ``NAME``, ``sniff(path, head) -> bool`` (a cheap
look at the file's first 64 KiB) and ``read(path, **options) -> Tracks``. :func:`read_log`
picks the reader by content (in the order of :data:`READERS`, unless ``format=`` names
one), derives ``idle`` / ``walk`` / ``run`` from speed when the log records no actions,
and warns (:class:`LogWarning`) about agents that jump faster than a person can move.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from types import ModuleType

from replay.errors import LogError, place
from replay.simlog.actions import DERIVED_VOCABULARY, SpeedThresholds, derive_actions
from replay.simlog.native import write_native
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
    "read_log",
    "write_native",
]

#: Reader modules, in the order auto-detection tries them.
READERS = ("native", "jupedsim", "jpscore", "vadere", "pedpy")

# Enough for a header, a column line or an SQLite page with the schema.
_HEAD_BYTES = 64 * 1024


def _reader(name: str) -> ModuleType:
    return importlib.import_module(f"{__name__}.{name}")


def _check_file(path: Path) -> None:
    if not path.exists():
        raise LogError(f"{place(path)}: no such file ({path})")
    if not path.is_file():
        raise LogError(f"{place(path)}: not a file ({path})")


def detect_format(path) -> str:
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
        f"formats: {', '.join(READERS)} (force one with --format NAME, or "
        f"format= in Python)"
    )


def read_log(
    path,
    *,
    format: str | None = None,
    thresholds: SpeedThresholds | dict | None = None,
    max_speed: float = DEFAULT_MAX_SPEED,
    **options,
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
    if format is None:
        format = detect_format(path)
    elif format not in READERS:
        raise LogError(
            f"{place(path)}: unknown log format {format!r}; known formats: {', '.join(READERS)}"
        )
    reader = _reader(format)
    try:
        inspect.signature(reader.read).bind(path, **options)
    except TypeError as err:
        raise LogError(
            f"{place(path)}: the {format} reader does not take option(s) "
            f"{', '.join(options)} ({err})"
        ) from err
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
    warn_teleports(tracks, max_speed=max_speed)
    return tracks
