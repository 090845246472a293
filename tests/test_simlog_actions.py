"""Deriving idle / walk / run from speed: windowed speed, hysteresis, dwell, real JuPedSim."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import OptionError
from replay.simlog import DERIVED_VOCABULARY, SpeedThresholds, read_log
from replay.simlog.actions import (
    IDLE,
    RUN,
    WALK,
    absorb_short,
    derive_actions,
    schmitt,
    window_speed,
)
from replay.simlog.tracks import Tracks
from replay.simlog.validate import LogWarning


def _tracks(times, pos, valid) -> Tracks:
    return Tracks.from_dense(np.arange(valid.shape[1]), times, pos, valid)


def _on_grid(tracks: Tracks, per_row, fill) -> np.ndarray:
    """Per-row values laid out (T, A), ``fill`` where an agent has no row."""
    out = np.full((tracks.n_ticks, tracks.n_agents), fill, dtype=np.asarray(per_row).dtype)
    out[tracks.rows.tick, tracks.rows.agent] = per_row
    return out


def speeds(times, pos, valid, **options) -> np.ndarray:
    tracks = _tracks(times, pos, valid)
    return _on_grid(tracks, window_speed(tracks, **options), 0.0)


def actions_of(times, pos, valid, **options) -> np.ndarray:
    tracks = _tracks(times, pos, valid)
    return _on_grid(tracks, derive_actions(tracks, **options), np.int16(-1))


def _path(speeds, dt=0.1):
    """Positions (T, 1, 2) of one agent moving along x at the given speeds (T,)."""
    x = np.concatenate([[0.0], np.cumsum(np.asarray(speeds[1:]) * dt)])
    return np.arange(len(speeds)) * dt, np.stack([x, np.zeros_like(x)], -1)[:, None, :]


def test_window_speed_of_constant_motion_is_exact():
    times, pos = _path(np.full(50, 1.3))
    speed = speeds(times, pos, np.ones((50, 1), bool), window_s=1.0)
    np.testing.assert_allclose(speed, 1.3, rtol=1e-9)


def test_window_speed_never_reaches_across_a_gap():
    times, pos = _path(np.full(40, 1.0))
    valid = np.ones((40, 1), bool)
    valid[20:25] = False
    pos = pos.copy()
    pos[25:] += [100.0, 0.0]  # came back far away: not movement
    speed = speeds(times, pos, valid, window_s=1.0)
    assert np.all(speed[valid] < 1.0 + 1e-9)
    assert np.all(speed[~valid] == 0)


def test_single_tick_presence_has_speed_zero():
    valid = np.zeros((5, 2), bool)
    valid[2, 0] = True
    valid[:, 1] = True
    pos = np.random.default_rng(0).normal(size=(5, 2, 2))
    assert speeds(np.arange(5.0), pos, valid)[2, 0] == 0.0


def test_queue_wobble_reads_as_idle_not_walking():
    rng = np.random.default_rng(5)
    n = 200  # 20 s at 10 fps, jittering a few centimetres a frame around one spot
    pos = np.array([3.0, 2.0]) + rng.uniform(-0.04, 0.04, (n, 1, 2))
    times = np.arange(n) * 0.1
    valid = np.ones((n, 1), bool)
    frame_to_frame = np.linalg.norm(np.diff(pos[:, 0], axis=0), axis=-1) / 0.1
    assert np.median(frame_to_frame) > 0.3  # what a naive per-frame speed would say
    actions = actions_of(times, pos, valid)
    assert (actions == IDLE).all()


def test_hysteresis_holds_between_thresholds():
    signal = np.array([0.0, 0.35, 0.2, 0.28, 0.2, 0.1, 0.28])
    starts = np.zeros_like(signal, bool)
    starts[0] = True
    on = schmitt(signal, 0.3, 0.15, starts)
    np.testing.assert_array_equal(on, [False, True, True, True, True, False, False])
    # A new stretch decides afresh: 0.2 is nearer the exit threshold, so off.
    starts[4] = True
    assert not schmitt(signal, 0.3, 0.15, starts)[4]


def test_short_runs_are_absorbed_but_stretch_starts_kept():
    states = np.array([1, 1, 1, 2, 1, 1, 0, 0, 0, 0])
    starts = np.zeros(10, bool)
    starts[0] = True
    seconds = np.arange(10) * 0.1
    out = absorb_short(states, seconds, starts, min_dwell_s=0.25, tick_seconds=0.1)
    np.testing.assert_array_equal(out, [1, 1, 1, 1, 1, 1, 0, 0, 0, 0])
    # After a gap the new stretch keeps its first (short) state.
    starts[6] = True
    out = absorb_short(
        np.array([1, 1, 1, 1, 1, 0, 2, 1, 1, 1]),
        seconds,
        starts,
        min_dwell_s=0.25,
        tick_seconds=0.1,
    )
    assert out[6] == 2


def test_walk_run_walk_idle_sequence():
    speeds = np.concatenate(
        [np.zeros(20), np.full(30, 1.3), np.full(30, 3.5), np.full(30, 1.3), np.zeros(30)]
    )
    times, pos = _path(speeds)
    actions = actions_of(times, pos, np.ones((len(speeds), 1), bool))[:, 0]
    changes = np.flatnonzero(np.diff(actions)) + 1
    assert [int(actions[0])] + [int(actions[c]) for c in changes] == [IDLE, WALK, RUN, WALK, IDLE]
    assert np.all(np.abs(changes - [20, 50, 80, 110]) <= 6)  # within the 1 s window


def test_thresholds_are_settable():
    speeds = np.full(40, 1.8)
    times, pos = _path(speeds)
    valid = np.ones((40, 1), bool)
    assert (actions_of(times, pos, valid) == WALK).all()
    brisk = SpeedThresholds(run_enter_m_s=1.7, run_exit_m_s=1.5)
    assert (actions_of(times, pos, valid, thresholds=brisk) == RUN).all()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"walk_exit_m_s": 0.5},
            r"^SpeedThresholds\.walk_exit_m_s: expected at most walk_enter_m_s \(0\.3\), got 0\.5$",
        ),
        (
            {"run_exit_m_s": 0.2},
            r"SpeedThresholds\.run_exit_m_s: expected more than walk_enter_m_s \(0\.3\), got 0\.2",
        ),
        ({"window_s": -1.0}, r"SpeedThresholds\.window_s: expected a number >= 0, got -1\.0"),
        ({"min_dwell_s": float("nan")}, r"SpeedThresholds\.min_dwell_s: expected a number >= 0"),
        ({"run_enter_m_s": "fast"}, r"SpeedThresholds\.run_enter_m_s: expected a number >= 0"),
    ],
)
def test_bad_thresholds(kwargs, message):
    with pytest.raises(OptionError, match=message):
        SpeedThresholds(**kwargs)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_ticks=st.integers(1, 40), n_agents=st.integers(1, 5))
def test_batched_equals_per_agent_and_invalid_is_minus_one(seed, n_ticks, n_agents):
    rng = np.random.default_rng(seed)
    valid = rng.random((n_ticks, n_agents)) < 0.8
    steps = rng.normal(0, rng.uniform(0.01, 0.5, (n_agents, 1)), (n_ticks, n_agents, 2))
    pos = np.cumsum(steps, axis=0)
    times = np.cumsum(rng.uniform(0.05, 0.2, n_ticks))
    batched = actions_of(times, pos, valid)
    assert batched.dtype == np.int16
    assert ((batched == -1) == ~valid).all()
    for a in range(n_agents):
        alone = actions_of(times, pos[:, a : a + 1], valid[:, a : a + 1])
        np.testing.assert_array_equal(batched[:, a : a + 1], alone)


def test_recorded_actions_are_kept():
    from pathlib import Path

    grid = Path(__file__).resolve().parents[1] / "scenes" / "examples" / "grid.rlog"
    tracks = read_log(grid)
    assert not tracks.actions_derived and "idle" not in tracks.vocabulary


@pytest.mark.jupedsim
def test_real_jupedsim_queue_is_mostly_idle_and_does_not_flicker(tmp_path):
    from jupedsim_runs import run_scenario

    run = run_scenario("bottleneck", tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        tracks = read_log(run.path)
    assert tracks.actions_derived and tracks.vocabulary == DERIVED_VOCABULARY
    dense = tracks.dense()
    acts, valid = dense.actions, dense.valid
    switches = ((acts[1:] != acts[:-1]) & valid[1:] & valid[:-1]).sum(axis=0)
    seconds = valid.sum(axis=0) / run.fps
    # Hysteresis + 0.5 s dwell: at most about one change a second, far fewer in practice.
    assert np.all(switches <= np.maximum(seconds, 1)), switches
    counts = np.bincount(acts[valid], minlength=3)
    assert counts[WALK] > 0 and counts[IDLE] > 0, counts  # some walk, the queue waits


def test_window_shorter_than_a_tick_is_a_central_difference():
    times, pos = _path(np.full(10, 2.0), dt=0.5)
    speed = speeds(times, pos, np.ones((10, 1), bool), window_s=0.1)
    np.testing.assert_allclose(speed, 2.0)
    with pytest.raises(OptionError, match=r"window_s: expected seconds > 0, got 0"):
        SpeedThresholds(window_s=0)


def test_thresholds_from_a_scene_table():
    from pathlib import Path

    log = Path(__file__).resolve().parents[1] / "scenes" / "examples" / "continuous.rlog"
    slow = read_log(
        log,
        thresholds={
            "walk_enter_m_s": 5.0,
            "walk_exit_m_s": 4.0,
            "run_enter_m_s": 9.0,
            "run_exit_m_s": 8.0,
        },
    )
    assert (slow.dense().actions[slow.dense().valid] == IDLE).all()
    with pytest.raises(
        OptionError, match=r"^SpeedThresholds\.walk: unknown key; known: window_s, walk_enter_m_s"
    ):
        read_log(log, thresholds={"walk": 1.0})
