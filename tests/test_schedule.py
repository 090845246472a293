import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import CATALOGS, ROOT, require_mocap, synthetic

from replay.animation.catalog import load_catalog
from replay.animation.metrics import measure_motion
from replay.animation.schedule import AnimationOptions, animate, layers
from replay.simlog import read_log
from replay.simlog.tracks import Tracks

EXAMPLES = ROOT / "scenes" / "examples"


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
    tracks = Tracks.from_dense(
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
    two = Tracks.from_dense(
        np.array([99, 7]),
        one.times,
        np.repeat(one.dense().positions, 2, axis=1),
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
    valid = np.zeros_like(tracks.dense().valid)
    valid[3] = True  # t = 0.75 s lies between frames at 30 fps
    once = Tracks.from_dense(
        tracks.agent_ids,
        tracks.times,
        tracks.dense().positions,
        valid,
        tracks.dense().actions,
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
