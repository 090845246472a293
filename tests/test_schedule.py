import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import CATALOGS, ROOT, require_mocap, synthetic

from replay import limits
from replay.animation.catalog import load_catalog
from replay.animation.metrics import measure_motion
from replay.animation.poses import layers
from replay.animation.schedule import AnimationOptions, animate
from replay.errors import LimitError, OptionError
from replay.scene import load_scene, scene_animation
from replay.simlog import read_log
from replay.simlog.tracks import Tracks

EXAMPLES = ROOT / "scenes" / "examples"


# The bounds (docs/animation.md), each a check of MotionMetrics.
TARGETS = {
    "root_rms": lambda m: m.root_rms_m <= 0.05,
    "root_max": lambda m: m.root_max_m <= 0.15,
    "heading_mean": lambda m: m.heading_mean_deg <= 10.0,
    "heading_p95": lambda m: m.heading_p95_deg <= 15.0,
    "root_jump": lambda m: m.root_jump_max_m <= 0.1,
    "skating": lambda m: m.foot_skating <= m.source_foot_skating + 0.02,
    "seam_steps": lambda m: m.seam_step_max <= m.clip_step_max,
    "spins": lambda m: m.spins == 0,
    "turn_rate": lambda m: m.turn_rate_max_deg_s <= 360.0,
    "color_flips": lambda m: m.color_flips == 0,
    # Everyone leaves by an opening (inferred where the log records none) and fades.
    "away_from_openings": lambda m: m.disappearances_away == 0 and m.appearances_away == 0,
    "pops": lambda m: m.pops == 0,
}


def check_targets(m, label, *, skip=()):
    missed = [name for name, ok in TARGETS.items() if name not in skip and not ok(m)]
    assert not missed, f"{label}: missed {missed}: {m}"


@pytest.mark.parametrize("name", ["room", "bottleneck"])
def test_targets_on_jupedsim_runs(catalog, jupedsim_logs, name):
    m = measure_motion(animate(jupedsim_logs[name], catalog))
    check_targets(m, name)


def example_metrics(catalog, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. 'stairs_down' has no motion
        return measure_motion(animate(read_log(EXAMPLES / f"{name}.rlog"), catalog))


# Targets measured missed on these examples; each is asserted to still miss, so a fix
# shows up as an unexpected pass. See docs/animation.md.
KNOWN_MISSES = {
    ("default", "grid"): {
        "heading_p95": "heading p95 33 vs 15 deg (34 before windows): a staircase of cell "
        "hops has no walking direction of its own for 0.3 s at a time",
        "seam_steps": "seam steps 1479 vs the clips' 1102 deg/s per frame, from a crawler's "
        "hop (0 to 1.1 m/s in 0.3 s) right after it starts crawling: cell models hop a "
        "cell in one tick, then hold two",
    },
    ("cmu", "grid"): {
        "heading_p95": "heading p95 34 vs 15 deg (34 before windows): a staircase of cell "
        "hops has no walking direction of its own for 0.3 s at a time",
    },
}


def catalog_name(catalog) -> str:
    return "default" if Path(catalog.source).name == "catalog.toml" else "cmu"


@pytest.mark.parametrize("name", ["grid", "network", "continuous"])
def test_targets_on_native_examples(catalog, name):
    m = example_metrics(catalog, name)
    check_targets(m, name, skip=KNOWN_MISSES.get((catalog_name(catalog), name), {}))


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(c, marks=pytest.mark.mocap) if c[0] == "cmu" else c
        for c in sorted(KNOWN_MISSES)
    ],
)
def test_known_misses(case):
    catalog, name = case
    if catalog == "cmu":
        require_mocap()
    m = example_metrics(load_catalog(CATALOGS[catalog]), name)
    now_met = [target for target in KNOWN_MISSES[case] if TARGETS[target](m)]
    if now_met:
        pytest.fail(f"{case} now meets {now_met}: remove them from KNOWN_MISSES ({m})")
    pytest.xfail("known limits: " + "; ".join(KNOWN_MISSES[case].values()))


@pytest.mark.slow
def test_the_demo_meets_the_targets():
    scene = load_scene(ROOT / "scenes" / "demo.toml")
    m = measure_motion(scene_animation(scene)[2])
    check_targets(m, "demo")


def test_action_switches_are_continuous(catalog):
    # walk 3 s, crouch 3 s (stopped), walk, jump on the spot, run
    speeds = [1.2] * 30 + [0.0] * 30 + [1.2] * 20 + [0.0] * 12 + [3.0] * 30
    actions = [1] * 30 + [3] * 30 + [1] * 20 + [4] * 12 + [2] * 30
    anim = animate(synthetic(actions, speeds), catalog)
    m = measure_motion(anim)
    assert TARGETS["seam_steps"](m) and TARGETS["root_jump"](m)
    p = anim.poses()
    step = np.linalg.norm(np.diff(p.root_positions[:, 0], axis=0), axis=-1)
    assert step.max() < 3.0 / anim.fps + 0.1
    # Crouching lowers the hips well below standing.
    crouch = (anim.times > 4.0) & (anim.times < 5.0)
    walk = anim.times < 2.5
    assert p.root_positions[crouch, 0, 1].mean() < 0.8 * p.root_positions[walk, 0, 1].mean()


def test_heading_follows_velocity_and_is_held_when_stopped(catalog):
    speeds = [1.2] * 20 + [0.0] * 20
    anim = animate(synthetic([1] * 40, speeds), catalog)
    # Moving along plane +x is world +x: heading +90 deg; held after stopping.
    assert np.allclose(np.degrees(anim.window().heading[5:, 0]), 90.0, atol=1.0)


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
    duration = tracks.times[-1] - tracks.times[0]
    # Every tick has a frame: the last one at or just after the last tick.
    assert (anim.n_frames - 2) / 24 < duration - 1e-9 <= (anim.n_frames - 1) / 24 + 1e-9
    assert np.allclose(np.diff(anim.times), 1 / 24)


def test_a_state_shorter_than_the_fade_does_not_pop(catalog):
    # idle, one tick of crouch, idle: the fade is three states deep, so no clip's weight
    # jumps between frames (the two-deep fade dropped one from 0.87 to 0 in a frame).
    actions = [0] * 30 + [3] + [0] * 30
    anim = animate(synthetic(actions, [0.0] * 61), catalog)
    clip, _, weight = layers(anim, anim.window())
    per_clip = np.zeros((anim.n_frames, len(anim.bank.frames)))
    np.add.at(per_clip, (np.arange(anim.n_frames)[:, None], clip[:, 0]), weight[:, 0])
    steepest = 1.5 / (anim.options.transition_s * anim.fps)  # smoothstep's slope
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
    anim = animate(tracks, catalog, AnimationOptions(presence_gap_s=1.0))
    win = anim.window()
    back = win.valid[:, 0] & (win.times >= 4)
    assert np.allclose(np.degrees(win.heading[back, 0]), -90.0, atol=2.0)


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
    assert animate(once, catalog).window().valid.sum() >= 1


@pytest.mark.parametrize(
    ("option", "message"),
    [
        ({"fps": 0}, r"^AnimationOptions\.fps: expected a number > 0, got 0$"),
        ({"fps": float("inf")}, r"^AnimationOptions\.fps: expected a finite number, got inf$"),
        (
            {"transition_s": -1},
            r"^AnimationOptions\.transition_s: expected a number >= 0, got -1$",
        ),
        (
            {"walk_above_m_s": 0.01},
            r"AnimationOptions\.walk_above_m_s: expected more than idle_below_m_s",
        ),
    ],
)
def test_animation_options_are_checked(option, message):
    with pytest.raises(OptionError, match=message):
        AnimationOptions(**option)


# ---------------------------------------------------------------- windows
def _world_joints(poses):
    return poses.global_joints()[1]


@pytest.mark.parametrize("name", ["bottleneck", "room"])
def test_a_window_equals_the_whole_log_at_the_same_frame(catalog, jupedsim_logs, name):
    anim = animate(jupedsim_logs[name], catalog)
    whole = anim.poses()
    everyone = _world_joints(whole)
    rng = np.random.default_rng(0)
    # Single frames, short windows, and frames at and around foot-lock block edges.
    picks = [[f] for f in rng.integers(0, anim.n_frames, 6)] + [[63, 64, 65], [79, 80]]
    picks += [list(range(s, min(s + 5, anim.n_frames))) for s in rng.integers(0, anim.n_frames, 3)]
    for frames in picks:
        frames = [f for f in frames if f < anim.n_frames]
        part = anim.poses(frames)
        cols = np.searchsorted(whole.agents, part.agents)
        assert np.array_equal(whole.agents[cols], part.agents)
        np.testing.assert_array_equal(whole.valid[np.ix_(frames, cols)], part.valid)
        present = whole.valid[frames].any(axis=0)
        assert np.array_equal(whole.agents[present], part.agents), "the same agents present"
        diff = np.abs(everyone[np.ix_(frames, cols)] - _world_joints(part))
        assert diff[part.valid].max() <= 1e-6, frames


def test_nobody_is_drawn_where_the_log_records_nobody(catalog):
    # Two agents, then 20 s in which the log has no row at all, then one of them again:
    # nobody stands in for the missing time (a tracker that lost everyone, a cut log).
    t = np.r_[np.arange(0, 3, 0.1), np.arange(23, 26, 0.1)]
    x = np.linspace(0, 3, t.size)
    positions = np.stack(
        [np.stack([x, np.zeros_like(x)], -1), np.stack([x, np.ones_like(x)], -1)], axis=1
    )
    valid = np.ones((t.size, 2), bool)
    valid[30:, 1] = False  # agent 2 ends at 2.9 s
    tracks = Tracks.from_dense(
        np.array([1, 2]),
        t,
        positions,
        valid,
        np.ones((t.size, 2), np.int16),
        ("idle", "walk"),
        source="gap",
    )
    anim = animate(tracks, catalog)
    win = anim.window()
    # Ends in the open fade out (and beginnings fade in) over fade_s, no longer.
    fade = anim.options.fade_s + 0.5 / anim.fps
    gap = (win.times > 2.9 + fade) & (win.times < 23 - fade)
    assert not win.valid[gap].any(), "someone drawn inside the gap"
    assert (
        win.valid[(win.times > 23.1), 0].all() and not win.valid[(win.times > 3.0 + fade), 1].any()
    )
    fading = win.valid & (win.alpha < 1)
    assert np.all((win.times[fading.any(axis=1)] > 2.9) & (win.times[fading.any(axis=1)] < 23))
    # An agent exists only between its first and last row (to the nearest frame).
    first = win.times[np.argmax(win.valid[:, 1])]
    assert abs(first - 0.0) <= 0.5 / anim.fps


def test_every_tick_is_renderable_and_its_agents_drawn(catalog):
    # A log whose last tick (2.45 s) falls between frames at 30 fps.
    tracks = synthetic([1] * 50, [1.0] * 50, dt=0.05)
    anim = animate(tracks, catalog)
    last = anim.frame_index(float(tracks.times[-1]))
    assert anim.window([last]).valid[0, 0]
    assert anim.frame_time(anim.n_frames - 1) >= tracks.times[-1] - 1e-9


def test_memory_follows_the_agents_present_not_the_log(catalog):
    # 6,000 agents, each recorded at one tick: a schedule of frames x agents would hold
    # 36 million cells per array; a window holds the few agents present.
    import tracemalloc

    n = 6000
    ticks = np.arange(n)
    positions = np.stack([ticks * 0.01, np.zeros(n)], -1)
    from replay.simlog.rows import tracks_from_rows

    tracks = tracks_from_rows(
        ticks,
        ticks,
        positions,
        tick_seconds=0.1,
        actions=np.ones(n, int),
        vocabulary=("idle", "walk"),
        source="diagonal",
    )
    tracemalloc.start()
    try:
        anim = animate(tracks, catalog)
        poses = anim.poses([anim.frame_index(300.0)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # The agent of the nearest tick, and those fading in or out around it.
    assert poses.agents.size <= 2 + 2 * int(np.ceil(anim.options.fade_s / 0.1))
    assert peak < 64 * 2**20, f"peak {peak / 2**20:.0f} MiB"


def test_the_timeline_is_the_same_built_in_chunks(catalog, jupedsim_logs, monkeypatch):
    from dataclasses import fields

    from replay.animation import timeline

    tracks = jupedsim_logs["bottleneck"]
    whole = animate(tracks, catalog).timeline
    monkeypatch.setattr(timeline, "_CHUNK_ROWS", 97)  # many chunks, cut at agent starts
    parts = animate(tracks, catalog).timeline
    for f in fields(whole):
        a, b = getattr(whole, f.name), getattr(parts, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-6, err_msg=f.name)


# ------------------------------------------------------ sizes past the limits
@pytest.mark.parametrize("last", [1e12, 1e17])
def test_frames_past_the_limit_are_refused_before_allocating(last):
    catalog = load_catalog(CATALOGS["default"])
    tracks = Tracks.from_dense(
        np.array([7]),
        np.array([0.0, last]),
        np.zeros((2, 1, 2)),
        np.ones((2, 1), bool),
        np.ones((2, 1), np.int16),
        ("idle", "walk"),
        source="/logs/long.rlog",
    )
    with pytest.raises(
        LimitError,
        match=rf"^long\.rlog: {re.escape(limits.count(last * 30 + 1))} frames "
        rf"\({re.escape(limits.count(last))} s at 30 fps\); the limit is 1,000,000 frames "
        r"\(raise it with --limit frames=N\)$",
    ):
        animate(tracks, catalog)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"fps": 1e9}, r"^fps: 1,000,000,000 fps; the limit is 10,000 fps"),
        ({"fps": float("inf")}, r"^AnimationOptions\.fps: expected a finite number, got inf"),
        (
            {"blend_smoothing_s": 1e9},
            r"blend_smoothing_s: 240,000,000,001 frames of smoothing kernel",
        ),
        ({"level_height_m": 1e300}, r"level_height_m: 1e\+300 m; the limit is 10,000,000 m"),
        (
            {"seed": 1, "transition_s": float("nan")},
            r"AnimationOptions\.transition_s: expected a finite number, got nan",
        ),
    ],
)
def test_option_numbers_past_the_limits(options, message):
    with pytest.raises((LimitError, OptionError), match=message):
        AnimationOptions(**options)


def test_a_log_of_one_tick_animates():
    # Found by tests/test_fuzz.py: with one tick there is no row step, the presence gap
    # was infinite, and the window margin raised OverflowError.
    tracks = Tracks.from_dense(
        np.array([1]),
        np.array([4.0]),
        np.zeros((1, 1, 2)),
        np.ones((1, 1), bool),
        np.ones((1, 1), np.int16),
        ("idle", "walk"),
        source="one.rlog",
    )
    anim = animate(tracks, load_catalog(CATALOGS["default"]))
    assert anim.n_frames == 1 and anim.poses([0]).valid.all()
