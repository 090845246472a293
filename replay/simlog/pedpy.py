"""PedPy-style trajectory tables: ``id, frame, x, y`` with a frame rate.

The layout PedPy's ``TrajectoryData`` holds and that many tools export (PeTrack,
pandas ``to_csv`` of a PedPy frame, other simulators)::

    # fps: 25
    id,frame,x,y
    1,0,0.52,1.10

- A header line names the columns, in any order, separated by commas, semicolons or
  whitespace (the separator is taken from the header line). Accepted names (any case,
  :data:`replay.simlog.columns.ALIASES`): ``id`` (also ``ped``, ``ped_id``, ``pid``,
  ``pedestrianId``, ``person``, ``agent``, ``agent_id``, ...), ``frame`` (``fr``,
  ``timeStep``, ...), ``x``, ``y``; a unit may follow the name (``x/cm``, ``x[m]``,
  ``x (mm)``). Other columns (``z``, ``speed``, ...) are ignored. ``columns=`` names the
  fields in file order instead (``columns=frame,id,x,y``), for headers in other words.
- Lines starting with ``#`` are comments; one of them may give the frame rate
  (``# fps: 25``, ``# framerate: 25``, ``# frame rate = 25``); the option ``fps=``
  overrides it, and one of the two is required. Frame ``k`` is at ``k / fps`` seconds.
- Positions are metres unless the header's unit or the option ``unit=`` says otherwise.
- Rows may come in any order (PedPy sorts by id, then frame).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from replay.errors import LogError, echo, place
from replay.simlog.columns import find_roles, parse_columns, role
from replay.simlog.options import option_hint
from replay.simlog.rows import tracks_from_rows
from replay.simlog.table import read_table
from replay.simlog.tracks import Tracks

NAME = "pedpy"
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_FPS = re.compile(r"^#.*?\b(?:fps|frame\s*rate|framerate)\b\s*[:=]?\s*([-+0-9.eE]+)", re.I | re.M)
_HEAD_BYTES = 65536


def _header(head: str) -> tuple[int, str, str | None]:
    """Line number (1-based), text and separator of the first non-comment line."""
    for number, line in enumerate(head.splitlines(), 1):
        text = line.strip()
        if text and not text.startswith("#"):
            sep = "," if "," in text else ";" if ";" in text else None
            return number, text, sep
    return 0, "", None


def _fields(text: str, sep: str | None) -> list[str]:
    return [f.strip() for f in text.split(sep)] if sep else text.split()


def _numbers(fields: list[str]) -> bool:
    try:
        [float(f.strip('"')) for f in fields]
    except ValueError:
        return False
    return bool(fields)


def sniff(path: Path, head: bytes) -> bool:
    """True when the first non-comment line names an id and a frame column (a missing x
    or y is then reported by ``read`` rather than as an unknown format)."""
    _, text, sep = _header(head.decode("utf-8-sig", "replace"))
    return {"id", "frame"} <= {role(w)[0] for w in _fields(text, sep)}


def _frame_rate(head: str, path: Path, fps) -> float:
    if fps is None:
        match = _FPS.search(head)
        if not match:
            raise LogError(
                f"{place(path)}: no frame rate; add a comment line "
                "'# fps: <frames per second>' or " + option_hint("fps", 25)
            )
        fps = match.group(1)
    try:
        value = float(fps)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value) or value <= 0:
        raise LogError(f"{place(path)}: frame rate {echo(fps)} is not a positive number")
    return value


def read(
    path: Path,
    *,
    fps: float | None = None,
    unit: str | None = None,
    columns: str | Sequence[str] | None = None,
) -> Tracks:
    """Read an ``id, frame, x, y`` table.

    Parameters
    ----------
    path : pathlib.Path
    fps : float, optional
        Frames per second (else from a ``# fps:`` comment).
    unit : {'m', 'cm', 'mm'}, optional
        Unit of x and y, overriding the header's.
    columns : str or list of str, optional
        The fields in file order (``'frame,id,x,y'``; other names skip a field), instead
        of the header's names.

    Returns
    -------
    Tracks
        No actions; ``metadata`` has ``fps`` and ``unit``.
    """
    path = Path(path)
    with open(path, "rb") as f:
        # utf-8-sig: spreadsheet exports start with a byte-order mark.
        head = f.read(_HEAD_BYTES).decode("utf-8-sig", "replace")
    line, text, sep = _header(head)
    if not text:
        raise LogError(f"{place(path)}: no header line; expected one naming id, frame, x, y")
    fields = _fields(text, sep)
    where = place(path, line or None)
    if columns is None:
        roles = find_roles(fields, where=where, found=", ".join(fields) or "nothing")
    else:
        roles = parse_columns(columns, where=place(path))
    cols = tuple(roles[k] for k in ("id", "frame", "x", "y"))
    rate = _frame_rate(head, path, fps)
    if columns is not None and _numbers(fields):  # no header line: the first is data
        line, fields = line - 1, []
    found_unit = next((u for c in cols[2:] if c < len(fields) and (u := role(fields[c])[1])), None)
    unit = unit or found_unit or "m"
    if unit not in UNITS:
        raise LogError(
            f"{place(path)}: unknown unit {echo(unit)}; expected one of {', '.join(UNITS)}"
        )
    values, lines = read_table(
        path,
        usecols=cols,
        names=("id", "frame", "x", "y"),
        delimiter=sep,
        skip_lines=line,
        n_fields=len(fields) or None,
    )
    tracks = tracks_from_rows(
        values[:, 1],
        values[:, 0],
        values[:, 2:4] * UNITS[unit],
        tick_seconds=1.0 / rate,
        source=str(path),
        format=NAME,
        rows=lines,
    )
    tracks.metadata.update(fps=rate, unit=unit)
    return tracks
