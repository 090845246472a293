"""Write scenes/examples/stuck.sqlite and stuck.toml: a JuPedSim run with a stuck agent.

The worked example of docs/debugging.md. A 10 m x 6 m room empties through a 1.2 m
door in its right wall; a store room behind the left wall opens to it only through a
slot 0.3 m wide. JuPedSim routes on the walkable polygon, which has the slot, so the
one agent placed in the store room walks to it and stays there: an agent's body (0.2 m
radius) does not fit. Its 20 colleagues leave. Needs the test extra (jupedsim).
Run: .venv/bin/python scenes/examples/make_stuck.py
"""

import shutil
import sqlite3
import tempfile
from pathlib import Path

import jupedsim as jps
import shapely

HERE = Path(__file__).resolve().parent
ROOM = shapely.box(0, 0, 10, 6)
DOOR = shapely.box(10, 2.4, 10.6, 3.6)  # the way out, 1.2 m
SLOT = shapely.box(-0.4, 4.35, 0, 4.65)  # 0.3 m: narrower than a person
STORE = shapely.box(-3, 3.5, -0.4, 5.5)
AREA = shapely.union_all([ROOM, DOOR, SLOT, STORE])
EXIT = (10.2, 2.4, 10.6, 3.6)
SCENE = """\
# A JuPedSim run with a stuck agent (written by make_stuck.py; docs/debugging.md).
version = 1
log = "stuck.sqlite"

[render]
width_px = 640
height_px = 360

[building]
openings_from = "none"  # the run's one exit stage, declared here: make_stuck.py's EXIT

[[building.openings]]
polygon = [[10.2, 2.4], [10.6, 2.4], [10.6, 3.6], [10.2, 3.6]]

[overlay]
show = ["time", "ids"]

[overlay.plane_areas_m]
slot = [[-0.6, 4.1], [0.2, 4.1], [0.2, 4.9], [-0.6, 4.9]]
"""


def simulate(path: Path, *, seconds: float = 25.0) -> int:
    writer = jps.SqliteTrajectoryWriter(output_file=path, every_nth_frame=10)
    sim = jps.Simulation(
        model=jps.CollisionFreeSpeedModel(), geometry=AREA, dt=0.01, trajectory_writer=writer
    )
    exit_id = sim.add_exit_stage(list(shapely.box(*EXIT).exterior.coords)[:-1])
    journey = sim.add_journey(jps.JourneyDescription([exit_id]))
    crowd = jps.distribute_by_number(
        polygon=shapely.box(1, 0.5, 8, 5.5),
        number_of_agents=20,
        distance_to_agents=0.6,
        distance_to_polygon=0.3,
        seed=3,
    )
    for pos in [*crowd, (-2.0, 4.5)]:  # the last one is in the store room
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
        return con.execute("SELECT COUNT(DISTINCT id) FROM trajectory_data").fetchone()[0]


def main() -> Path:
    target = HERE / "stuck.sqlite"
    with tempfile.TemporaryDirectory() as tmp:
        agents = simulate(Path(tmp) / "stuck.sqlite")
        shutil.copyfile(Path(tmp) / "stuck.sqlite", target)
    (HERE / "stuck.toml").write_text(SCENE, encoding="utf-8")
    print(f"wrote {target} ({agents} agents) and {HERE / 'stuck.toml'}")
    return target


if __name__ == "__main__":
    main()
