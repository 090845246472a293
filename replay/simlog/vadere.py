"""Vadere trajectories -- ``postvis.traj`` footsteps and the older per-time-step output --
with geometry from the ``.scenario``.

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

The older per-time-step output (``TimestepPedestrianIdOutputFile``, e.g.
``postvis.trajectories``) has one row per agent and simulation step::

    timeStep pedestrianId x y targetId
    1 1 2.103 8.103 3

Step ``k`` is at ``k * simTimeStepLength`` seconds: the step length comes from the
scenario's ``attributesSimulation.simTimeStepLength``, or from ``fps=`` (steps per second).
Columns are matched by prefix in both layouts, and ``;`` separates fields where the
header line uses it (Vadere's output files may set ``"separator": ";"``).

Geometry comes from the scenario file (``scenario=`` option, or the only ``*.scenario``
beside the trajectory file, as Vadere's output folders hold): ``topography.obstacles``
(POLYGON, RECTANGLE, CIRCLE shapes) become ``Geometry.obstacles``, the topography
``bounds`` the walkable area, and the targets ``Geometry.exits`` (also in
``metadata["targets"]``). Without one (none beside the file, or several) the log is
drawn without walls, with a ``LogWarning``.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path

import numpy as np
import shapely

from replay.errors import LogError, echo, place
from replay.simlog.options import option_hint
from replay.simlog.rows import tracks_from_rows
from replay.simlog.table import read_table
from replay.simlog.tracks import Geometry, Tracks
from replay.simlog.validate import LogWarning

NAME = "vadere"
PATH_OPTIONS = ("scenario",)
DEFAULT_FPS = 10.0
COLUMNS = ("pedestrianId", "simTime", "endTime", "startX", "startY", "endX", "endY")
STEP_COLUMNS = ("timeStep", "pedestrianId", "x", "y")
_SNIFF = re.compile(rb"^\s*pedestrianId[\s;]+simTime[\s;]", re.M)
_SNIFF_STEPS = re.compile(rb"^\s*timeStep[\s;]+pedestrianId[\s;]+x(-PID\d+)?[\s;]+y", re.M)
# Float noise in Vadere's times: a footstep may start a hair before the last one ended.
_EPS = 1e-9


def sniff(path: Path, head: bytes) -> bool:
    """True when the first line names ``pedestrianId simTime`` and has ``endTime``
    (footsteps), or starts ``timeStep pedestrianId x y`` (per-time-step output)."""
    first = head.split(b"\n", 1)[0]
    return (bool(_SNIFF.match(first)) and b"endTime" in first) or bool(_SNIFF_STEPS.match(first))


def _column_indices(names: list[str], path: Path, wanted) -> tuple[int, ...]:
    found = []
    for want in wanted:
        hits = [i for i, n in enumerate(names) if n == want or n.startswith(want + "-")]
        if not hits:
            raise LogError(
                f"{place(path, 1)}: no column {want}; expected "
                f"{' '.join(wanted)} (suffixes like -PID1 allowed), "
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


def _load_scenario(path: Path) -> dict:
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise LogError(
            f"{place(path)}: cannot read the scenario file {path.resolve()} ({err.strerror})"
        ) from None
    except json.JSONDecodeError as err:
        raise LogError(f"{place(path, err.lineno)}: not valid JSON ({err.msg})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("scenario"), dict):
        raise LogError(f"{place(path)}: no scenario object; expected a Vadere scenario")
    return doc["scenario"]


def read_scenario(path: Path) -> tuple[Geometry, list]:
    """Obstacles, bounds and targets of a Vadere ``.scenario`` file (JSON)."""
    topo = _load_scenario(path).get("topography")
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
    return Geometry(walkable=walkable, obstacles=obstacles, exits=tuple(targets)), targets


def _find_scenario(path: Path, scenario) -> Path | None:
    if scenario is not None:
        return Path(scenario)
    found = sorted(path.parent.glob("*.scenario"))
    if len(found) == 1:
        return found[0]
    what = (
        f"{len(found)} .scenario files beside it ({', '.join(p.name for p in found[:4])})"
        if found
        else "no .scenario file beside it"
    )
    warnings.warn(
        f"{place(path)}: {what} in {path.parent.resolve()}; drawn without obstacles; "
        + option_hint("scenario", "PATH"),
        LogWarning,
        stacklevel=4,
    )
    return None


def _fields(header: str) -> tuple[list[str], str | None]:
    sep = ";" if ";" in header else None
    return [n.strip() for n in header.strip().split(sep)], sep


def _step_seconds(path: Path, fps, scenario_path: Path | None) -> float:
    """Seconds per simulation step of a per-time-step file: ``1 / fps``, else the
    scenario's ``simTimeStepLength``."""
    if fps is not None:
        return 1.0 / fps
    if scenario_path is not None:
        sim = _load_scenario(scenario_path).get("attributesSimulation") or {}
        step = sim.get("simTimeStepLength") if isinstance(sim, dict) else None
        if isinstance(step, int | float) and not isinstance(step, bool) and step > 0:
            return float(step)
    raise LogError(
        f"{place(path)}: no time step: per-time-step output needs the scenario's "
        "attributesSimulation.simTimeStepLength (none found) or the steps per second; "
        + option_hint("fps", 2.5)
    )


def read(
    path: Path, *, fps: float | None = None, scenario: str | os.PathLike[str] | None = None
) -> Tracks:
    """Read a Vadere ``postvis.traj`` (interpolated onto a frame grid) or per-time-step
    trajectory file.

    Parameters
    ----------
    path : pathlib.Path
    fps : float, optional
        Footsteps: frames per second of the grid positions are interpolated onto
        (default 10). Per-time-step output: simulation steps per second (default: from
        the scenario's ``simTimeStepLength``).
    scenario : path-like, optional
        The ``.scenario`` file for geometry; by default the only one beside ``path``.

    Returns
    -------
    Tracks
        No actions; ``metadata`` has ``fps``, ``layout`` (``'footsteps'`` or
        ``'time steps'``), ``footsteps`` (their count; None for time steps),
        ``scenario`` and ``targets``.
    """
    path = Path(path)
    if fps is not None and not (isinstance(fps, int | float) and np.isfinite(fps) and fps > 0):
        raise LogError(f"{place(path)}: fps must be a positive number, got {echo(fps)}")
    with open(path, encoding="utf-8", errors="replace") as f:
        header = f.readline()
    names, sep = _fields(header)
    steps = bool(names) and names[0].startswith("timeStep")
    wanted = STEP_COLUMNS if steps else COLUMNS
    values, lines = read_table(
        path,
        usecols=_column_indices(names, path, wanted),
        names=wanted,
        delimiter=sep,
        skip_lines=1,
        n_fields=len(names),
    )
    grid_fps = DEFAULT_FPS if fps is None else fps  # footstep events go onto this grid
    if steps:
        ticks, ids, xy = values[:, 0], values[:, 1], values[:, 2:4]
    else:
        order = np.lexsort((values[:, 1], values[:, 0]))  # by agent, then start time
        values, lines = values[order], lines[order]
        agent, start, end = values[:, 0], values[:, 1], values[:, 2]
        _check_steps(agent, start, end, lines, path)
        ticks, ids, xy = _grid_samples(agent, start, end, values[:, 3:5], values[:, 5:7], grid_fps)
    # The scenario only once the trajectory has read: a broken file says so first.
    scenario_path = _find_scenario(path, scenario)
    geometry, targets = read_scenario(scenario_path) if scenario_path else (None, [])
    step = _step_seconds(path, fps, scenario_path) if steps else 1.0 / grid_fps
    tracks = tracks_from_rows(
        ticks,
        ids,
        xy,
        tick_seconds=step,
        geometry=geometry,
        source=str(path),
        format=NAME,
        rows=lines if steps else None,
    )
    tracks.metadata.update(
        fps=1.0 / step,
        layout="time steps" if steps else "footsteps",
        footsteps=None if steps else int(values.shape[0]),
        targets=targets,
        scenario=str(scenario_path) if scenario_path else None,
    )
    return tracks
