"""What a log's motion says about how it was read: the unit, the walkable area, storeys.

A file can be read without error and still be read wrong: centimetres taken for metres,
a geometry from another run, a multi-storey building flattened onto one floor. Each check
here looks at the rows once (vectorised over them) and issues at most one
:class:`~replay.simlog.validate.LogWarning` naming the file, what it found and the reader
option that would change it. Units: metres and seconds (as read).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from typing import Any

import numpy as np

from replay.errors import place
from replay.simlog.options import option_hint
from replay.simlog.tracks import Tracks
from replay.simlog.validate import LogWarning

#: m/s: a median speed of moving agents above this is no crowd of people (sprinters peak
#: near 12 m/s; walkers move at 0.5-2).
MAX_MEDIAN_SPEED = 10.0
#: Median walking speeds (m/s) that a reinterpreted unit must land in to be suggested.
WALKING = (0.2, 4.0)
#: A site this large (m) whose agents step 1-30 units between samples reads as cm.
LARGE_SITE = 200.0
CM_STEPS = (1.0, 30.0)
#: m: more height difference than this within one log is more than one floor.
STOREY = 2.5
#: m: agents this close to the walkable area count as inside it (tracking noise, doors).
OUTSIDE_TOLERANCE = 0.3
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_LISTED = 5


def _warn(tracks: Tracks, text: str) -> None:
    warnings.warn(f"{place(tracks.source or None)}: {text}", LogWarning, stacklevel=3)


def _steps(tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) and duration (s) of every move between an agent's rows at
    consecutive ticks (K,), over all agents."""
    order = tracks.by_agent
    tick, agent = tracks.rows.tick[order], tracks.rows.agent[order]
    pair = (agent[1:] == agent[:-1]) & (tick[1:] == tick[:-1] + 1)
    x, y = tracks.rows.xy[order, 0], tracks.rows.xy[order, 1]  # columns: fast reductions
    dist = np.hypot(np.diff(x), np.diff(y))[pair]
    dt = (tracks.times[tick[1:]] - tracks.times[tick[:-1]])[pair]
    return dist, dt


def warn_units(tracks: Tracks, *, options: Iterable[str] = ()) -> bool:
    """Warn when the motion is implausible for the unit it was read in; True when it warned.

    Implausible: the median speed of moving agents is above ``MAX_MEDIAN_SPEED``; or,
    read as metres, the site spans ``LARGE_SITE`` m while agents step ``CM_STEPS`` units
    between samples (centimetre steps, whatever the frame rate). The message suggests the
    smaller unit that makes the median a walking speed, and names the ``unit`` (or
    ``fps``) option when the reader takes it (``options``: its option names).
    """
    dist, dt = _steps(tracks)
    moving = dist > 0
    if moving.sum() < 2:
        return False
    speed = float(np.median(dist[moving] / dt[moving]))
    step = float(np.median(dist[moving]))
    xy = tracks.rows.xy  # one column at a time: numpy's axis=0 reduction of (N, 2) is 15x slower
    extent = float(max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1])))
    unit = tracks.metadata.get("unit", "m")
    scale = _UNITS.get(unit, 1.0)
    fast = speed > MAX_MEDIAN_SPEED
    large = unit == "m" and extent >= LARGE_SITE and CM_STEPS[0] <= step <= CM_STEPS[1]
    if not (fast or large):
        return False
    found = (
        f"agents move at a median {speed:.3g} m/s, {step:.3g} m between samples, over a "
        f"site {extent:.4g} m across, read as {unit}"
    )
    if fast:
        fits = [
            n
            for n, s in _UNITS.items()
            if s < scale and WALKING[0] <= speed * s / scale <= WALKING[1]
        ]
    else:
        fits = ["cm"]
    if fits:
        factor = _UNITS[fits[0]] / scale
        hint = (
            option_hint("unit", fits[0])
            if "unit" in options
            else "this reader takes no unit option: convert the file to metres"
        )
        text = (
            f"{found}: implausible for people; the unit is probably {fits[0]} "
            f"({speed * factor:.2g} m/s, {step * factor:.2g} m a sample, a site "
            f"{extent * factor:.3g} m across); {hint}"
        )
    else:
        check = [o for o in ("fps", "unit") if o in options]
        text = f"{found}: faster than people move; is the frame rate right, and the unit?" + (
            f" (reader options {', '.join(check)})" if check else ""
        )
    _warn(tracks, text + "; jump check skipped")
    return True


def agents_outside(tracks: Tracks, *, tolerance: float = OUTSIDE_TOLERANCE) -> np.ndarray:
    """Indices of the agents whose every row lies outside the walkable area (less the
    obstacles, grown by ``tolerance`` metres); empty without a walkable area.

    Tests each agent's first row, then all rows of only the agents found outside there.
    """
    geo = tracks.geometry
    if geo is None or geo.walkable is None or tracks.n_rows == 0:
        return np.zeros(0, dtype=np.int64)
    import shapely  # here: only logs with a walkable area need it, not the CLI's start-up

    area: Any = geo.walkable  # a shapely geometry (shapely ships no type hints)
    if geo.obstacles:
        area = area.difference(shapely.union_all(list(geo.obstacles)))
    area = area.buffer(tolerance)
    shapely.prepare(area)
    starts = tracks.agent_starts
    has_rows = starts[1:] > starts[:-1]
    first = tracks.by_agent[np.minimum(starts[:-1], tracks.n_rows - 1)]
    xy = tracks.rows.xy
    suspect = has_rows & ~shapely.contains_xy(area, xy[first, 0], xy[first, 1])
    if not suspect.any():
        return np.zeros(0, dtype=np.int64)
    rows = np.flatnonzero(suspect[tracks.rows.agent])
    inside = shapely.contains_xy(area, xy[rows, 0], xy[rows, 1])
    seen_inside = np.bincount(tracks.rows.agent[rows], weights=inside, minlength=tracks.n_agents)
    return np.flatnonzero(suspect & (seen_inside == 0))


def warn_outside(
    tracks: Tracks, *, options: Iterable[str] = (), path_options: Iterable[str] = ()
) -> int:
    """Warn about agents outside the walkable area for their whole life; their count.

    The hint names the reader's path options (a geometry file) and ``unit`` when the
    reader takes them.
    """
    outside = agents_outside(tracks)
    if not outside.size:
        return 0
    ids = ", ".join(str(tracks.agent_ids[a]) for a in outside[:_LISTED])
    more = f" and {outside.size - _LISTED} more" if outside.size > _LISTED else ""
    hints = [option_hint(o, "PATH") for o in path_options]
    if "unit" in options:
        hints.append(option_hint("unit", "cm"))
    fix = (
        "; if the geometry or the unit is wrong, " + ", or ".join(hints)
        if hints
        else "; the geometry is the file's own: check it matches the run"
    )
    _warn(
        tracks,
        f"{outside.size} of {tracks.n_agents} agent(s) stay outside the walkable area for "
        f"their whole life (ids {ids}{more}); drawn where the log puts them{fix}",
    )
    return int(outside.size)


def warn_storeys(tracks: Tracks, *, use_z: bool = True) -> bool:
    """Warn once when a log spans several storeys (several levels, or z varying more than
    ``STOREY``), saying what is drawn; True when it warned. ``use_z=False`` skips the z
    test (when the unit is in doubt, so is the height)."""
    level = tracks.rows.level
    if level is not None:
        levels = np.unique(level[level >= 0])
        if levels.size > 1:
            _warn(
                tracks,
                f"agents on {levels.size} levels ({', '.join(map(str, levels[:8]))}); "
                "multi-storey buildings are not drawn yet: each agent is drawn at its "
                "level's height (level x [animation] level_height, 3 m by default) and "
                "the building as one floor at ground level",
            )
            return True
    z_range = tracks.metadata.get("z_range") if use_z else None
    if z_range is not None and z_range[1] - z_range[0] > STOREY:
        _warn(
            tracks,
            f"z runs from {z_range[0]:.3g} to {z_range[1]:.3g} m, more than a storey "
            f"({STOREY:g} m): a multi-storey log; multi-storey buildings are not drawn "
            "yet: it is drawn flattened onto one floor at ground level (z is not used), "
            "every floor's people and geometry on the one plan",
        )
        return True
    return False
