"""Vadere ``postvis.traj`` footstep trajectories, with geometry from the ``.scenario``.

Vadere writes one row per footstep, ordered by start time, space separated::

    pedestrianId simTime endTime-PID1 startX-PID1 startY-PID1 endX-PID1 endY-PID1 ...
    1 0.0 0.6545 2.103 8.103 2.1544 7.3269

Column names carry a processor suffix (``-PID1``), so columns are matched by prefix;
other columns (``targetId-PID2``, ...) are ignored. A footstep moves the agent from
(startX, startY) at ``simTime`` to (endX, endY) at ``endTime`` (seconds, metres).

Footsteps are not on a frame grid: positions are interpolated linearly within each
footstep onto a regular grid of ``fps`` frames per second (default 10), frame ``k`` at
``k / fps``. An agent is valid from its first footstep's start to its last one's end;
between footsteps (waiting) it stays where the last one ended.

Geometry comes from the scenario file (``scenario=`` option, or the only ``*.scenario``
beside the trajectory file, as Vadere's output folders hold): ``topography.obstacles``
(POLYGON, RECTANGLE, CIRCLE shapes) become ``Geometry.obstacles``, the topography
``bounds`` the walkable area, and the targets ``metadata["targets"]``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import shapely

from replay.errors import LogError, place
from replay.simlog.rows import tracks_from_rows
from replay.simlog.table import read_table
from replay.simlog.tracks import Geometry, Tracks

NAME = "vadere"
DEFAULT_FPS = 10.0
COLUMNS = ("pedestrianId", "simTime", "endTime", "startX", "startY", "endX", "endY")
_SNIFF = re.compile(rb"^\s*pedestrianId\s+simTime\s", re.M)
# Float noise in Vadere's times: a footstep may start a hair before the last one ended.
_EPS = 1e-9


def sniff(path: Path, head: bytes) -> bool:
    """True when the first line names ``pedestrianId simTime`` and has ``endTime``."""
    first = head.split(b"\n", 1)[0]
    return bool(_SNIFF.match(first)) and b"endTime" in first


def _column_indices(header: str, path: Path) -> tuple[int, ...]:
    names = header.split()
    found = []
    for want in COLUMNS:
        hits = [i for i, n in enumerate(names) if n == want or n.startswith(want + "-")]
        if not hits:
            raise LogError(
                f"{place(path, 1)}: no column {want}; expected "
                f"{' '.join(COLUMNS)} (suffixes like -PID1 allowed), "
                f"found {' '.join(names)}"
            )
        found.append(hits[0])
    return tuple(found)


def _check_steps(agent, start, end, lines, path):
    bad = ~(end >= start - _EPS)
    if bad.any():
        i = int(np.argmax(bad))
        raise LogError(
            f"{place(path, int(lines[i]))}: footstep ends at {end[i]:g} s, before it "
            f"starts ({start[i]:g} s); expected endTime >= simTime"
        )
    same = agent[1:] == agent[:-1]
    overlap = same & (start[1:] < end[:-1] - 1e-6)
    if overlap.any():
        i = int(np.argmax(overlap)) + 1
        raise LogError(
            f"{place(path, int(lines[i]))}: footstep of agent {agent[i]:.0f} starts "
            f"at {start[i]:g} s, before its previous footstep ends "
            f"({end[i - 1]:g} s)"
        )


def _grid_samples(agent, start, end, p0, p1, fps):
    """Interpolate sorted footsteps onto frames k / fps; returns (ticks, agents, xy)."""
    ids, first = np.unique(agent, return_index=True)
    last = np.r_[first[1:], agent.size] - 1
    t0, t1 = start[first], end[last]
    k0 = np.ceil(t0 * fps - 1e-6).astype(np.int64)
    k1 = np.floor(t1 * fps + 1e-6).astype(np.int64)
    counts = np.maximum(k1 - k0 + 1, 0)
    owner = np.repeat(np.arange(ids.size), counts)
    ticks = k0[owner] + np.arange(owner.size) - np.repeat(np.cumsum(counts) - counts, counts)
    # One np.interp for all agents: shift each agent's clock into its own time band.
    band = float(t1.max() - t0.min()) + 1.0
    shift = (np.searchsorted(ids, agent) * band)[:, None]
    knots_t = (np.stack([start, end], axis=1) + shift).ravel()
    knots_t = np.maximum.accumulate(knots_t)  # absorb _EPS overlaps so np.interp sees order
    query = np.clip(ticks / fps, t0[owner], t1[owner]) + owner * band
    xy = np.stack(
        [
            np.interp(query, knots_t, np.stack([p0[:, d], p1[:, d]], axis=1).ravel())
            for d in range(2)
        ],
        axis=1,
    )
    return ticks, ids[owner], xy


def _shape(shape: dict, where: str):
    kind = str(shape.get("type", "")).upper()
    try:
        if kind == "POLYGON":
            return shapely.Polygon([(p["x"], p["y"]) for p in shape["points"]])
        if kind == "RECTANGLE":
            x, y = shape["x"], shape["y"]
            return shapely.box(x, y, x + shape["width"], y + shape["height"])
        if kind == "CIRCLE":
            centre = shape["center"]
            return shapely.Point(centre["x"], centre["y"]).buffer(shape["radius"])
    except (KeyError, TypeError) as err:
        raise LogError(f"{where}: {kind} shape lacks {err}") from None
    raise LogError(
        f"{where}: shape type {kind or 'missing'!r}; expected POLYGON, RECTANGLE or CIRCLE"
    )


def read_scenario(path: Path) -> tuple[Geometry, list]:
    """Obstacles, bounds and targets of a Vadere ``.scenario`` file (JSON)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise LogError(f"{place(path)}: cannot read scenario ({err.strerror})") from None
    except json.JSONDecodeError as err:
        raise LogError(f"{place(path, err.lineno)}: not valid JSON ({err.msg})") from None
    topo = (doc.get("scenario") or {}).get("topography") if isinstance(doc, dict) else None
    if not isinstance(topo, dict):
        raise LogError(f"{place(path)}: no scenario.topography; expected a Vadere scenario")
    obstacles = tuple(
        _shape(o.get("shape", {}), f"{place(path)}: obstacle {o.get('id', i)}")
        for i, o in enumerate(topo.get("obstacles", []))
    )
    targets = [
        _shape(t.get("shape", {}), f"{place(path)}: target {t.get('id', i)}")
        for i, t in enumerate(topo.get("targets", []))
    ]
    bounds = (topo.get("attributes") or {}).get("bounds")
    walkable = None
    if bounds:
        x, y = bounds["x"], bounds["y"]
        walkable = shapely.box(x, y, x + bounds["width"], y + bounds["height"])
    return Geometry(walkable=walkable, obstacles=obstacles), targets


def _find_scenario(path: Path, scenario) -> Path | None:
    if scenario is not None:
        return Path(scenario)
    found = sorted(path.parent.glob("*.scenario"))
    return found[0] if len(found) == 1 else None


def read(path: Path, *, fps: float = DEFAULT_FPS, scenario=None) -> Tracks:
    """Read a Vadere ``postvis.traj`` and interpolate it onto a frame grid.

    Parameters
    ----------
    path : pathlib.Path
    fps : float
        Frames per second of the grid positions are interpolated onto.
    scenario : path-like, optional
        The ``.scenario`` file for geometry; by default the only one beside ``path``.

    Returns
    -------
    Tracks
        No actions; ``metadata`` has ``fps``, ``footsteps``, ``scenario`` and ``targets``.
    """
    path = Path(path)
    if not np.isfinite(fps) or fps <= 0:
        raise LogError(f"{place(path)}: fps must be a positive number, got {fps!r}")
    with open(path, encoding="utf-8", errors="replace") as f:
        header = f.readline()
    cols = _column_indices(header, path)
    values, lines = read_table(
        path, usecols=cols, names=COLUMNS, skip_lines=1, n_fields=len(header.split())
    )
    order = np.lexsort((values[:, 1], values[:, 0]))  # by agent, then start time
    values, lines = values[order], lines[order]
    agent, start, end = values[:, 0], values[:, 1], values[:, 2]
    _check_steps(agent, start, end, lines, path)
    ticks, ids, xy = _grid_samples(agent, start, end, values[:, 3:5], values[:, 5:7], fps)
    scenario_path = _find_scenario(path, scenario)
    geometry, targets = read_scenario(scenario_path) if scenario_path else (None, [])
    tracks = tracks_from_rows(
        ticks, ids, xy, tick_seconds=1.0 / fps, geometry=geometry, source=str(path), format=NAME
    )
    tracks.metadata.update(
        fps=fps,
        footsteps=int(values.shape[0]),
        targets=targets,
        scenario=str(scenario_path) if scenario_path else None,
    )
    return tracks
