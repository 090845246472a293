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
  between the span's first and last row, or within half a frame of either.
* **State runs.** Consecutive rows of one span whose actions map to the same schedule
  state form a run; a run begins halfway between its first row and the row before it
  (or half a frame before a span's first row) and ends likewise.
* **Gait clock.** Along each span the path is smoothed as the root's is (a Gaussian of
  ``smoothing_s`` over time); each step between two rows advances the distance by its
  length and the gait phase by ``length / stride(speed)`` cycles. The schedule spreads a
  step over its frames as the root moves, so feet keep pace with the hips.
* **Heading target.** The direction of the displacement over about
  ``heading_distance_m`` of travel (a window of ``heading_distance_m / speed`` seconds,
  between ``HEADING_MIN_WINDOW_S`` and ``heading_window_s``): where the agent is going,
  not its jitter. Below ``hold_below_m_s`` the last such direction of the span is held,
  and before the span's first movement its first one is taken (an agent waiting at the
  start faces where it will go). A span that never moves faces a fixed direction hashed
  from the agent id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.simlog.actions import absorb_short
from replay.simlog.tracks import Tracks

#: Speed that sets the heading's window is measured over this window (seconds, at least
#: one tick either side): long enough to net out jitter, short enough to follow a stop.
SPEED_WINDOW_S = 0.4
#: The heading's window never shrinks below this (seconds).
HEADING_MIN_WINDOW_S = 0.4
#: A log's colour-by-action holds each action at least this long (seconds).
COLOR_HOLD_S = 0.5


@dataclass(frozen=True, eq=False)
class Timeline:
    """Per-row facts in series order (``M`` rows), plus the span and run tables.

    Series arrays, shape (M,): ``order`` the row in ``tracks.rows``; ``agent``, ``time``
    (s), ``xy`` (m), ``floor`` (m, the row's floor height); ``span`` and ``run`` ids;
    ``phase`` (gait cycles), ``distance`` (m), ``heading`` (radians, unwrapped along the
    series: 0 faces world +Z), ``color`` (action code held >= ``COLOR_HOLD_S``).

    Span table (S,): ``span_agent``, ``span_begin``/``span_end`` (s; half a frame beyond
    the first and last row). Run table (R,): ``run_state`` (schedule state code),
    ``run_begin``/``run_end`` (s), ``run_previous`` (the run before it in the same span,
    or -1), ``run_has_next``, ``run_begin_distance`` (m).

    ``series_of_row`` (N,) maps a row of ``tracks.rows`` to its place in the series.
    """

    order: np.ndarray
    agent: np.ndarray
    time: np.ndarray
    xy: np.ndarray
    floor: np.ndarray
    span: np.ndarray
    run: np.ndarray
    phase: np.ndarray
    distance: np.ndarray
    heading: np.ndarray
    color: np.ndarray
    span_agent: np.ndarray
    span_begin: np.ndarray
    span_end: np.ndarray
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


def build_timeline(
    tracks: Tracks,
    *,
    state_of_action: np.ndarray,
    stride,
    half_frame_s: float,
    gap_s: float | None,
    heading_window_s: float,
    heading_distance_m: float,
    hold_below_m_s: float,
    smoothing_s: float,
    level_height_m: float,
    agent_angles: np.ndarray,
    agent_phases: np.ndarray,
) -> Timeline:
    """The timeline of ``tracks`` (see the module docstring).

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
    heading_window_s, hold_below_m_s, level_height_m : float
    agent_angles, agent_phases : ndarray, shape (A,)
        Per-agent fallback heading (radians) and gait phase offset (cycles).
    """
    order = tracks.by_agent
    rows = tracks.rows
    agent = rows.agent[order].astype(np.int64)
    time = tracks.times[rows.tick[order]]
    xy = rows.xy[order]
    floor = (
        np.zeros(time.shape)
        if rows.level is None
        else np.maximum(rows.level[order], 0).astype(np.float64) * level_height_m
    )
    m = time.shape[0]
    if gap_s is None:
        steps = np.diff(tracks.times)
        gap_s = 3.0 * float(np.median(steps)) if steps.size else np.inf
    starts = np.ones(m, dtype=bool)
    starts[1:] = (agent[1:] != agent[:-1]) | (np.diff(time) > gap_s)
    span = np.cumsum(starts) - 1
    first = np.flatnonzero(starts)
    last = np.r_[first[1:], m] - 1
    idx = np.arange(m)
    span_first = first[span]
    span_last = last[span]

    key = _span_key(time, span)
    speed = _window_speed(key, time, xy, span_first, span_last, SPEED_WINDOW_S)
    # The gait clock and the distance advance along the path smoothed as the root's is
    # (Gaussian over time, smoothing_s), one step per pair of rows; the schedule spreads
    # each step over its frames as the root actually moves (a cell model's hop is one
    # burst of strides, not a slow shuffle over three ticks).
    smooth = _smooth_rows(time, xy, span, smoothing_s)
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
        key,
        time,
        xy,
        starts,
        span_first,
        span_last,
        speed,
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
    run_previous = np.where(begins_span, -1, np.arange(run_first.shape[0]) - 1)
    run_has_next = ~ends_span

    dt = float(np.median(np.diff(tracks.times))) if tracks.n_ticks > 1 else 0.0
    color = absorb_short(codes, time, starts, min_dwell=COLOR_HOLD_S, tick_seconds=dt)

    series_of_row = np.empty(m, dtype=np.int64)
    series_of_row[order] = idx
    return Timeline(
        order=order,
        agent=agent,
        time=time,
        xy=xy,
        floor=floor,
        span=span,
        run=run,
        phase=phase,
        distance=distance,
        heading=heading,
        color=color.astype(np.int16),
        span_agent=agent[first],
        span_begin=time[first] - half_frame_s,
        span_end=time[last] + half_frame_s,
        run_state=state[run_first].astype(np.int16),
        run_begin=run_begin,
        run_end=run_end,
        run_previous=run_previous,
        run_has_next=run_has_next,
        run_begin_distance=run_begin_distance,
        series_of_row=series_of_row,
        gap_s=float(gap_s),
    )


def _heading_targets(
    key, time, xy, starts, first, last, speed, *, distance_m, longest_s, hold_below_m_s, fallback
) -> np.ndarray:
    """Heading (radians, unwrapped along the series) from each row to the next.

    Each step between two rows of a span looks at the displacement over a window centred
    on the step's midpoint, ``distance_m / speed`` long (at least ``HEADING_MIN_WINDOW_S``
    or the step itself, at most ``longest_s``), so at walking speed a corner turns about
    on time and a slow shuffle's jitter nets out. A span's last row keeps the step before
    it; slow steps (displacement speed under ``hold_below_m_s``) hold the last moving
    step's heading, and steps before a span's first movement take that one.
    """
    m = time.shape[0]
    idx = np.arange(m)
    nxt = np.minimum(idx + 1, m - 1)
    step_ok = ~np.r_[starts[1:], True]  # row i and i + 1 are in one span
    mid_t = 0.5 * (time + time[nxt])
    mid_key = 0.5 * (key + key[nxt])
    v = 0.5 * (speed + speed[nxt])
    window = np.clip(distance_m / np.maximum(v, 1e-6), HEADING_MIN_WINDOW_S, longest_s)
    window = np.maximum(window, time[nxt] - time)
    a = _position_at(key, time, xy, first, last, mid_key - window / 2)
    b = _position_at(key, time, xy, first, last, mid_key + window / 2)
    t_a = np.clip(mid_t - window / 2, time[first], time[last])
    t_b = np.clip(mid_t + window / 2, time[first], time[last])
    d = b - a
    dt = np.maximum(t_b - t_a, 1e-9)
    moving = step_ok & (np.hypot(d[:, 0], d[:, 1]) / dt > hold_below_m_s)
    # Plane (dx, dy) is world (dx, 0, -dy); heading = atan2(world x, world z).
    yaw = np.arctan2(d[:, 0], -d[:, 1])
    last_moving = np.maximum.accumulate(np.where(moving, idx, -1))
    next_moving = np.minimum.accumulate(np.where(moving, idx, m)[::-1])[::-1]
    use_last = last_moving >= first
    use_next = ~use_last & (next_moving < last)
    pick = np.where(use_last, last_moving, np.where(use_next, next_moving, 0))
    return np.unwrap(np.where(use_last | use_next, yaw[pick], fallback))


def _position_at(key, time, xy, first, last, at_key) -> np.ndarray:
    """(M, 2) position interpolated along each row's span at series key ``at_key``
    (clamped to the span)."""
    lo_key, hi_key = key[first], key[last]
    k = np.clip(at_key, lo_key, hi_key)
    j = np.clip(np.searchsorted(key, k, side="right"), first + 1, np.maximum(last, first + 1))
    j = np.minimum(j, key.shape[0] - 1)
    i = j - 1
    span = key[j] - key[i]
    w = np.where(span > 0, (k - key[i]) / np.where(span > 0, span, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)
    return xy[i] + w[:, None] * (xy[j] - xy[i])


def _span_key(time: np.ndarray, span: np.ndarray) -> np.ndarray:
    """A key that increases along the series: each span's times, spans far apart."""
    if time.size == 0:
        return time.copy()
    width = float(time.max() - time.min()) + 1e3
    return (time - time.min()) + span * width


def _window_ends(key, time, first, last, window: float):
    """Series positions of the rows ``window / 2`` before and after each row, within its
    span, and at least one row either side where the span has one."""
    idx = np.arange(key.shape[0])
    lo = np.minimum(np.searchsorted(key, key - window / 2, side="left"), idx - 1)
    hi = np.maximum(np.searchsorted(key, key + window / 2, side="right") - 1, idx + 1)
    return np.clip(lo, first, last), np.clip(hi, first, last)


def _window_velocity(key, time, xy, first, last, window: float) -> np.ndarray:
    """(M, 2) displacement over the window divided by its duration; 0 alone in a span."""
    lo, hi = _window_ends(key, time, first, last, window)
    span = time[hi] - time[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        v = (xy[hi] - xy[lo]) / np.where(span > 0, span, 1.0)[:, None]
    return np.where((span > 0)[:, None], v, 0.0)


def _window_speed(key, time, xy, first, last, window: float) -> np.ndarray:
    v = _window_velocity(key, time, xy, first, last, window)
    return np.hypot(v[:, 0], v[:, 1])


def _prefix(step, span_first) -> np.ndarray:
    """Running sum of ``step`` (0 at each span's first row) along each span."""
    total = np.cumsum(step)
    return total - total[span_first]


#: Rows either side a row-level smoothing looks at, at most.
_SMOOTH_ROWS = 32


def _smooth_rows(time, xy, span, sigma_s: float) -> np.ndarray:
    """(M, 2) positions smoothed with a Gaussian of ``sigma_s`` seconds over each span's
    rows (normalised over the rows present: valid at the ends, uneven steps allowed)."""
    if sigma_s <= 0 or time.size < 2:
        return xy.copy()
    m = time.shape[0]
    steps = np.diff(time)[span[1:] == span[:-1]]
    smallest = float(steps.min()) if steps.size else 1.0
    reach = int(min(_SMOOTH_ROWS, np.ceil(4.0 * sigma_s / max(smallest, 1e-9))))
    num = xy.copy()
    den = np.ones(m)
    for k in range(1, reach + 1):
        for lo, hi in ((slice(k, None), slice(None, -k)), (slice(None, -k), slice(k, None))):
            same = span[lo] == span[hi]
            w = np.where(same, np.exp(-0.5 * ((time[lo] - time[hi]) / sigma_s) ** 2), 0.0)
            num[lo] += w[:, None] * xy[hi]
            den[lo] += w
    return num / den[:, None]
