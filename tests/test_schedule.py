import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_mocap
from jupedsim_runs import run_scenario

from replay.animation import footlock
from replay.animation.catalog import load_catalog
from replay.animation.export import agent_clip, export_agent
from replay.animation.metrics import measure_motion
from replay.animation.schedule import AnimationOptions, animate, layers
from replay.motion import kinematics, quat
from replay.motion.bvh import read_bvh
from replay.simlog import read_log
from replay.simlog.tracks import Tracks

EXAMPLES = ROOT / "scenes" / "examples"
CATALOGS = {
    "cmu": ROOT / "assets" / "cmu_catalog.toml",
    "default": ROOT / "assets" / "catalog.toml",
}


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
    return Tracks(
        np.array([7]),
        t,
        positions,
        np.ones((len(t), 1), bool),
        np.asarray(actions, dtype=np.int16)[:, None],
        vocabulary,
        source="synthetic",
    )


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
    m = measure_motion(animate(jupedsim_logs[name], catalog))
    check_targets(m, f"{name}: {m}")


def example_metrics(catalog, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. 'stairs_down' has no motion
        return measure_motion(animate(read_log(EXAMPLES / f"{name}.rlog"), catalog))


# Foot skating or seam steps measured above the bounds on these examples; each
# is asserted to fail, so a fix shows up as an unexpected pass. See docs/animation.md.
SKATING_MISSES = {
    ("default", "grid"): "seam steps 1311 vs the clips' 1102 deg/s per frame, from a "
    "crawler's hop (0 to 1.1 m/s in 0.3 s) right after it starts "
    "crawling: cell models hop a cell in one tick, then hold two",
}


def catalog_name(catalog) -> str:
    return "default" if Path(catalog.source).name == "catalog.toml" else "cmu"


@pytest.mark.parametrize("name", ["grid", "network", "continuous"])
def test_targets_on_native_examples(catalog, name):
    m = example_metrics(catalog, name)
    known = (catalog_name(catalog), name) in SKATING_MISSES
    check_targets(m, f"{name}: {m}", motion_quality=not known)


@pytest.mark.parametrize("case", sorted(SKATING_MISSES))
def test_known_skating_misses(case):
    catalog, name = case
    if catalog == "cmu":
        require_mocap()
    m = example_metrics(load_catalog(CATALOGS[catalog]), name)
    if m.foot_skating <= m.source_foot_skating + 0.02 and m.seam_step_max <= m.clip_step_max:
        pytest.fail(
            f"{case} now meets the skating target ({m.foot_skating:.3f} vs source "
            f"{m.source_foot_skating:.3f}): remove it from SKATING_MISSES"
        )
    pytest.xfail(f"known limit, {SKATING_MISSES[case]}")


def test_action_switches_are_continuous(catalog):
    # walk 3 s, crouch 3 s (stopped), walk, jump on the spot, run
    speeds = [1.2] * 30 + [0.0] * 30 + [1.2] * 20 + [0.0] * 12 + [3.0] * 30
    actions = [1] * 30 + [3] * 30 + [1] * 20 + [4] * 12 + [2] * 30
    anim = animate(synthetic(actions, speeds), catalog)
    m = measure_motion(anim)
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
    feet = kinematics.global_positions(clip)[:, list(catalog.feet), 1]
    assert feet.min() > -0.05


def test_agent_absent_at_the_start_holds_its_first_pose(catalog):
    tracks = synthetic([1] * 30, [1.2] * 30)
    valid = tracks.valid.copy()
    valid[:10] = False
    late = Tracks(
        tracks.agent_ids,
        tracks.times,
        tracks.positions,
        valid,
        tracks.actions,
        tracks.vocabulary,
        source="late",
    )
    anim = animate(late, catalog)
    clip = agent_clip(anim, 0)
    first = int(np.argmax(anim.valid[:, 0]))
    assert first > 0
    assert np.allclose(clip.rotations[:first], clip.rotations[first])


def max_joint_step_deg(p):
    q = quat.unroll(p.rotations[:, 0], axis=0)
    return float(np.degrees(quat.angle_between(q[1:], q[:-1])).max())


def test_a_state_shorter_than_the_fade_does_not_pop(catalog):
    # idle, one tick of crouch, idle: the fade is three states deep, so no clip's weight
    # jumps between frames (the two-deep fade dropped one from 0.87 to 0 in a frame).
    actions = [0] * 30 + [3] + [0] * 30
    anim = animate(synthetic(actions, [0.0] * 61), catalog)
    clip, _, weight = layers(anim, np.arange(anim.n_frames), [0])
    per_clip = np.zeros((anim.n_frames, len(anim.bank.frames)))
    np.add.at(per_clip, (np.arange(anim.n_frames)[:, None], clip[:, 0]), weight[:, 0])
    steepest = 1.5 / (anim.options.transition * anim.options.fps)  # smoothstep's slope
    assert np.abs(np.diff(per_clip, axis=0)).max() <= steepest + 1e-9


def test_reentering_agent_faces_its_new_direction(catalog):
    t = np.arange(60) * 0.1
    x = np.where(t < 2, 1.2 * t, 2.4 - 1.2 * (t - 4))
    valid = (t < 2) | (t >= 4)
    positions = np.stack([x, np.zeros_like(x)], -1)[:, None]
    tracks = Tracks(
        np.array([3]),
        t,
        positions,
        valid[:, None],
        np.ones((60, 1), np.int16),
        ("idle", "walk"),
        source="gap",
    )
    anim = animate(tracks, catalog)
    back = anim.valid[:, 0] & (anim.times >= 4)
    assert np.allclose(np.degrees(anim.heading[back, 0]), -90.0, atol=2.0)


def test_variety_depends_on_the_agent_id_only(catalog):
    one = synthetic([1] * 30, [1.2] * 30)
    two = Tracks(
        np.array([99, 7]),
        one.times,
        np.repeat(one.positions, 2, axis=1),
        np.ones((30, 2), bool),
        np.ones((30, 2), np.int16),
        one.vocabulary,
        source="two",
    )
    a = animate(one, catalog).poses([5, 20])
    b = animate(two, catalog).poses([5, 20])
    assert np.allclose(a.rotations[:, 0], b.rotations[:, 1])


def test_a_state_held_from_the_first_to_the_last_frame_has_no_enter_or_exit(catalog):
    anim = animate(synthetic([3] * 40, [0.0] * 40), catalog)
    hips = anim.poses().root_positions[:, 0, 1]
    assert np.ptp(hips) < 0.05  # crouched throughout: no standing up at the log's edges


def test_an_agent_seen_at_one_tick_between_frames_gets_a_frame(catalog):
    tracks = synthetic([1] * 9, [1.0] * 9, dt=0.25)
    valid = np.zeros_like(tracks.valid)
    valid[3] = True  # t = 0.75 s lies between frames at 30 fps
    once = Tracks(
        tracks.agent_ids,
        tracks.times,
        tracks.positions,
        valid,
        tracks.actions,
        tracks.vocabulary,
        source="once",
    )
    assert animate(once, catalog).valid.sum() >= 1


@pytest.mark.parametrize(
    ("option", "message"),
    [
        ({"fps": 0}, "fps must be > 0"),
        ({"transition": -1}, "transition must be >= 0"),
        ({"walk_above": 0.01}, "walk_above .* must exceed idle_below"),
    ],
)
def test_animation_options_are_checked(option, message):
    with pytest.raises(ValueError, match=message):
        AnimationOptions(**option)


def test_foot_lock_holds_a_planted_toe_while_the_body_turns(catalog):
    # Walk a circle of radius 1.5 m at 1.2 m/s: the body turns about the hips at 0.8 rad/s,
    # which without locking swings the planted foot.
    dt, n = 0.1, 60
    t = np.arange(n) * dt
    angle = 1.2 * t / 1.5
    x, y = 1.5 * np.sin(angle), 1.5 * (1.0 - np.cos(angle))
    tracks = Tracks(
        np.array([1]),
        t,
        np.stack([x, y], -1)[:, None],
        np.ones((n, 1), bool),
        np.ones((n, 1), np.int16),
        ("idle", "walk"),
        source="corner",
    )
    anim = animate(tracks, catalog)
    assert anim.foot_lock is not None
    fr = np.arange(anim.n_frames)
    _, locked = anim.poses(fr).global_joints()
    free = animate(tracks, catalog, AnimationOptions(foot_lock=False))
    assert free.foot_lock is None
    free_poses = free.poses(fr)
    _, loose = free_poses.global_joints()
    feet = list(catalog.feet)
    # The root is the simulator's: foot locking leaves it alone.
    assert np.array_equal(anim.poses(fr).root_positions, free_poses.root_positions)
    turning = np.abs(np.gradient(anim.heading[:, 0])) * anim.options.fps > 0.5  # rad/s
    assert turning.sum() >= 30
    # Contact runs of the locked feet: until the correction grows past SLIP_FROM_M (then
    # the toe may creep, slower than counts as skating), the toe stays within 1 cm of
    # where it was planted; over whole runs it moves far less than it would unlocked.
    off = np.linalg.norm(anim.foot_lock[:, 0], axis=-1)  # (F, feet)
    held_drift, run_drift, free_drift, runs = 0.0, 0.0, 0.0, 0
    for k, toe in enumerate(feet):
        for start, end in _runs(anim.foot_planted[:, 0, k] & turning):
            if end - start < 6:
                continue
            runs += 1
            p = locked[start:end, 0, toe][:, [0, 2]]
            q = loose[start:end, 0, toe][:, [0, 2]]
            drift = np.linalg.norm(p - p[0], axis=-1)
            firm = np.cumsum(off[start:end, k] > footlock.SLIP_FROM_M) == 0
            held_drift = max(held_drift, drift[firm].max())
            run_drift = max(run_drift, drift.max())
            free_drift = max(free_drift, np.linalg.norm(q - q[0], axis=-1).max())
    assert runs >= 3
    assert free_drift > 0.05  # the turn would have swung the foot
    assert held_drift < 0.01
    assert run_drift < 0.5 * free_drift
    # No knee snaps: angular-velocity steps stay within the source motions' own, and the
    # corner no longer skates beyond the clips.
    m = measure_motion(anim)
    assert m.inside_step_max <= m.clip_step_max
    assert m.foot_skating <= m.source_foot_skating


def _runs(mask):
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return zip(edges[::2], edges[1::2], strict=True)
