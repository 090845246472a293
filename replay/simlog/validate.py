"""Plausibility checks applied to every log, whatever its format.

Readers raise :class:`~replay.errors.LogError` for logs they cannot read at all. What is
readable but suspicious (an agent jumping farther than a person can move, a file cut off
mid-line) is reported as a :class:`LogWarning` so the replay still runs and the user
still hears about it.

Units: metres and seconds.
"""

from __future__ import annotations

import warnings

import numpy as np

from replay import limits
from replay.errors import LimitError, LogError, place
from replay.simlog.tracks import Tracks

#: Faster than any person runs (sprinters peak near 12 m/s, evacuees far below); a jump
#: faster than this between two ticks is almost always a logging or id-reuse bug.
DEFAULT_MAX_SPEED = 10.0

# Listing every offender would drown the terminal for a broken log of 1,000 agents.
_MAX_LISTED = 5


class LogWarning(UserWarning):
    """A log was read, but something in it looks wrong (teleports, truncation)."""


def check_structure(tracks: Tracks) -> None:
    """Raise ``LogError`` if the rows of ``tracks`` disagree in shape or order.

    Guards the boundary between readers and the later stages, so a reader bug shows up
    as a message naming the file instead of an index error three stages later.
    """
    name = place(tracks.source or None)
    rows, n = tracks.rows, tracks.n_rows
    expected = {"tick": (n,), "agent": (n,), "xy": (n, 2), "action": (n,)}
    if rows.level is not None:
        expected["level"] = (n,)
    for attr, shape in expected.items():
        found = np.shape(getattr(rows, attr))
        if found != shape:
            raise LogError(f"{name}: rows.{attr} has shape {found}, expected {shape}")
    if n and not (
        0 <= rows.tick.min()
        and rows.tick.max() < tracks.n_ticks
        and 0 <= rows.agent.min()
        and rows.agent.max() < tracks.n_agents
    ):
        raise LogError(f"{name}: row tick or agent indices outside the log's ticks and agents")
    key = rows.tick.astype(np.int64) * max(tracks.n_agents, 1) + rows.agent
    if n > 1 and not np.all(key[1:] > key[:-1]):
        raise LogError(f"{name}: rows must be sorted by tick, then agent, one per pair")
    if not np.isfinite(rows.xy).all():
        raise LogError(f"{name}: some rows have no finite position")
    # No building is 10,000 km across (the default extent limit): larger coordinates are
    # a units or parsing error.
    reach = limits.value("extent")
    far = np.abs(rows.xy) > reach
    if far.any():
        i = int(np.argmax(far.any(axis=1)))
        raise LimitError(
            f"{name}: agent {tracks.agent_ids[rows.agent[i]]} at tick {rows.tick[i]} is at "
            f"{rows.xy[i].tolist()} m; expected coordinates within "
            f"+-{limits.count(reach)} m (wrong units? raise it with --limit extent=N)"
        )
    if tracks.n_ticks > 1 and not np.all(np.diff(tracks.times) > 0):
        bad = int(np.argmin(np.diff(tracks.times) > 0)) + 1
        raise LogError(
            f"{name}: times must increase; tick {bad} is at "
            f"{tracks.times[bad]:g} s after {tracks.times[bad - 1]:g} s"
        )
    codes = rows.action
    if codes.size and (codes.max() >= len(tracks.vocabulary) or codes.min() < -1):
        raise LogError(
            f"{name}: action codes run to {int(codes.max())} but the "
            f"vocabulary has {len(tracks.vocabulary)} words"
        )


def find_teleports(tracks: Tracks, *, max_speed: float = DEFAULT_MAX_SPEED) -> np.ndarray:
    """Rows at which an agent moved faster than ``max_speed`` since its previous tick.

    Only consecutive ticks at which the agent is recorded are compared: an agent that
    leaves and comes back elsewhere (a gap) has not teleported.

    Parameters
    ----------
    tracks : Tracks
    max_speed : float, keyword-only
        Metres per second.

    Returns
    -------
    ndarray of int, shape (K, 2)
        ``(row of the arrival, row before it)`` of each jump, in tick-major order.
    """
    order = tracks.by_agent
    tick, agent = tracks.rows.tick[order], tracks.rows.agent[order]
    after = (agent[1:] == agent[:-1]) & (tick[1:] == tick[:-1] + 1)
    xy = tracks.rows.xy[order]
    step = np.linalg.norm(xy[1:] - xy[:-1], axis=-1)
    dt = tracks.times[tick[1:]] - tracks.times[tick[:-1]]
    fast = np.flatnonzero(after & (step > max_speed * dt))
    pairs = np.stack([order[fast + 1], order[fast]], axis=-1)
    return pairs[np.argsort(pairs[:, 0], kind="stable")]


def warn_teleports(tracks: Tracks, *, max_speed: float = DEFAULT_MAX_SPEED) -> int:
    """Issue one ``LogWarning`` listing agents that jump faster than ``max_speed``.

    Returns the number of jumps found (0: no warning).
    """
    if not max_speed > 0:
        raise LogError(f"max_speed must be a positive number of m/s, got {max_speed!r}")
    jumps = find_teleports(tracks, max_speed=max_speed)
    if not len(jumps):
        return 0
    # Name ticks as the log numbers them (frame numbers) when the reader kept them.
    numbers = np.asarray(tracks.metadata.get("ticks", np.arange(tracks.n_ticks)))
    if numbers.shape != tracks.times.shape:
        numbers = np.arange(tracks.n_ticks)
    listed = []
    rows = tracks.rows
    for arrival, before in jumps[:_MAX_LISTED]:
        tick, agent = rows.tick[arrival], rows.agent[arrival]
        dist = np.linalg.norm(rows.xy[arrival] - rows.xy[before])
        dt = tracks.times[tick] - tracks.times[tick - 1]
        listed.append(
            f"agent {tracks.agent_ids[agent]} at tick {numbers[tick]} "
            f"(t={tracks.times[tick]:g} s) moved {dist:.2f} m in {dt:g} s"
        )
    more = f" and {len(jumps) - _MAX_LISTED} more" if len(jumps) > _MAX_LISTED else ""
    warnings.warn(
        f"{place(tracks.source or None)}: {len(jumps)} jump(s) faster than {max_speed:g} m/s: "
        + "; ".join(listed)
        + more,
        LogWarning,
        stacklevel=3,
    )
    return len(jumps)
