"""Small real JuPedSim runs for the reader tests, written by jupedsim itself.

Two scenarios, each a few seconds of simulated time:

- ``room``: a 8 m x 6 m room, 30 agents walking to an exit in the right wall;
- ``bottleneck``: a corridor that narrows to a 0.8 m door, 40 agents, so they queue.

``run_scenario`` returns the path of the SQLite file and what the simulation reported
(frames written, agents, fps), so tests can compare the reader with the simulator.
The trajectory writer is always closed: it keeps the last frames in memory otherwise.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path

import jupedsim as jps
import shapely
from conftest import require_marker

ROOM = shapely.Polygon([(0, 0), (8, 0), (8, 6), (0, 6)])
# A 10 m corridor, 4 m wide, narrowing at x = 6 to a 0.8 m door, then a 2 m exit hall.
BOTTLENECK = shapely.union_all(
    [
        shapely.box(0, 0, 6, 4),
        shapely.box(6, 1.6, 6.4, 2.4),
        shapely.box(6.4, 0, 9, 4),
    ]
)


@dataclass(frozen=True)
class Run:
    path: Path
    frames_written: int  # distinct frames in trajectory_data, as jupedsim wrote them
    agents: int
    fps: float
    walkable: shapely.Geometry


def _simulate(path: Path, area, exit_box, spawn, n_agents, *, seconds, every_nth, seed):
    writer = jps.SqliteTrajectoryWriter(output_file=path, every_nth_frame=every_nth)
    sim = jps.Simulation(
        model=jps.CollisionFreeSpeedModel(), geometry=area, dt=0.01, trajectory_writer=writer
    )
    exit_id = sim.add_exit_stage(list(shapely.box(*exit_box).exterior.coords)[:-1])
    journey = sim.add_journey(jps.JourneyDescription([exit_id]))
    positions = jps.distribute_by_number(
        polygon=spawn,
        number_of_agents=n_agents,
        distance_to_agents=0.5,
        distance_to_polygon=0.25,
        seed=seed,
    )
    for pos in positions:
        sim.add_agent(
            jps.CollisionFreeSpeedModelAgentParameters(
                journey_id=journey, stage_id=exit_id, position=pos
            )
        )
    try:
        while sim.agent_count() > 0 and sim.iteration_count() < seconds * 100:
            sim.iterate()
    finally:
        writer.close()
    with sqlite3.connect(path) as con:
        frames = con.execute("SELECT COUNT(DISTINCT frame) FROM trajectory_data").fetchone()[0]
    return Run(path, frames, n_agents, 1 / (0.01 * every_nth), shapely.from_wkt(area.wkt))


def run_scenario(name: str, folder: Path) -> Run:
    """Simulate scenario ``name`` ('room' or 'bottleneck') into ``folder/name.sqlite``."""
    require_marker("jupedsim", "a JuPedSim run")
    path = Path(folder) / f"{name}.sqlite"
    if name == "room":
        return _simulate(
            path,
            ROOM,
            (7.6, 2.5, 8.0, 3.5),
            shapely.box(0.5, 0.5, 4, 5.5),
            30,
            seconds=4,
            every_nth=10,
            seed=7,
        )
    if name == "bottleneck":
        return _simulate(
            path,
            BOTTLENECK,
            (8.6, 0.2, 9.0, 3.8),
            shapely.box(0.3, 0.3, 5, 3.7),
            40,
            seconds=6,
            every_nth=10,
            seed=11,
        )
    raise ValueError(f"unknown scenario {name!r}")
