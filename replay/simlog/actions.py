"""Derive ``idle`` / ``walk`` / ``run`` from movement when a log records no actions.

Continuous simulators (JuPedSim, jpscore, Vadere) log positions only. Speed is measured
as the displacement over a centred time window (``window_s`` seconds), not frame to frame:
queueing agents in JuPedSim wobble 1-5 cm a frame, which frame to frame reads as
0.5 m/s, but over a second nets out to almost nothing. Each state change then needs the
speed to cross an *enter* threshold going up and an *exit* threshold going down
(hysteresis), and a state held for less than ``min_dwell_s`` seconds is absorbed into the
one before it, so the derived action does not flicker.

Everything works on the log's rows, vectorised (every agent's rows one after the other:
:class:`Series`); the only loops are over the two threshold pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from replay.errors import OptionError
from replay.simlog.tracks import Tracks

#: Codes of the derived vocabulary.
DERIVED_VOCABULARY = ("idle", "walk", "run")
IDLE, WALK, RUN = 0, 1, 2


@dataclass(frozen=True)
class SpeedThresholds:
    """When a moving agent counts as walking or running (m/s, seconds): the one
    definition of idle / walk / run, also for colouring agents by action.

    Defaults: free walking is about 1.3 m/s and jogging starts near 2.5 m/s; an agent
    shuffling forward in a queue at 0.1 m/s is idle for the purpose of picking a motion.
    """

    window_s: float = 1.0
    walk_enter_m_s: float = 0.3
    walk_exit_m_s: float = 0.15
    run_enter_m_s: float = 2.5
    run_exit_m_s: float = 2.0
    min_dwell_s: float = 0.5

    def __post_init__(self):
        def fail(key: str, detail: str):
            raise OptionError("SpeedThresholds", key, detail)

        for f in fields(self):
            value = getattr(self, f.name)
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not (number and np.isfinite(value) and value >= 0):
                fail(f.name, f"expected a number >= 0, got {value!r}")
        if self.window_s <= 0:
            fail("window_s", f"expected seconds > 0, got {self.window_s!r}")
        for kind in ("walk", "run"):
            enter, exit_ = getattr(self, f"{kind}_enter_m_s"), getattr(self, f"{kind}_exit_m_s")
            if exit_ > enter:
                fail(
                    f"{kind}_exit_m_s",
                    f"expected at most {kind}_enter_m_s ({enter}), got {exit_!r}",
                )
        if not self.walk_enter_m_s < self.run_exit_m_s:
            fail(
                "run_exit_m_s",
                f"expected more than walk_enter_m_s ({self.walk_enter_m_s}), "
                f"got {self.run_exit_m_s!r}",
            )

    @classmethod
    def from_dict(cls, values: dict) -> SpeedThresholds:
        """Thresholds from a mapping such as a scene file's table; unknown keys are errors."""
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise OptionError(
                "SpeedThresholds", unknown[0], f"unknown key; known: {', '.join(known)}"
            )
        return cls(**values)


@dataclass(frozen=True, eq=False)
class Series:
    """Every agent's rows one after the other, each agent in time order (agent-major).

    ``order`` (M,) are row indices into the log's (tick-major) rows; ``tick`` (M,) their
    tick indices; ``first`` / ``last`` (M,) the position in the series of the first and
    last row of the *stretch* each row belongs to: the run of consecutive ticks at which
    the agent is recorded without a gap.
    """

    order: np.ndarray
    tick: np.ndarray
    first: np.ndarray
    last: np.ndarray

    @classmethod
    def of(cls, tracks: Tracks) -> Series:
        order = tracks.by_agent
        tick = tracks.rows.tick[order]
        agent = tracks.rows.agent[order]
        m = tick.shape[0]
        starts = np.ones(m, dtype=bool)
        starts[1:] = (agent[1:] != agent[:-1]) | (tick[1:] != tick[:-1] + 1)
        idx = np.arange(m)
        first = np.maximum.accumulate(np.where(starts, idx, 0))
        ends = np.r_[starts[1:], True]
        last = np.minimum.accumulate(np.where(ends, idx, m - 1)[::-1])[::-1]
        return cls(order, tick, first, last)

    @property
    def starts(self) -> np.ndarray:
        """(M,) bool: the row opens a stretch."""
        return self.first == np.arange(self.first.shape[0])


def window_speed(
    tracks: Tracks, *, window_s: float = 1.0, series: Series | None = None
) -> np.ndarray:
    """Speed over a centred window, ``|p(t + w/2) - p(t - w/2)| / w``, for every row.

    The window shrinks at the ends of each stretch (it never reaches across a gap); a
    row alone in its stretch has speed 0.

    Parameters
    ----------
    tracks : Tracks
    window_s : float, keyword-only
        Seconds.
    series : Series, optional
        ``Series.of(tracks)``, when the caller has it already.

    Returns
    -------
    ndarray of float64, shape (N,)
        m/s, in the order of ``tracks.rows``.
    """
    se = Series.of(tracks) if series is None else series
    speed = np.empty(tracks.n_rows)
    speed[se.order] = _series_speed(tracks, se, window_s)
    return speed


def _series_speed(tracks: Tracks, se: Series, window_s: float) -> np.ndarray:
    times = tracks.times
    t = times[se.tick]
    # At least one tick either side: a window shorter than the tick degrades to a
    # central difference instead of a zero span. Within a stretch ticks are consecutive,
    # so a tick offset is a row offset.
    lo_tick = np.minimum(np.searchsorted(times, t - window_s / 2, side="left"), se.tick - 1)
    hi_tick = np.maximum(np.searchsorted(times, t + window_s / 2, side="right") - 1, se.tick + 1)
    idx = np.arange(se.tick.shape[0])
    lo = np.clip(idx + (lo_tick - se.tick), se.first, se.last)
    hi = np.clip(idx + (hi_tick - se.tick), se.first, se.last)
    xy = tracks.rows.xy[se.order]
    disp = np.linalg.norm(xy[hi] - xy[lo], axis=-1)
    span = times[se.tick[hi]] - times[se.tick[lo]]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(span > 0, disp / np.where(span > 0, span, 1.0), 0.0)


def schmitt(signal: np.ndarray, enter: float, exit_: float, starts: np.ndarray) -> np.ndarray:
    """Two-level hysteresis along a series: on at ``signal >= enter``, off below ``exit_``.

    Between the thresholds the previous state holds. At the first row of each stretch,
    undecided, the state is whichever threshold the signal is nearer.

    Parameters
    ----------
    signal : ndarray, shape (M,)
        In series order (:class:`Series`).
    enter, exit_ : float
    starts : ndarray of bool, shape (M,)
        Rows that open a stretch (``Series.starts``).

    Returns
    -------
    ndarray of bool, shape (M,)
    """
    mark = np.where(signal >= enter, 1, np.where(signal < exit_, 0, -1)).astype(np.int8)
    mark = np.where(starts & (mark < 0), signal >= (enter + exit_) / 2, mark).astype(np.int8)
    # Carry the last decided row forward; a stretch start is always decided, so the
    # carried value never leaks across a gap from the previous stretch or agent.
    idx = np.arange(signal.shape[0])
    last = np.maximum.accumulate(np.where(mark >= 0, idx, 0))
    return mark[last] == 1


def absorb_short(
    states: np.ndarray,
    seconds: np.ndarray,
    starts: np.ndarray,
    *,
    min_dwell_s: float,
    tick_seconds: float = 0.0,
) -> np.ndarray:
    """Replace every run of one state shorter than ``min_dwell_s`` by the run before it.

    The first run of each stretch is kept whatever its length (there is nothing before
    it to extend).

    Parameters
    ----------
    states : ndarray of int, shape (M,)
        In series order.
    seconds : ndarray, shape (M,)
        Time of each row.
    starts : ndarray of bool, shape (M,)
        Rows that open a stretch.
    min_dwell_s : float, keyword-only
    tick_seconds : float, keyword-only
        Added to a run's span (a run of one row lasts one tick).

    Returns
    -------
    ndarray of int, shape (M,)
    """
    s = np.asarray(states)
    if s.size == 0 or min_dwell_s <= 0:
        return s.copy()
    change = np.r_[True, s[1:] != s[:-1]] | starts
    run_id = np.cumsum(change) - 1
    first = np.flatnonzero(change)
    last = np.r_[first[1:], s.size] - 1
    duration = seconds[last] - seconds[first] + tick_seconds
    keep = (duration >= min_dwell_s) | starts[first]
    src = np.maximum.accumulate(np.where(keep, np.arange(first.size), 0))
    return s[first[src]][run_id]


def derive_actions(tracks: Tracks, *, thresholds: SpeedThresholds | None = None) -> np.ndarray:
    """Action codes into :data:`DERIVED_VOCABULARY` from speed, with hysteresis.

    Parameters
    ----------
    tracks : Tracks
    thresholds : SpeedThresholds, keyword-only

    Returns
    -------
    ndarray of int16, shape (N,)
        0 idle, 1 walk, 2 run, per row of ``tracks.rows``.
    """
    th = thresholds or SpeedThresholds()
    se = Series.of(tracks)
    speed = _series_speed(tracks, se, th.window_s)
    starts = se.starts
    moving = schmitt(speed, th.walk_enter_m_s, th.walk_exit_m_s, starts)
    fast = schmitt(speed, th.run_enter_m_s, th.run_exit_m_s, starts)
    states = np.where(moving, np.where(fast, RUN, WALK), IDLE).astype(np.int16)
    dt = float(np.median(np.diff(tracks.times))) if tracks.n_ticks > 1 else 0.0
    states = absorb_short(
        states, tracks.times[se.tick], starts, min_dwell_s=th.min_dwell_s, tick_seconds=dt
    )
    codes = np.empty(tracks.n_rows, dtype=np.int16)
    codes[se.order] = states
    return codes
