"""Presence spans and their extensions: agents walk out through openings, fade in the
open, and arrive the same way; windows stay exact."""

import numpy as np
import pytest
import shapely

from replay.animation.schedule import AnimationOptions, animate
from replay.animation.timeline import FADE, NONE, WALK
from replay.simlog.exits import no_openings
from replay.simlog.tracks import Geometry, Tracks

ROOM = shapely.box(0, 0, 8, 6)


def walkers(paths, *, ticks=60, dt=0.1, walkable=ROOM):
    """One agent per (first tick, start, velocity, rows) walking straight; an extra agent
    stands in the room all along, so the log runs on past everyone's end."""
    n = len(paths)
    positions = np.zeros((ticks, n + 1, 2))
    valid = np.zeros((ticks, n + 1), bool)
    for i, (first, start, velocity, rows) in enumerate(paths):
        k = np.arange(rows)
        positions[first : first + rows, i] = np.asarray(start) + np.outer(k * dt, velocity)
        valid[first : first + rows, i] = True
    positions[:, n] = (2.0, 5.0)
    valid[:, n] = True
    return Tracks.from_dense(
        np.arange(n + 1) + 1,
        np.arange(ticks) * dt,
        positions,
        valid,
        np.ones((ticks, n + 1), np.int16),
        ("idle", "walk"),
        geometry=Geometry(walkable=walkable),
        source="room",
    )


def column(anim, agent_index):
    win = anim.window()
    col = win.agent_slot(agent_index)
    return win, col


def test_an_agent_ending_at_a_wall_walks_out_through_the_door_and_fades(catalog):
    # Walking east at 1.2 m/s, the track ends 0.5 m inside the east wall at 2.9 s.
    tracks = walkers([(0, (4.0, 3.0), (1.2, 0.0), 30)])
    anim = animate(tracks, catalog)
    tl = anim.timeline
    assert tl.out_kind[0] == WALK and tl.in_kind[0] == NONE  # there from the log's start
    win, col = column(anim, 0)
    t, ok = win.times, win.valid[:, col]
    end = t[ok].max()
    assert 2.9 + 0.8 < end < 2.9 + 3.0
    x = win.plane[ok, col, 0]
    assert x.max() > 8.0 + 0.5  # through the door, beyond the wall
    step = np.diff(win.plane[ok, col], axis=0) * anim.fps
    assert np.abs(np.diff(step, axis=0)).max() * anim.fps < 8.0, "no kink in the path"
    alpha = win.alpha[ok, col]
    assert np.all(alpha[t[ok] <= end - anim.options.fade_s - 0.05] == 1.0)
    assert alpha[-1] < 0.05 and np.all(np.diff(alpha[t[ok] > 2.9]) <= 1e-6)
    # The building gets the door the agent leaves by.
    assert anim.openings.origin == ("inferred",)


def test_an_agent_ending_in_the_open_slows_to_a_stop_while_it_fades(catalog):
    tracks = walkers([(0, (1.0, 3.0), (1.2, 0.0), 30)])  # ends at x = 4.5, mid-room
    anim = animate(tracks, catalog)
    assert anim.timeline.out_kind[0] == FADE
    win, col = column(anim, 0)
    ok = win.valid[:, col]
    after = ok & (win.times > 2.9 + 1e-6)
    assert after.sum() == pytest.approx(anim.options.fade_s * anim.fps, abs=1.5)
    moved = win.sim_plane[after, col, 0].max() - 4.48
    assert 0.1 < moved < 1.2 * anim.options.fade_s  # slowing: half the distance at 1.2 m/s
    assert win.alpha[after, col][-1] < 0.05
    assert np.all(np.diff(win.alpha[after, col]) <= 1e-6)


def test_arrivals_walk_in_through_a_door_or_fade_in(catalog):
    tracks = walkers(
        [
            (20, (7.8, 2.0), (-1.2, 0.0), 30),  # enters by the east wall at 2 s
            (20, (3.0, 4.0), (0.0, -1.0), 20),  # appears in the middle of the room
        ]
    )
    anim = animate(tracks, catalog)
    tl = anim.timeline
    assert tl.in_kind.tolist()[:2] == [WALK, FADE]
    win = anim.window()
    a, b = win.agent_slot(0), win.agent_slot(1)
    before = win.valid[:, a] & (win.times < 2.0 - 1e-6)
    assert before.any() and win.plane[before, a, 0].max() > 8.0  # came from outside
    assert win.alpha[win.valid[:, a], a][0] < 0.05
    before = win.valid[:, b] & (win.times < 2.0 - 1e-6)
    assert before.sum() == pytest.approx(anim.options.fade_s * anim.fps, abs=1.5)


def test_the_logs_own_ends_and_short_gaps_are_not_extended(catalog):
    # Agent 1 is there from the first tick to the last; agent 2 leaves for 0.4 s.
    ticks = 40
    t = np.arange(ticks) * 0.1
    positions = np.zeros((ticks, 2, 2))
    positions[:, 0] = np.stack([1.0 + 0.5 * t, np.full(ticks, 1.0)], axis=-1)
    positions[:, 1] = (3.0, 3.0)
    valid = np.ones((ticks, 2), bool)
    valid[20:24, 1] = False
    tracks = Tracks.from_dense(
        np.array([1, 2]), t, positions, valid, geometry=Geometry(walkable=ROOM), source="gap"
    )
    anim = animate(tracks, catalog)
    tl = anim.timeline
    assert tl.out_kind[0] == NONE and tl.in_kind[0] == NONE
    first, second = np.flatnonzero(tl.span_agent == 1)
    gap = tl.time(tl.span_first[second]) - tl.time(tl.span_last[first])
    assert tl.out_s[first] + tl.in_s[second] <= gap + 1e-9
    win = anim.window()
    assert np.all(win.alpha[win.valid[:, 0], 0] == 1.0)


def test_no_openings_and_no_fades_is_the_old_pop(catalog):
    tracks = walkers([(0, (4.0, 3.0), (1.2, 0.0), 30)])
    anim = animate(tracks, catalog, AnimationOptions(fade_s=0.0), openings=no_openings())
    assert anim.timeline.out_kind[0] == NONE
    win, col = column(anim, 0)
    ok = win.valid[:, col]
    assert win.times[ok].max() <= 2.9 + 0.5 / anim.fps + 1e-9
    assert np.all(win.alpha[ok, col] == 1.0)


def test_windows_equal_the_whole_log_through_walks_and_fades(catalog):
    tracks = walkers(
        [
            (0, (4.0, 3.0), (1.2, 0.0), 30),
            (20, (7.8, 2.0), (-1.2, 0.0), 30),
            (5, (1.0, 1.0), (1.0, 0.3), 25),
        ]
    )
    anim = animate(tracks, catalog)
    whole = anim.window()
    for frames in ([80], [85, 86, 87], list(range(40, 70)), [5]):
        part = anim.window(frames)
        cols = np.searchsorted(whole.agents, part.agents)
        np.testing.assert_array_equal(whole.valid[np.ix_(frames, cols)], part.valid)
        np.testing.assert_allclose(whole.plane[np.ix_(frames, cols)], part.plane, atol=1e-9)
        np.testing.assert_allclose(whole.alpha[np.ix_(frames, cols)], part.alpha, atol=1e-6)
        np.testing.assert_allclose(whole.heading[np.ix_(frames, cols)], part.heading, atol=1e-9)
