"""Derive ``idle`` / ``walk`` / ``run`` from movement when a log records no actions.

Continuous simulators (JuPedSim, jpscore, Vadere) log positions only. Speed is measured
as the displacement over a centred time window (``window`` seconds), not frame to frame:
queueing agents in JuPedSim wobble 1-5 cm a frame, which frame to frame reads as
0.5 m/s, but over a second nets out to almost nothing. Each state change then needs the
speed to cross an *enter* threshold going up and an *exit* threshold going down
(hysteresis), and a state held for less than ``min_dwell`` seconds is absorbed into the
one before it, so the derived action does not flicker.

Everything is vectorised over ticks and agents; the only loops are over the two
threshold pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from replay.errors import LogError

#: Codes of the derived vocabulary.
DERIVED_VOCABULARY = ("idle", "walk", "run")
IDLE, WALK, RUN = 0, 1, 2


@dataclass(frozen=True)
class SpeedThresholds:
    """When a moving agent counts as walking or running (metres per second, seconds).

    Defaults: free walking is about 1.3 m/s and jogging starts near 2.5 m/s; an agent
    shuffling forward in a queue at 0.1 m/s is idle for the purpose of picking a motion.
    """

    window: float = 1.0
    walk_enter: float = 0.3
    walk_exit: float = 0.15
    run_enter: float = 2.5
    run_exit: float = 2.0
    min_dwell: float = 0.5

    def __post_init__(self):
        values = {
            k: getattr(self, k)
            for k in ("window", "walk_enter", "walk_exit", "run_enter", "run_exit", "min_dwell")
        }
        for key, value in values.items():
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise LogError(f"speed threshold {key} must be a number >= 0, got {value!r}")
        if self.window <= 0:
            raise LogError(f"speed threshold window must be > 0 seconds, got {self.window!r}")
        if not (self.walk_exit <= self.walk_enter and self.run_exit <= self.run_enter):
            raise LogError(
                "speed thresholds: each exit must not exceed its enter "
                f"(walk {self.walk_exit} <= {self.walk_enter}, "
                f"run {self.run_exit} <= {self.run_enter})"
            )
        if not self.walk_enter < self.run_exit:
            raise LogError(
                f"speed thresholds: walk_enter ({self.walk_enter}) must be below "
                f"run_exit ({self.run_exit})"
            )

    @classmethod
    def from_dict(cls, values: dict) -> SpeedThresholds:
        """Thresholds from a mapping such as a scene file's table; unknown keys are errors."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise LogError(
                f"unknown speed threshold(s) {', '.join(unknown)}; known: "
                f"{', '.join(sorted(known))}"
            )
        return cls(**values)


def _segment_bounds(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last tick of the contiguous valid stretch holding each (t, a).

    Returns two int arrays of shape (T, A); meaningless where ``valid`` is False.
    """
    n_ticks = valid.shape[0]
    t = np.arange(n_ticks)[:, None]
    prev = np.vstack([np.zeros_like(valid[:1]), valid[:-1]])
    nxt = np.vstack([valid[1:], np.zeros_like(valid[:1])])
    start = np.maximum.accumulate(np.where(valid & ~prev, t, 0), axis=0)
    end_rev = np.where(valid & ~nxt, t, n_ticks - 1)[::-1]
    end = np.minimum.accumulate(end_rev, axis=0)[::-1]
    return start, end


def window_speed(times, positions, valid, *, window: float = 1.0) -> np.ndarray:
    """Speed over a centred window: ``|p(t + w/2) - p(t - w/2)| / w``, per tick and agent.

    The window shrinks at the ends of each agent's valid stretch (it never reaches across
    a gap). Where an agent is valid for a single tick its speed is 0.

    Parameters
    ----------
    times : array_like, shape (T,)
        Seconds, increasing.
    positions : array_like, shape (T, A, 2)
        Metres.
    valid : array_like of bool, shape (T, A)
    window : float, keyword-only
        Seconds.

    Returns
    -------
    ndarray of float64, shape (T, A)
        m/s; 0 where not valid.
    """
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    valid = np.asarray(valid, dtype=bool)
    n_ticks = times.shape[0]
    idx = np.arange(n_ticks)
    # At least one tick either side: a window shorter than the tick degrades to a
    # central difference instead of a zero span.
    lo = np.minimum(np.searchsorted(times, times - window / 2, side="left"), idx - 1)
    hi = np.maximum(np.searchsorted(times, times + window / 2, side="right") - 1, idx + 1)
    lo, hi = np.clip(lo, 0, n_ticks - 1), np.clip(hi, 0, n_ticks - 1)
    start, end = _segment_bounds(valid)
    lo = np.maximum(lo[:, None], start)
    hi = np.minimum(hi[:, None], end)
    lo = np.where(valid, lo, 0)
    hi = np.where(valid, hi, 0)
    agents = np.arange(valid.shape[1])[None, :]
    disp = np.linalg.norm(positions[hi, agents] - positions[lo, agents], axis=-1)
    span = times[hi] - times[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(valid & (span > 0), disp / np.where(span > 0, span, 1.0), 0.0)
    return np.nan_to_num(speed, nan=0.0)


def schmitt(signal, enter: float, exit_: float, valid, start) -> np.ndarray:
    """Two-level hysteresis along axis 0: on at ``signal >= enter``, off below ``exit_``.

    Between the thresholds the previous state holds. At the first tick of each valid
    stretch, undecided, the state is whichever threshold the signal is nearer.

    Parameters
    ----------
    signal : ndarray, shape (T, A)
    enter, exit_ : float
    valid : ndarray of bool, shape (T, A)
    start : ndarray of int, shape (T, A)
        First tick of each (t, a)'s valid stretch (from ``_segment_bounds``).

    Returns
    -------
    ndarray of bool, shape (T, A)
    """
    mark = np.where(signal >= enter, 1, np.where(signal < exit_, 0, -1)).astype(np.int8)
    t = np.arange(signal.shape[0])[:, None]
    first = valid & (start == t)
    mark = np.where(first & (mark < 0), (signal >= (enter + exit_) / 2), mark).astype(np.int8)
    # Carry the last decided tick forward; a stretch start is always decided, so the
    # carried value never leaks across a gap from the previous stretch.
    decided = np.where(valid & (mark >= 0), t, 0)
    last = np.maximum.accumulate(decided, axis=0)
    agents = np.arange(signal.shape[1])[None, :]
    return (mark[last, agents] == 1) & valid


def absorb_short(states, times, valid, *, min_dwell: float) -> np.ndarray:
    """Replace every run of one state shorter than ``min_dwell`` s by the run before it.

    The first run of each valid stretch is kept whatever its length (there is nothing
    before it to extend). Works on the agent-major flattening, so runs never span agents.

    Parameters
    ----------
    states : ndarray of int, shape (T, A)
    times : ndarray, shape (T,)
    valid : ndarray of bool, shape (T, A)

    Returns
    -------
    ndarray of int, shape (T, A)
    """
    n_ticks, n_agents = states.shape
    if n_ticks == 0 or n_agents == 0 or min_dwell <= 0:
        return states.copy()
    s = states.T.ravel()
    v = valid.T.ravel()
    t = np.tile(np.arange(n_ticks), n_agents)
    seg_start = v & ~np.concatenate([[False], v[:-1]]) | (v & (t == 0))
    change = np.concatenate([[True], s[1:] != s[:-1]]) | seg_start | (t == 0)
    run_id = np.cumsum(change) - 1
    first = np.flatnonzero(change)
    last = np.concatenate([first[1:], [s.size]]) - 1
    dt = float(np.median(np.diff(times))) if n_ticks > 1 else 0.0
    duration = times[t[last]] - times[t[first]] + dt
    keep = (duration >= min_dwell) | seg_start[first] | ~v[first]
    src = np.maximum.accumulate(np.where(keep, np.arange(first.size), 0))
    out = s[first[src]][run_id]
    return out.reshape(n_agents, n_ticks).T.copy()


def derive_actions(
    times, positions, valid, *, thresholds: SpeedThresholds | None = None
) -> np.ndarray:
    """Action codes into :data:`DERIVED_VOCABULARY` from speed, with hysteresis.

    Parameters
    ----------
    times : array_like, shape (T,)
    positions : array_like, shape (T, A, 2)
    valid : array_like of bool, shape (T, A)
    thresholds : SpeedThresholds, keyword-only

    Returns
    -------
    ndarray of int16, shape (T, A)
        0 idle, 1 walk, 2 run; -1 where not valid.
    """
    th = thresholds or SpeedThresholds()
    valid = np.asarray(valid, dtype=bool)
    times = np.asarray(times, dtype=float)
    speed = window_speed(times, positions, valid, window=th.window)
    start, _ = _segment_bounds(valid)
    moving = schmitt(speed, th.walk_enter, th.walk_exit, valid, start)
    fast = schmitt(speed, th.run_enter, th.run_exit, valid, start)
    states = np.where(moving, np.where(fast, RUN, WALK), IDLE).astype(np.int16)
    states = absorb_short(states, times, valid, min_dwell=th.min_dwell)
    return np.where(valid, states, -1).astype(np.int16)
