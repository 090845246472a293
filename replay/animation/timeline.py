"""Every agent's life in a log, once per row: presence spans, runs of one state, the
gait clock, the distance walked and the way the agent is heading.

Built once per log in O(rows), vectorised over the log's rows in *series* order (every
agent's rows one after the other, in time). It holds all the schedule needs from far
away in time -- where a presence span begins and ends, when the current state began
and will end, how far the gait has advanced, which way the agent last went -- so any
window of frames can be animated from the rows around it alone (work proportional to
what is drawn, :mod:`replay.animation.schedule`).

Rules (times in seconds, positions in metres on the simulation plane):

* **Presence.** An agent exists from its first row to its last, in *spans*: consecutive
  rows more than ``gap_s`` apart (a log that records nobody for a while, a tracker that
  lost a person) end one span and start the next. A frame belongs to a span when it lies
  between the span's first and last row, or within half a frame of either -- or within
  the span's *extensions*:
* **Leaving and arriving.** A span that ends before the log's last tick is extended:
  where its last row is within ``EXIT_REACH_M`` of an opening with an outward direction
  (:mod:`replay.simlog.exits`), the agent walks on through it -- toward a point
  ``walk_on_m`` beyond the door, at its last speed (at least ``WALK_OUT_MIN_M_S``) --
  and fades out over the last ``fade_s`` (its velocity turns from the track's last one
  into the walk's with a time constant of ``TURN_S``, so the path has no kink); elsewhere
  it slows to a stop over ``fade_s`` while it fades. A span that begins after the log's
  first tick mirrors this: it walks in through the opening it starts next to, or fades
  in. Between two spans of one agent the extensions take at most half the gap each (then
  both only fade). Extensions last at most ``MAX_EXTENSION_S``.
* **State runs.** Consecutive rows of one span whose actions map to the same schedule
  state form a run; a run begins halfway between its first row and the row before it
  (or half a frame before a span's first row) and ends likewise.
* **Gait clock.** Along each span the path is smoothed about as the root's is (a
  triangle of standard deviation ``smoothing_s``); each step between two rows advances
  the distance by its length and the gait phase by ``length / stride(speed)`` cycles.
  The schedule spreads a step over its frames as the root moves, so feet keep pace with
  the hips.
* **Heading target.** The direction of the displacement over about
  ``heading_distance_m`` of travel around each step between rows (the rows around it,
  widened until they cover that distance and at least ``HEADING_MIN_WINDOW_S``, at most
  ``heading_window_s``): where the agent is going, not its jitter. Below
  ``hold_below_m_s`` the last such direction of the span is held, and before the span's
  first movement its first one is taken (an agent waiting at the start faces where it
  will go). A span that never moves faces a fixed direction hashed from the agent id.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from replay.simlog.actions import absorb_short
from replay.simlog.tracks import Tracks

if TYPE_CHECKING:
    from replay.simlog.exits import Openings

#: The heading's window never shrinks below this (seconds).
HEADING_MIN_WINDOW_S = 0.4
#: A log's colour-by-action holds each action at least this long (seconds).
COLOR_HOLD_S = 0.5
#: An agent walks out (or in) through an opening at least this fast (m/s) ...
WALK_OUT_MIN_M_S = 0.8
#: ... and for at most this long (seconds; a window's margin covers it).
MAX_EXTENSION_S = 3.0
#: Time constant (s) of the turn from a track's last velocity into a walk out.
TURN_S = 0.3
#: Extension kinds of a span end: none (the log's end), a walk through an opening, a fade.
NONE, WALK, FADE = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Timeline:
    """Per-row facts in series order (``M`` rows), plus the span and run tables.

    Series arrays, shape (M,), compact (32-bit) so a long log's timeline stays a small
    multiple of its rows: ``order`` the row in ``tracks.rows``; ``span`` and ``run`` ids;
    ``phase`` (gait cycles), ``distance`` (m along the span), ``heading`` (radians,
    unwrapped along the series: 0 faces world +Z; the heading of the step to the next
    row, a span's last row that of the step before), ``color`` (action code held
    >= ``COLOR_HOLD_S``). :meth:`time`, :meth:`xy` and :meth:`floor` read a row's
    seconds, plane position and floor height (m) from the log itself.

    Span table (S,): ``span_agent``, ``span_begin``/``span_end`` (s; half a frame beyond
    the first and last row and the extensions), ``span_first``/``span_last`` (series
    rows). Extensions (see the module docstring), per span, ``out_`` after its last row
    and ``in_`` before its first: ``*_kind`` (NONE, WALK or FADE), ``*_s`` (seconds),
    ``*_start`` (S, 2) the velocity at the row (plane m/s, along the motion), which a
    walk turns into ``*_velocity`` (S, 2) and a fade slows to 0, ``*_heading`` the walk's
    (radians, unwrapped against the row's), ``*_cycles`` (gait cycles per metre).
    Run table (R,): ``run_state`` (schedule state code),
    ``run_begin``/``run_end`` (s), ``run_previous`` (the run before it in the same span,
    or -1), ``run_has_next``, ``run_begin_distance`` (m).

    ``series_of_row`` (N,) maps a row of ``tracks.rows`` to its place in the series.
    """

    tracks: Tracks
    level_height_m: float
    order: np.ndarray
    span: np.ndarray
    run: np.ndarray
    phase: np.ndarray
    distance: np.ndarray
    heading: np.ndarray
    color: np.ndarray
    span_agent: np.ndarray
    span_begin: np.ndarray
    span_end: np.ndarray
    span_first: np.ndarray
    span_last: np.ndarray
    out_kind: np.ndarray
    out_s: np.ndarray
    out_velocity: np.ndarray
    out_start: np.ndarray
    out_heading: np.ndarray
    out_cycles: np.ndarray
    in_kind: np.ndarray
    in_s: np.ndarray
    in_velocity: np.ndarray
    in_start: np.ndarray
    in_heading: np.ndarray
    in_cycles: np.ndarray
    run_state: np.ndarray
    run_begin: np.ndarray
    run_end: np.ndarray
    run_previous: np.ndarray
    run_has_next: np.ndarray
    run_begin_distance: np.ndarray
    series_of_row: np.ndarray
    gap_s: float

    @property
    def n_runs(self) -> int:
        return self.run_state.shape[0]

    def time(self, series: np.ndarray) -> np.ndarray:
        """Seconds of the rows at series positions ``series`` (any shape)."""
        return self.tracks.times[self.tracks.rows.tick[self.order[series]]]

    def xy(self, series: np.ndarray) -> np.ndarray:
        """Plane positions (..., 2) of the rows at series positions ``series``."""
        return self.tracks.rows.xy[self.order[series]]

    def floor(self, series: np.ndarray) -> np.ndarray:
        """Floor heights (m) of the rows at series positions ``series``."""
        level = self.tracks.rows.level
        if level is None:
            return np.zeros(np.shape(series))
        return np.maximum(level[self.order[series]], 0).astype(np.float64) * self.level_height_m


#: Rows of a log's series processed at once while building its timeline: the
#: temporaries of a chunk are a few hundred bytes a row.
_CHUNK_ROWS = 1 << 18


def build_timeline(
    tracks: Tracks,
    *,
    state_of_action: np.ndarray,
    stride: Callable[[np.ndarray], np.ndarray],
    half_frame_s: float,
    gap_s: float | None,
    heading_window_s: float,
    heading_distance_m: float,
    hold_below_m_s: float,
    smoothing_s: float,
    level_height_m: float,
    agent_angles: np.ndarray,
    agent_phases: np.ndarray,
    openings: Openings | None = None,
    fade_s: float = 0.5,
    walk_on_m: float = 1.0,
) -> Timeline:
    """The timeline of ``tracks`` (see the module docstring).

    Built a chunk of agents at a time (everything here is per agent), so the memory it
    needs beyond its result is that of one chunk.

    Parameters
    ----------
    tracks : Tracks
    state_of_action : ndarray of int16, shape (len(vocabulary) + 1,)
        Schedule state per action code; the last entry is for rows without an action.
    stride : callable
        Metres per gait cycle at a speed (m/s), vectorised.
    half_frame_s : float
        Half the output frame time: how far a span reaches beyond its rows.
    gap_s : float or None
        Rows further apart than this start a new span; None: 3 x the log's median tick.
    heading_window_s, heading_distance_m, hold_below_m_s, smoothing_s, level_height_m
        See :class:`replay.animation.schedule.AnimationOptions`.
    agent_angles, agent_phases : ndarray, shape (A,)
        Per-agent fallback heading (radians) and gait phase offset (cycles).
    openings : replay.simlog.exits.Openings or None
        Where agents leave and arrive (None: nowhere, every end fades).
    fade_s, walk_on_m : float
        Seconds a fade lasts; metres an agent walks on beyond an opening.
    """
    if gap_s is None:
        steps = np.diff(tracks.times)
        gap_s = 3.0 * float(np.median(steps)) if steps.size else np.inf
    m = tracks.n_rows
    order = tracks.by_agent
    out: dict[str, np.ndarray] = {
        "span": np.empty(m, np.int32),
        "run": np.empty(m, np.int32),
        "phase": np.empty(m, np.float32),
        "distance": np.empty(m, np.float32),
        "heading": np.empty(m, np.float32),
        "color": np.empty(m, np.int16),
    }
    parts_of: dict[str, list[np.ndarray]] = {}
    offsets = {"span": 0, "run": 0}
    settings: dict[str, Any] = dict(
        state_of_action=state_of_action,
        stride=stride,
        half_frame_s=half_frame_s,
        gap_s=gap_s,
        heading_window_s=heading_window_s,
        heading_distance_m=heading_distance_m,
        hold_below_m_s=hold_below_m_s,
        smoothing_s=smoothing_s,
        agent_angles=agent_angles,
        agent_phases=agent_phases,
        openings=openings,
        fade_s=fade_s,
        walk_on_m=walk_on_m,
    )
    starts = tracks.agent_starts
    bounds = np.searchsorted(starts, np.arange(0, m, _CHUNK_ROWS), side="right") - 1
    cuts = np.unique(np.r_[starts[np.clip(bounds, 0, starts.size - 1)], m])
    for lo, hi in itertools.pairwise(cuts):
        part = _build_part(tracks, order[lo:hi], **settings)
        for key in out:
            out[key][lo:hi] = part[key] + (offsets[key] if key in offsets else 0)
        for key, value in part["tables"].items():
            if key == "run_previous":
                value = np.where(value >= 0, value + offsets["run"], -1)
            if key in ("span_first", "span_last"):
                value = value + lo  # series positions
            parts_of.setdefault(key, []).append(value)
        offsets["span"] += part["n_spans"]
        offsets["run"] += part["n_runs"]
    tables = {key: np.concatenate(parts) for key, parts in parts_of.items()}
    series_of_row = np.empty(m, dtype=np.int32)
    series_of_row[order] = np.arange(m, dtype=np.int32)
    return Timeline(
        tracks=tracks,
        level_height_m=float(level_height_m),
        order=order,
        **out,
        **tables,
        series_of_row=series_of_row,
        gap_s=float(gap_s),
    )


def _build_part(
    tracks: Tracks,
    order,
    *,
    state_of_action,
    stride,
    half_frame_s,
    gap_s,
    heading_window_s,
    heading_distance_m,
    hold_below_m_s,
    smoothing_s,
    agent_angles,
    agent_phases,
    openings,
    fade_s,
    walk_on_m,
) -> dict:
    """The timeline of the rows ``order`` (whole agents, in series order); span and run
    ids, and series positions, start at 0 here."""
    rows = tracks.rows
    agent = rows.agent[order].astype(np.int64)
    time = tracks.times[rows.tick[order]]
    xy = rows.xy[order]
    m = time.shape[0]
    starts = np.ones(m, dtype=bool)
    starts[1:] = (agent[1:] != agent[:-1]) | (np.diff(time) > gap_s)
    span = np.cumsum(starts) - 1
    first = np.flatnonzero(starts)
    last = np.r_[first[1:], m] - 1
    span_first = first[span]
    span_last = last[span]

    # The gait clock and the distance advance along the path smoothed about as the
    # root's is (smoothing_s), one step per pair of rows; the schedule spreads each step
    # over its frames as the root actually moves (a cell model's hop is one burst of
    # strides, not a slow shuffle over three ticks).
    tick_s = float(np.median(np.diff(tracks.times))) if tracks.n_ticks > 1 else 1.0
    smooth = _smooth_rows(xy, span_first, span_last, smoothing_s / max(tick_s, 1e-9))
    step = np.zeros(m)
    step[1:] = np.hypot(*(smooth[1:] - smooth[:-1]).T)
    step[starts] = 0.0
    dt = np.zeros(m)
    dt[1:] = np.diff(time)
    step_speed = np.where(dt > 0, step / np.where(dt > 0, dt, 1.0), 0.0)
    cycles = np.where(step > 0, step / stride(step_speed), 0.0)
    distance = _prefix(step, span_first)
    phase = _prefix(cycles, span_first) + agent_phases[agent]
    heading = _heading_targets(
        time,
        xy,
        starts,
        span_first,
        span_last,
        distance_m=heading_distance_m,
        longest_s=heading_window_s,
        hold_below_m_s=hold_below_m_s,
        fallback=agent_angles[agent],
    )

    codes = rows.action[order]
    state = state_of_action[np.where(codes >= 0, codes, state_of_action.shape[0] - 1)]
    run_starts = starts.copy()
    run_starts[1:] |= state[1:] != state[:-1]
    run = np.cumsum(run_starts) - 1
    run_first = np.flatnonzero(run_starts)
    run_last = np.r_[run_first[1:], m] - 1
    begins_span = starts[run_first]
    ends_span = np.r_[starts[1:], True][run_last]
    run_begin = np.where(
        begins_span,
        time[run_first] - half_frame_s,
        0.5 * (time[np.maximum(run_first - 1, 0)] + time[run_first]),
    )
    run_end = np.where(
        ends_span,
        time[run_last] + half_frame_s,
        0.5 * (time[run_last] + time[np.minimum(run_last + 1, m - 1)]),
    )
    run_begin_distance = np.where(
        begins_span,
        distance[run_first],
        0.5 * (distance[np.maximum(run_first - 1, 0)] + distance[run_first]),
    )
    ends = _extensions(
        tracks,
        time,
        xy,
        heading,
        first,
        last,
        agent,
        stride=stride,
        openings=openings,
        fade_s=fade_s,
        walk_on_m=walk_on_m,
    )
    # The first and last runs of a span last as long as its extensions.
    run_begin = np.where(begins_span, run_begin - ends["in_s"][span[run_first]], run_begin)
    run_end = np.where(ends_span, run_end + ends["out_s"][span[run_last]], run_end)
    color = absorb_short(
        codes,
        time,
        starts,
        min_dwell_s=COLOR_HOLD_S,
        tick_seconds=tick_s if tracks.n_ticks > 1 else 0.0,
    )
    return {
        "span": span,
        "run": run,
        "phase": phase,
        "distance": distance,
        "heading": heading,
        "color": color,
        "n_spans": first.shape[0],
        "n_runs": run_first.shape[0],
        "tables": {
            "span_agent": agent[first],
            "span_begin": time[first] - half_frame_s - ends["in_s"],
            "span_end": time[last] + half_frame_s + ends["out_s"],
            "span_first": first,
            "span_last": last,
            **ends,
            "run_state": state[run_first].astype(np.int16),
            "run_begin": run_begin,
            "run_end": run_end,
            "run_previous": np.where(begins_span, -1, np.arange(run_first.shape[0]) - 1),
            "run_has_next": ~ends_span,
            "run_begin_distance": run_begin_distance.astype(np.float32),
        },
    }


#: The speed that sets the heading's window is measured over this long (seconds, at
#: least a row either side): long enough to net out jitter, short enough for a stop.
SPEED_WINDOW_S = 0.4


def _extensions(
    tracks, time, xy, heading, first, last, agent, *, stride, openings, fade_s, walk_on_m
) -> dict:
    """The ``out_*`` and ``in_*`` span arrays of :class:`Timeline` (module docstring)."""
    # Room between two spans of one agent: each side takes at most half the gap.
    same_next = np.r_[agent[first[1:]] == agent[first[:-1]], False]
    gap = np.r_[time[first[1:]], np.inf] - time[last]
    room_out = np.where(same_next, 0.5 * gap, np.inf)
    room_in = np.r_[np.inf, room_out[:-1]]
    common = dict(stride=stride, openings=openings, fade_s=fade_s, walk_on_m=walk_on_m)
    out = _extension(
        xy[last],
        _end_velocity(time, xy, last, first),
        heading[last].astype(np.float64),
        time[last] < tracks.times[-1] - 1e-9,
        room_out,
        sign=1.0,
        **common,
    )
    inn = _extension(
        xy[first],
        _end_velocity(time, xy, first, last),
        heading[first].astype(np.float64),
        time[first] > tracks.times[0] + 1e-9,
        room_in,
        sign=-1.0,
        **common,
    )
    return {f"out_{k}": v for k, v in out.items()} | {f"in_{k}": v for k, v in inn.items()}


def _end_velocity(time, xy, end, other) -> np.ndarray:
    """(S, 2) velocity at the rows ``end`` of S spans (whose other ends are ``other``):
    the displacement over the ``SPEED_WINDOW_S`` (at least a row) within the span
    before a last row, or after a first one, per second."""
    toward = np.sign(other - end)  # -1 back from a last row, +1 on from a first
    step = np.abs(time[np.clip(end + toward, 0, time.size - 1)] - time[end])
    rows = np.maximum(SPEED_WINDOW_S / np.where(step > 0, step, np.inf), 1.0)
    lo, hi = np.minimum(end, other), np.maximum(end, other)
    p, t = _along(xy, time, end + toward * rows, lo, hi)
    dt = (time[end] - t) * np.where(toward < 0, 1.0, -1.0)  # seconds along the motion
    d = (xy[end] - p) * np.where(toward < 0, 1.0, -1.0)[:, None]
    ok = dt > 1e-9
    return np.where(ok[:, None], d / np.where(ok, dt, 1.0)[:, None], 0.0)


def _extension(p, u, heading, wanted, room, *, stride, openings, fade_s, walk_on_m, sign):
    """One side's extension of S span ends: at plane points ``p`` (S, 2), velocity ``u``
    (S, 2) and heading there; ``wanted`` (S,) where the log does not simply end;
    ``room`` (S,) seconds before another span of the agent. ``sign`` +1 after the span's
    last row, -1 before its first (then velocities point along the arrival)."""
    n = p.shape[0]
    kind = np.where(wanted & (fade_s > 0), FADE, NONE).astype(np.int8)
    seconds = np.where(kind == FADE, np.minimum(fade_s, room), 0.0)
    velocity = np.zeros_like(u)
    target = heading.copy()
    speed = np.hypot(u[:, 0], u[:, 1])
    if openings is not None and len(openings) and n:
        from replay.simlog.exits import EXIT_REACH_M  # shapely: not at start-up

        which, dist, q = openings.nearest(p)
        normal = openings.outward[np.maximum(which, 0)]
        usable = wanted & (which >= 0) & (dist <= EXIT_REACH_M) & np.isfinite(normal).all(axis=1)
        # Out through the door: toward a point walk_on_m beyond it; in: from there.
        aim = q + normal * walk_on_m
        way = sign * (aim - p)
        length = np.hypot(way[:, 0], way[:, 1])
        # At least its own speed and a walk's; faster where the way is long.
        v = np.maximum.reduce([speed, np.full(n, WALK_OUT_MIN_M_S), length / MAX_EXTENSION_S])
        walk_s = np.maximum(length / v, fade_s)  # gone (faded) at the point
        walk = usable & (length > 1e-6) & (walk_s <= np.minimum(room, MAX_EXTENSION_S))
        direction = way / np.maximum(length, 1e-9)[:, None]
        kind = np.where(walk, WALK, kind).astype(np.int8)
        seconds = np.where(walk, walk_s, seconds)
        velocity = np.where(walk[:, None], direction * v[:, None], velocity)
        yaw = np.arctan2(direction[:, 0], -direction[:, 1])
        turned = heading + np.angle(np.exp(1j * (yaw - heading)))
        target = np.where(walk, turned, target)
    speed = np.hypot(*np.where((kind == WALK)[:, None], velocity, u).T)
    cycles = np.where(speed > 1e-6, 1.0 / stride(speed), 0.0)
    return {
        "kind": kind,
        "s": np.where(kind == NONE, 0.0, np.minimum(seconds, MAX_EXTENSION_S)),
        "velocity": velocity,
        "start": u.copy(),
        "heading": target,
        "cycles": cycles,
    }


def _heading_targets(
    time, xy, starts, first, last, *, distance_m, longest_s, hold_below_m_s, fallback
) -> np.ndarray:
    """Heading (radians, unwrapped along the series) from each row to the next.

    Each step between two rows of a span looks at the displacement over a window centred
    on the step's midpoint, ``distance_m / speed`` long (at least ``HEADING_MIN_WINDOW_S``
    or the step itself, at most ``longest_s``), so at walking speed a corner turns about
    on time and a slow shuffle's jitter nets out. A span's last row keeps the step before
    it; slow steps (displacement speed under ``hold_below_m_s``) hold the last moving
    step's heading, and steps before a span's first movement take that one.

    Windows are measured in rows of the step's own duration (fractional rows,
    interpolated), so there is no search: O(rows) for any log.
    """
    m = time.shape[0]
    idx = np.arange(m, dtype=np.float64)
    nxt = np.minimum(np.arange(m) + 1, m - 1)
    step_ok = ~np.r_[starts[1:], True]  # row i and i + 1 are in one span
    step_s = np.where(step_ok, time[nxt] - time, np.inf)
    # A span's last row has no step of its own: it measures with the step before it.
    step_s = np.where(step_ok, step_s, np.r_[np.inf, step_s[:-1]])
    step_s = np.where(np.isfinite(step_s), step_s, 1.0)
    centre = idx + 0.5
    half = np.maximum(0.5 * SPEED_WINDOW_S / step_s, 1.0)
    a, t_a = _along(xy, time, centre - half, first, last)
    b, t_b = _along(xy, time, centre + half, first, last)
    speed = np.hypot(*(b - a).T) / np.maximum(t_b - t_a, 1e-9)
    window = np.clip(distance_m / np.maximum(speed, 1e-6), HEADING_MIN_WINDOW_S, longest_s)
    half = np.maximum(0.5 * window / step_s, 0.5)  # never less than the step itself
    a, t_a = _along(xy, time, centre - half, first, last)
    b, t_b = _along(xy, time, centre + half, first, last)
    d = b - a
    dt = np.maximum(t_b - t_a, 1e-9)
    moving = step_ok & (np.hypot(d[:, 0], d[:, 1]) / dt > hold_below_m_s)
    # Plane (dx, dy) is world (dx, 0, -dy); heading = atan2(world x, world z).
    yaw = np.arctan2(d[:, 0], -d[:, 1])
    rows = np.arange(m)
    last_moving = np.maximum.accumulate(np.where(moving, rows, -1))
    next_moving = np.minimum.accumulate(np.where(moving, rows, m)[::-1])[::-1]
    use_last = last_moving >= first
    use_next = ~use_last & (next_moving < last)
    pick = np.where(use_last, last_moving, np.where(use_next, next_moving, 0))
    return np.unwrap(np.where(use_last | use_next, yaw[pick], fallback))


def _along(xy, time, at, first, last):
    """Positions (M, 2) and times (M,) at fractional series positions ``at``, clamped to
    each row's span and interpolated between its rows."""
    at = np.clip(at, first, last)
    i = np.floor(at).astype(np.int64)
    j = np.minimum(i + 1, last)
    w = at - i
    return xy[i] + w[:, None] * (xy[j] - xy[i]), time[i] + w * (time[j] - time[i])


def _prefix(step, span_first) -> np.ndarray:
    """Running sum of ``step`` (0 at each span's first row) along each span."""
    total = np.cumsum(step)
    return total - total[span_first]


def _smooth_rows(xy, first, last, sigma_rows: float) -> np.ndarray:
    """(M, 2) positions smoothed along each span: a moving average of ``2h + 1`` rows
    applied twice (a triangle of standard deviation ``sigma_rows``), shrinking at the
    span's ends. O(rows) whatever the width, from running sums."""
    # Two boxes of 2h + 1 rows have variance 2 h (h + 1) / 3.
    h = round((np.sqrt(1.0 + 6.0 * sigma_rows**2) - 1.0) / 2.0)
    out = xy
    for _ in range(2 if h > 0 else 0):
        total = np.vstack([np.zeros((1, 2)), np.cumsum(out, axis=0)])
        idx = np.arange(xy.shape[0])
        lo = np.maximum(idx - h, first)
        hi = np.minimum(idx + h, last) + 1
        out = (total[hi] - total[lo]) / (hi - lo)[:, None]
    return out
