"""One agent's animation as a world-space BVH (replay.animation.export)."""

import numpy as np
import pytest
from conftest import synthetic

from replay.animation.export import agent_clip, agent_index, export_agent, export_all
from replay.animation.schedule import animate
from replay.errors import SceneError
from replay.motion import kinematics, quat
from replay.motion.bvh import read_bvh
from replay.simlog.tracks import Tracks


def test_export_is_world_space_bvh(catalog, jupedsim_logs, tmp_path):
    tracks = jupedsim_logs["room"]
    anim = animate(tracks, catalog)
    agent = int(tracks.agent_ids[3])
    path = export_agent(anim, agent, tmp_path / "a.bvh")
    clip = read_bvh(path)
    assert clip.frames == anim.n_frames and clip.fps == pytest.approx(anim.fps, 1e-4)
    assert clip.skeleton.names[:4] == ("Hips", "LHipJoint", "LeftUpLeg", "LeftLeg")
    # Frame 0 is the first tick: the hips are over the simulated position, (x, -y).
    x, y = tracks.dense().positions[0, 3]
    assert np.hypot(clip.root_positions[0, 0] - x, clip.root_positions[0, 2] + y) < 0.15
    assert 0.7 < clip.root_positions[0, 1] < 1.3  # metres, Y up
    # The file holds what the animator computed (to the precision written).
    direct = agent_clip(anim, 3)
    assert np.all(quat.angle_between(direct.rotations, clip.rotations) < 1e-4)
    feet = kinematics.global_positions(clip)[:, list(catalog.feet), 1]
    assert feet.min() > -0.05


def test_agent_absent_at_the_start_holds_its_first_pose(catalog):
    tracks = synthetic([1] * 30, [1.2] * 30)
    valid = tracks.dense().valid.copy()
    valid[:10] = False
    late = Tracks.from_dense(
        tracks.agent_ids,
        tracks.times,
        tracks.dense().positions,
        valid,
        tracks.dense().actions,
        tracks.vocabulary,
        source="late",
    )
    anim = animate(late, catalog)
    clip = agent_clip(anim, 0)
    first = int(np.argmax(anim.window().valid[:, 0]))
    assert first > 0
    assert np.allclose(clip.rotations[:first], clip.rotations[first])


def max_joint_step_deg(p):
    q = quat.unroll(p.rotations[:, 0], axis=0)
    return float(np.degrees(quat.angle_between(q[1:], q[:-1])).max())


def test_agent_index_finds_ids_and_names_missing_ones():
    ids = np.array([4, 9, 2, 11])
    assert agent_index(ids, 9) == 1 and agent_index(ids, 2) == 2
    with pytest.raises(
        SceneError, match=r"^camera: no agent with id 5; the log has 4 agents: 4, 9, 2, 11$"
    ):
        agent_index(ids, 5, where="camera: ")
    with pytest.raises(SceneError, match=r"no agent with id None"):
        agent_index(ids, None)
    many = np.arange(100, 130)
    with pytest.raises(SceneError, match=r"the log has 30 agents: 100, 101, .*, 109 \.\.\.$"):
        agent_index(many, 7)


def test_export_all_writes_one_file_per_agent(tmp_path):
    from conftest import CATALOGS

    from replay.animation.catalog import load_catalog

    two = synthetic([1] * 20, [1.0] * 20)
    tracks = Tracks.from_dense(
        np.array([3, 8]),
        two.times,
        np.concatenate([two.dense().positions, two.dense().positions + [0.0, 2.0]], axis=1),
        np.ones((20, 2), bool),
        np.concatenate([two.dense().actions, two.dense().actions], axis=1),
        two.vocabulary,
        source="two",
    )
    anim = animate(tracks, load_catalog(CATALOGS["default"]))
    paths = export_all(anim, tmp_path / "out")
    assert [p.name for p in paths] == ["agent_3.bvh", "agent_8.bvh"]
    second = read_bvh(paths[1])
    # the second agent walks 2 m beside the first: plane y = 2 is BVH z = -2
    first = read_bvh(paths[0])
    np.testing.assert_allclose(
        second.root_positions[:, 2] - first.root_positions[:, 2], -2.0, atol=0.02
    )
    with pytest.raises(SceneError, match=r"no agent with id 5; the log has 2 agents: 3, 8"):
        export_agent(anim, 5, tmp_path / "x.bvh")


def test_presence_is_the_span_of_the_agent_rows(catalog):
    from replay.animation.export import presence

    tracks = synthetic([1] * 30, [1.2] * 30)
    valid = tracks.dense().valid.copy()
    valid[:10] = False
    late = Tracks.from_dense(
        tracks.agent_ids,
        tracks.times,
        tracks.dense().positions,
        valid,
        tracks.dense().actions,
        tracks.vocabulary,
        source="late",
    )
    anim = animate(late, catalog)
    first, last = presence(anim, 0)
    # It arrives at 1 s, after the log begins, so it fades in first; the log ends with it.
    assert first == pytest.approx(1.0 - anim.options.fade_s) and last == pytest.approx(2.9)
