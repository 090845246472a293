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

from replay.errors import LogError, place
from replay.simlog.tracks import Tracks

#: Faster than any person runs (sprinters peak near 12 m/s, evacuees far below); a jump
#: faster than this between two ticks is almost always a logging or id-reuse bug.
DEFAULT_MAX_SPEED = 10.0

# Listing every offender would drown the terminal for a broken log of 1,000 agents.
_MAX_LISTED = 5


class LogWarning(UserWarning):
    """A log was read, but something in it looks wrong (teleports, truncation)."""


# No building is 10,000 km across: larger coordinates are a units or parsing error.
MAX_COORDINATE = 1e7


def check_structure(tracks: Tracks) -> None:
    """Raise ``LogError`` if the arrays of ``tracks`` disagree in shape or order.

    Guards the boundary between readers and the later stages, so a reader bug shows up
    as a message naming the file instead of an index error three stages later.
    """
    name = place(tracks.source or None)
    n_ticks, n_agents = tracks.n_ticks, tracks.n_agents
    expected = {
        "positions": (n_ticks, n_agents, 2),
        "valid": (n_ticks, n_agents),
        "actions": (n_ticks, n_agents),
    }
    if tracks.levels is not None:
        expected["levels"] = (n_ticks, n_agents)
    for attr, shape in expected.items():
        found = np.shape(getattr(tracks, attr))
        if found != shape:
            raise LogError(f"{name}: {attr} has shape {found}, expected {shape}")
    if not np.isfinite(tracks.positions[tracks.valid]).all():
        raise LogError(f"{name}: some valid agent-ticks have no finite position")
    far = np.abs(np.where(tracks.valid[..., None], tracks.positions, 0.0)) > MAX_COORDINATE
    if far.any():
        t, a, _ = np.argwhere(far)[0]
        raise LogError(
            f"{name}: agent {tracks.agent_ids[a]} at tick {t} is at "
            f"{tracks.positions[t, a].tolist()} m; expected coordinates within "
            f"+-{MAX_COORDINATE:g} m (wrong units?)"
        )
    if n_ticks > 1 and not np.all(np.diff(tracks.times) > 0):
        bad = int(np.argmin(np.diff(tracks.times) > 0)) + 1
        raise LogError(
            f"{name}: times must increase; tick {bad} is at "
            f"{tracks.times[bad]:g} s after {tracks.times[bad - 1]:g} s"
        )
    codes = tracks.actions[tracks.valid]
    if codes.size and (codes.max() >= len(tracks.vocabulary) or codes.min() < -1):
        raise LogError(
            f"{name}: action codes run to {int(codes.max())} but the "
            f"vocabulary has {len(tracks.vocabulary)} words"
        )


def find_teleports(tracks: Tracks, *, max_speed: float = DEFAULT_MAX_SPEED) -> np.ndarray:
    """Ticks at which an agent moved faster than ``max_speed`` since its previous tick.

    Only consecutive ticks at which the agent is valid are compared: an agent that
    leaves and comes back elsewhere (a gap in ``valid``) has not teleported.

    Parameters
    ----------
    tracks : Tracks
    max_speed : float, keyword-only
        Metres per second.

    Returns
    -------
    ndarray of int, shape (K, 2)
        ``(tick index, agent index)`` of each arrival after a jump, tick-major order.
    """
    if tracks.n_ticks < 2:
        return np.zeros((0, 2), dtype=np.intp)
    step = np.linalg.norm(np.diff(tracks.positions, axis=0), axis=-1)  # (T-1, A)
    dt = np.diff(tracks.times)[:, None]
    both = tracks.valid[1:] & tracks.valid[:-1]
    with np.errstate(invalid="ignore"):
        fast = both & (step > max_speed * dt)
    ticks, agents = np.nonzero(fast)
    return np.stack([ticks + 1, agents], axis=-1)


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
    for tick, agent in jumps[:_MAX_LISTED]:
        dist = np.linalg.norm(tracks.positions[tick, agent] - tracks.positions[tick - 1, agent])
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
