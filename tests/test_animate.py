import warnings

import numpy as np
import pytest
from conftest import ROOT, require_mocap
from jupedsim_runs import run_scenario

from replay import motion, quat
from replay.animate import AnimationOptions, animate
from replay.bvh import read_bvh
from replay.catalog import load_catalog
from replay.export import agent_clip, export_agent
from replay.metrics import measure
from replay.simlog import read_log
from replay.simlog.tracks import Tracks

EXAMPLES = ROOT / "scenes" / "examples"
CATALOGS = {"cmu": ROOT / "assets" / "cmu_catalog.toml",
            "default": ROOT / "assets" / "catalog.toml"}


@pytest.fixture(scope="module", params=sorted(CATALOGS))
def catalog(request):
    if request.param == "cmu":
        require_mocap()
    return load_catalog(CATALOGS[request.param])


@pytest.fixture(scope="module")
def jupedsim_logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("jupedsim")
    return {name: read_log(run_scenario(name, folder).path) for name in ("room", "bottleneck")}


def synthetic(actions, speeds, *, dt=0.1, vocabulary=("idle", "walk", "run", "crouch", "jump")):
    """One agent walking along +x with the given per-tick speeds and action codes."""
    speeds = np.asarray(speeds, dtype=float)
    x = np.concatenate([[0.0], np.cumsum(speeds[:-1] * dt)])
    positions = np.stack([x, np.zeros_like(x)], axis=-1)[:, None, :]
    t = np.arange(len(speeds)) * dt
    return Tracks(np.array([7]), t, positions, np.ones((len(t), 1), bool),
                  np.asarray(actions, dtype=np.int16)[:, None], vocabulary, source="synthetic")


def check_targets(m, label, *, motion_quality=True):
    assert m.root_rms_m <= 0.05, label
    assert m.root_max_m <= 0.15, label
    assert m.heading_mean_deg <= 10.0, label
    assert m.root_jump_max_m <= 0.1, label
    if motion_quality:
        assert m.foot_skating <= m.source_foot_skating + 0.02, label
        assert m.seam_step_max <= m.clip_step_max, label


@pytest.mark.parametrize("name", ["room", "bottleneck"])
def test_targets_on_jupedsim_runs(catalog, jupedsim_logs, name):
    m = measure(animate(jupedsim_logs[name], catalog))
    check_targets(m, f"{name}: {m}")


def example_metrics(catalog, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. 'stairs_down' has no motion
        return measure(animate(read_log(EXAMPLES / f"{name}.rlog"), catalog))


@pytest.mark.parametrize("name", ["grid", "network", "continuous"])
def test_targets_on_native_examples(catalog, name):
    m = example_metrics(catalog, name)
    crawl_hops = name == "grid" and "crawl" in catalog.motions
    check_targets(m, f"{name}: {m}", motion_quality=not crawl_hops)


@pytest.mark.xfail(strict=True, reason="known limit: a cell model's crawlers hop a cell "
                   "in one tick, then hold two; the default catalog's crawl follows the hops "
                   "in time, so its limbs speed up and the feet skate (measured 0.27 against "
                   "0.20 in the source clips); see docs/animation.md")
def test_crawl_quality_on_grid_example():
    m = example_metrics(load_catalog(CATALOGS["default"]), "grid")
    assert m.foot_skating <= m.source_foot_skating + 0.02, m
    assert m.seam_step_max <= m.clip_step_max, m


def test_action_switches_are_continuous(catalog):
    # walk 3 s, crouch 3 s (stopped), walk, jump on the spot, run
    speeds = [1.2] * 30 + [0.0] * 30 + [1.2] * 20 + [0.0] * 12 + [3.0] * 30
    actions = [1] * 30 + [3] * 30 + [1] * 20 + [4] * 12 + [2] * 30
    anim = animate(synthetic(actions, speeds), catalog)
    m = measure(anim)
    assert m.seam_step_max <= m.clip_step_max
    assert m.root_jump_max_m <= 0.1
    p = anim.poses()
    step = np.linalg.norm(np.diff(p.root_positions[:, 0], axis=0), axis=-1)
    assert step.max() < 3.0 / anim.options.fps + 0.1
    # Crouching lowers the hips well below standing.
    crouch = (anim.times > 4.0) & (anim.times < 5.0)
    walk = anim.times < 2.5
    assert p.root_positions[crouch, 0, 1].mean() < 0.8 * p.root_positions[walk, 0, 1].mean()


def test_heading_follows_velocity_and_is_held_when_stopped(catalog):
    speeds = [1.2] * 20 + [0.0] * 20
    anim = animate(synthetic([1] * 40, speeds), catalog)
    # Moving along plane +x is world +x: heading +90 deg; held after stopping.
    assert np.allclose(np.degrees(anim.heading[5:, 0]), 90.0, atol=1.0)


def test_deterministic_and_seeded(catalog, jupedsim_logs):
    tracks = jupedsim_logs["room"]
    a = animate(tracks, catalog).poses([10, 50])
    b = animate(tracks, catalog).poses([10, 50])
    c = animate(tracks, catalog, AnimationOptions(seed=1)).poses([10, 50])
    assert np.array_equal(a.rotations, b.rotations)
    assert np.array_equal(a.root_positions, b.root_positions)
    assert not np.allclose(a.rotations, c.rotations)


def test_batched_poses_equal_per_agent(catalog, jupedsim_logs):
    anim = animate(jupedsim_logs["bottleneck"], catalog)
    frames = np.arange(20, 60, 7)
    everyone = anim.poses(frames)
    for agent in (0, 5, 17):
        one = anim.poses(frames, [agent])
        assert np.allclose(one.rotations[:, 0], everyone.rotations[:, agent])
        assert np.allclose(one.root_positions[:, 0], everyone.root_positions[:, agent])


def test_fps_is_independent_of_the_tick(catalog, jupedsim_logs):
    tracks = jupedsim_logs["room"]
    anim = animate(tracks, catalog, AnimationOptions(fps=24))
    assert anim.n_frames == int((tracks.times[-1] - tracks.times[0]) * 24 + 1e-6) + 1
    assert np.allclose(np.diff(anim.times), 1 / 24)


def test_export_is_world_space_bvh(catalog, jupedsim_logs, tmp_path):
    tracks = jupedsim_logs["room"]
    anim = animate(tracks, catalog)
    agent = int(tracks.agent_ids[3])
    path = export_agent(anim, agent, tmp_path / "a.bvh")
    clip = read_bvh(path)
    assert clip.frames == anim.n_frames and clip.fps == pytest.approx(anim.options.fps, 1e-4)
    assert clip.skeleton.names[:4] == ("Hips", "LHipJoint", "LeftUpLeg", "LeftLeg")
    # Frame 0 is the first tick: the hips are over the simulated position, (x, -y).
    x, y = tracks.positions[0, 3]
    assert np.hypot(clip.root_positions[0, 0] - x, clip.root_positions[0, 2] + y) < 0.15
    assert 0.7 < clip.root_positions[0, 1] < 1.3  # metres, Y up
    # The file holds what the animator computed (to the precision written).
    direct = agent_clip(anim, 3)
    assert np.all(quat.angle_between(direct.rotations, clip.rotations) < 1e-4)
    feet = motion.global_positions(clip)[:, list(catalog.feet), 1]
    assert feet.min() > -0.05


def test_agent_absent_at_the_start_holds_its_first_pose(catalog):
    tracks = synthetic([1] * 30, [1.2] * 30)
    valid = tracks.valid.copy()
    valid[:10] = False
    late = Tracks(tracks.agent_ids, tracks.times, tracks.positions, valid, tracks.actions,
                  tracks.vocabulary, source="late")
    anim = animate(late, catalog)
    clip = agent_clip(anim, 0)
    first = int(np.argmax(anim.valid[:, 0]))
    assert first > 0
    assert np.allclose(clip.rotations[:first], clip.rotations[first])
