"""Column names of text trajectory tables: the aliases readers accept, the ``columns=``
option, and a check that the id and frame columns are not read the wrong way round.

Tools name the same four fields differently: ``ID FR X Y`` (jpscore), ``id frame x/cm``
(PeTrack), ``ped_id`` (PedPy exports), ``pedestrianId timeStep`` (Vadere), ``frame ped``
(ETH/UCY conversions, frame first). :func:`role` maps a header word to the field it means.
A file without a header is read by position; the ``columns=`` option
(``columns=frame,id,x,y``) names the fields in file order instead.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from replay.errors import LogError, echo
from replay.simlog.options import option_hint

#: Header words for each field, compared in lower case after a unit (``x/cm``, ``x[m]``,
#: ``x (mm)``) and a Vadere processor suffix (``x-PID1``) are taken off.
ALIASES = {
    "id": (
        "id",
        "pid",
        "ped",
        "ped_id",
        "pedid",
        "pedestrian",
        "pedestrianid",
        "pedestrian_id",
        "person",
        "person_id",
        "agent",
        "agent_id",
    ),
    "frame": ("fr", "frame", "frame_id", "frame_number", "timestep", "time_step"),
    "x": ("x", "pos_x"),
    "y": ("y", "pos_y"),
    "z": ("z", "pos_z"),
}
#: The fields every table must have (``z`` is read where a file has it).
REQUIRED = ("id", "frame", "x", "y")
_ROLE = {alias: role for role, aliases in ALIASES.items() for alias in aliases}
_WORD = re.compile(
    r"""^\s*["']?([A-Za-z_]+)(?:-PID\d+)?\s*(?:[/\[(]\s*(m|cm|mm)\s*[\])]?)?["']?\s*$""",
    re.I,
)
# An agent moving this many times farther per frame than the other reading of the same
# file would have it is not one person: the id and frame columns are swapped.
_SWAP_RATIO = 3.0
_MIN_PAIRS = 10


def role(word: str) -> tuple[str | None, str | None]:
    """The field a header word names (``'id'``, ``'frame'``, ``'x'``, ``'y'``, ``'z'`` or
    None) and the unit it carries (``'cm'`` for ``x/cm``), e.g. ``role('x/cm')``."""
    m = _WORD.match(word)
    if not m:
        return None, None
    unit = m.group(2).lower() if m.group(2) else None
    return _ROLE.get(m.group(1).lower()), unit


def find_roles(words: Sequence[str], *, where: str, found: str) -> dict[str, int]:
    """Index of each field among header ``words`` (the first word naming it wins).

    Raises ``LogError`` naming the first required field no word names.
    """
    out: dict[str, int] = {}
    for i, word in enumerate(words):
        r, _ = role(word)
        if r is not None and r not in out:
            out[r] = i
    for key in REQUIRED:
        if key not in out:
            raise LogError(
                f"{where}: no column {echo(key)} in the header; expected id, frame, x, y "
                f"(found {found}); to name the fields in file order, "
                + option_hint("columns", "id,frame,x,y")
            )
    return out


def parse_columns(value: str | Sequence[str], *, where: str) -> dict[str, int]:
    """Field index of each field named by the ``columns=`` option.

    ``value`` is ``'frame,id,x,y'`` (or a list of names), one name per field in file
    order; ``id``, ``frame``, ``x``, ``y`` (and their aliases) must each appear once, ``z``
    may; any other name, or an empty one (``frame,id,,x,y``), skips a field.
    """
    names = value.split(",") if isinstance(value, str) else value
    if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
        raise LogError(
            f"{where}: columns must name the fields in file order, e.g. 'frame,id,x,y'; "
            f"got {echo(value)}"
        )
    out: dict[str, int] = {}
    for i, name in enumerate(names):
        r, _ = role(name) if name.strip() else (None, None)
        if r in out:
            raise LogError(
                f"{where}: columns={echo(value)} names {r} twice (fields {out[r] + 1}, {i + 1})"
            )
        if r is not None:
            out[r] = i
    missing = [k for k in REQUIRED if k not in out]
    if missing:
        raise LogError(
            f"{where}: columns={echo(value)} names no {', '.join(missing)}; expected one name "
            "per field in file order, with id, frame, x and y among them (e.g. frame,id,x,y)"
        )
    return out


def _step_per_frame(agents, frames, xy) -> float | None:
    """Median distance an agent moves per frame between its consecutive rows (None when
    fewer than a few agents have two rows)."""
    order = np.lexsort((frames, agents))
    a, f, p = agents[order], frames[order], xy[order]
    pair = (a[1:] == a[:-1]) & (f[1:] > f[:-1])
    if pair.sum() < _MIN_PAIRS:
        return None
    dist = np.linalg.norm(p[1:] - p[:-1], axis=1)[pair]
    return float(np.median(dist / (f[1:] - f[:-1])[pair]))


def check_id_frame(
    ids: np.ndarray, frames: np.ndarray, xy: np.ndarray, *, where: str, names: str
) -> None:
    """Refuse a table whose id and frame fields, taken by position, are swapped.

    Read the right way round, each agent's consecutive rows are one person a small step
    apart; read the wrong way (an ETH/UCY ``frame ped x y`` file taken as ``id frame x y``)
    an "agent" is one frame and its "steps" jump between different people. Both readings
    are measured (median distance per frame between an agent's consecutive rows), and the
    file is refused when the other reading is ``_SWAP_RATIO`` times smoother.

    ``names`` is how the message calls the two fields as read (``'ID FR'``).
    """
    ids, frames = np.asarray(ids), np.asarray(frames)
    as_read = _step_per_frame(ids, frames, xy)
    swapped = _step_per_frame(frames, ids, xy)
    if as_read is None or swapped is None or not as_read > _SWAP_RATIO * swapped:
        return
    first, second = names.split()
    raise LogError(
        f"{where}: the first two fields do not read as {first} {second}: agents would "
        f"jump {as_read:.3g} units a frame, against {swapped:.3g} with the two swapped "
        f"(frame first, as ETH/UCY files are); if so, {option_hint('columns', 'frame,id,x,y')}"
        f", or columns=id,frame,x,y to read it as it is"
    )
