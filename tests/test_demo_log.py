"""``scenes/demo.rlog``, the log ``make demo`` renders, and its generator ``scenes/make_demo.py``.

The log is committed, so these tests pin both that it is what the generator writes and
that it is plausible: every action the demo shows, people inside the building, apart
from each other and moving at speeds that fit their action.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely

from replay.simlog import LogWarning, read_log

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "scenes" / "demo.rlog"
ACTIONS = {"walk", "wait", "crouch", "run", "crawl"}
DOOR_X = 16.2  # outer face of the east wall; the door is the only way through it


def _generator():
    spec = importlib.util.spec_from_file_location("make_demo", ROOT / "scenes" / "make_demo.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def tracks():
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)  # a teleport warning fails the test
        return read_log(DEMO)


@pytest.fixture(scope="module")
def speeds(tracks):
    """Speed (m/s) from each tick to the next, with the action at the first; present both."""
    both = tracks.dense().valid[1:] & tracks.dense().valid[:-1]
    step = np.linalg.norm(np.diff(tracks.dense().positions, axis=0), axis=-1)
    speed = step / np.diff(tracks.times)[:, None]
    return speed[both], tracks.dense().actions[:-1][both]


def test_generator_is_deterministic_and_matches_the_committed_log(tmp_path):
    out = _generator().main(tmp_path / "demo.rlog")
    assert out.read_bytes() == DEMO.read_bytes(), (
        "scenes/demo.rlog is stale: run .venv/bin/python scenes/make_demo.py"
    )
    assert not list(tmp_path.glob("*.tmp"))  # written atomically, nothing left behind


def test_scenario_shape(tracks):
    assert DEMO.stat().st_size < 2 * 2**20
    assert tracks.format == "native" and not tracks.actions_derived
    assert 20 <= tracks.n_agents <= 30
    assert np.allclose(np.diff(tracks.times), 0.1)
    assert 25 <= tracks.times[-1] - tracks.times[0] <= 35
    assert tracks.geometry.walkable is not None and len(tracks.geometry.obstacles) >= 3


def test_every_demo_action_is_used(tracks):
    used = {tracks.vocabulary[c] for c in np.unique(tracks.dense().actions[tracks.dense().valid])}
    assert used == ACTIONS


def test_positions_inside_walkable_and_out_of_obstacles(tracks):
    xy = tracks.dense().positions[tracks.dense().valid]
    geometry = tracks.geometry
    assert shapely.contains_xy(geometry.walkable, xy[:, 0], xy[:, 1]).all()
    for obstacle in geometry.obstacles:
        assert not shapely.intersects_xy(obstacle, xy[:, 0], xy[:, 1]).any()
    # The generator keeps body centres 0.2 m from walls and obstacles (less 1 cm for
    # writing positions to the millimetre).
    free = geometry.walkable.difference(shapely.union_all(geometry.obstacles))
    assert shapely.distance(free.boundary, shapely.points(xy)).min() >= 0.19


def test_speeds_fit_the_actions(tracks, speeds):
    speed, codes = speeds
    of = {w: speed[codes == tracks.vocabulary.index(w)] for w in ACTIONS}
    assert speed.max() < 4.0
    assert of["crawl"].max() < 0.6
    assert of["run"].mean() > 2.0
    assert of["wait"].mean() < 0.3
    assert of["crouch"].max() < 0.05  # crouching in place under cover
    assert 0.5 < of["walk"].mean() < 1.5


def test_every_agent_leaves_through_the_door(tracks):
    for a in range(tracks.n_agents):
        present = np.flatnonzero(tracks.dense().valid[:, a])
        assert np.all(np.diff(present) == 1), f"agent {tracks.agent_ids[a]} comes back"
        assert tracks.dense().positions[present[-1], a, 0] > DOOR_X


def test_no_two_agents_closer_than_035_m(tracks):
    p, valid = tracks.dense().positions, tracks.dense().valid
    dist = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    pair = valid[:, :, None] & valid[:, None] & ~np.eye(tracks.n_agents, dtype=bool)
    assert dist[pair].min() >= 0.35
