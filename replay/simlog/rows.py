"""Long-form log rows (one per tick and agent) to ``Tracks``.

Every reader parses its file into flat arrays of N rows -- tick, agent id, plane
position, optionally an action code and a level -- and hands them to
:func:`tracks_from_rows`, which numbers ticks and agents with one table lookup (or sort)
per axis and orders the rows by tick, then agent (no Python loop over rows, agents or
ticks; memory follows the rows, never ticks x agents). Text readers get those rows from
:func:`replay.simlog.table.read_table` (numpy's C ``loadtxt`` plus a byte scan for line
numbers).

Conventions
-----------
- ``T`` covers the distinct ticks present in the rows, in increasing order. A tick at
  which no agent is recorded does not appear (simulators that write every n-th frame
  give evenly spaced times anyway); ``times`` says when each tick happened, so nothing
  downstream has to assume an even step.
- ``A`` covers the distinct agent ids, in increasing order.
- With ``tick_seconds`` the time of tick ``k`` is ``k * tick_seconds`` (the simulator's
  own clock: frame 0 is t = 0). With ``times`` each row carries its time in seconds and
  all rows of one tick must agree.
- Where an agent is not valid its position is NaN, its action -1 and its level -1.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import LogError, place
from replay.simlog.tracks import Geometry, Rows, Tracks

# Rows of one tick may carry times that differ by float noise (text round-off).
_TIME_TOLERANCE = 1e-6
# Integers a float64 holds exactly (ticks and ids read as floats, e.g. from SQLite).
_EXACT = 2.0**53


def _where(source: str, rows: np.ndarray | None, i: int) -> str:
    """``'file.txt:14'`` for row ``i`` (its record/line number when known)."""
    if rows is None:
        return f"{place(source or None)}: row {i + 1}"
    return place(source or None, int(rows[i]))


def _as_column(name: str, values, n: int, source: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.shape != (n,):
        raise LogError(
            f"{place(source or None)}: {name} has shape {arr.shape}, expected ({n},) like the ticks"
        )
    return arr


def _agent_column(agent_ids, n: int, source: str, rows) -> np.ndarray:
    ids = _as_column("agent ids", agent_ids, n, source)
    if ids.dtype.kind in "iu":
        return ids.astype(np.int64, copy=False)
    if ids.dtype.kind == "f":
        bad = ~np.isfinite(ids) | (ids != np.round(ids)) | (np.abs(ids) >= _EXACT)
        if bad.any():
            i = int(np.argmax(bad))
            raise LogError(
                f"{_where(source, rows, i)}: expected an integer agent id, got {ids[i].item()!r}"
            )
        return ids.astype(np.int64)
    return ids  # words as ids (e.g. a native log naming agents); kept as given


def _tick_column(ticks, source: str, rows) -> np.ndarray:
    arr = np.asarray(ticks)
    if arr.ndim != 1:
        raise LogError(f"{place(source or None)}: ticks have shape {arr.shape}, expected (N,)")
    if arr.dtype.kind == "f":
        bad = ~np.isfinite(arr) | (arr != np.round(arr))
        # Above 2**53 a float no longer holds every integer: the tick would be a guess.
        big = ~bad & (np.abs(arr) >= _EXACT)
        if bad.any() or big.any():
            i = int(np.argmax(bad | big))
            limit = " below 2**53 (exact as a float)" if big[i] else ""
            raise LogError(
                f"{_where(source, rows, i)}: expected an integer tick{limit}, got {arr[i].item()!r}"
            )
    elif arr.dtype.kind not in "iu":
        raise LogError(f"{place(source or None)}: ticks must be integers, got dtype {arr.dtype}")
    return arr.astype(np.int64, copy=False)


def _tick_major(ti, ai, n_agents, tick_values, agent_values, source, rows) -> np.ndarray:
    """Row order sorted by (tick, agent), after checking no (tick, agent) pair repeats.

    Works on the rows alone (a sort, or nothing when the file is already in that order),
    never on a ticks x agents table: memory follows the rows a file holds.
    """
    key = ti * n_agents + ai
    if key.size < 2 or np.all(key[1:] > key[:-1]):
        return np.arange(key.size)
    order = np.argsort(key, kind="stable")
    same = np.flatnonzero(key[order][1:] == key[order][:-1])
    if same.size:
        pairs = np.stack([order[same], order[same + 1]], axis=-1)
        first, second = pairs[np.argmin(pairs.max(axis=1))]  # the repeat met first in the file
        first, second = min(first, second), max(first, second)
        also = f"line {int(rows[first])}" if rows is not None else f"row {first + 1}"
        raise LogError(
            f"{_where(source, rows, second)}: agent {agent_values[ai[second]]} appears twice at "
            f"tick {tick_values[ti[second]]} (also at {also}); expected one row per tick and agent"
        )
    return order


def _tick_times(ti, n_ticks, tick_values, tick_seconds, times, source, rows) -> np.ndarray:
    if times is None:
        if tick_seconds is None:
            raise LogError(
                f"{place(source or None)}: no time step: give tick_seconds (or per-row times)"
            )
        step = float(tick_seconds)
        if not np.isfinite(step) or step <= 0:
            raise LogError(
                f"{place(source or None)}: tick duration must be a positive number "
                f"of seconds, got {tick_seconds!r}"
            )
        return tick_values.astype(np.float64) * step
    t = _as_column("times", times, ti.shape[0], source).astype(np.float64)
    if not np.isfinite(t).all():
        i = int(np.argmax(~np.isfinite(t)))
        raise LogError(f"{_where(source, rows, i)}: expected a finite time, got {t[i].item()!r}")
    # The first row of each tick sets its time (fancy assignment order is unspecified).
    _, first = np.unique(ti, return_index=True)
    per_tick = t[first]
    off = np.abs(t - per_tick[ti]) > _TIME_TOLERANCE * np.maximum(1.0, np.abs(t))
    if off.any():
        i = int(np.argmax(off))
        raise LogError(
            f"{_where(source, rows, i)}: time {t[i]} s differs from other rows of "
            f"tick {tick_values[ti[i]]} ({per_tick[ti[i]]} s)"
        )
    back = np.diff(per_tick) <= 0
    if back.any():
        k = int(np.argmax(back)) + 1
        i = int(np.argmax(ti == k))
        raise LogError(
            f"{_where(source, rows, i)}: tick {tick_values[k]} has time "
            f"{per_tick[k]} s, expected later than tick {tick_values[k - 1]} "
            f"({per_tick[k - 1]} s)"
        )
    return per_tick


def _position_column(xy, n: int, source: str, rows) -> np.ndarray:
    pos = np.asarray(xy, dtype=np.float64)
    if pos.shape != (n, 2):
        raise LogError(
            f"{place(source or None)}: positions have shape {pos.shape}, expected ({n}, 2)"
        )
    finite = np.isfinite(pos).all(axis=1)
    if not finite.all():
        i = int(np.argmax(~finite))
        raise LogError(
            f"{_where(source, rows, i)}: expected a finite position in metres, "
            f"got ({pos[i, 0]}, {pos[i, 1]})"
        )
    return pos


def _action_codes(actions, n: int, vocabulary, source, rows) -> np.ndarray:
    if actions is None:
        return np.full(n, -1, dtype=np.int16)
    codes = _as_column("actions", actions, n, source)
    bad = (codes < 0) | (codes >= len(vocabulary))
    if bad.any():
        i = int(np.argmax(bad))
        raise LogError(
            f"{_where(source, rows, i)}: action code {codes[i]} is outside the "
            f"vocabulary of {len(vocabulary)} words"
        )
    return codes.astype(np.int16)


def _distinct(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct values and each row's index into them (``np.unique`` semantics).

    Frame numbers and agent ids are usually dense small integers: a table lookup over
    their range is O(N), where ``np.unique`` sorts.
    """
    if values.dtype.kind in "iu" and values.size:
        low, high = int(values.min()), int(values.max())
        if high - low <= 4 * values.size + 1024:
            present = np.bincount(values - low, minlength=high - low + 1) > 0
            index = np.cumsum(present) - 1
            return np.flatnonzero(present) + low, index[values - low]
    return np.unique(values, return_inverse=True)


def tracks_from_rows(
    ticks: ArrayLike,
    agent_ids: ArrayLike,
    xy: ArrayLike,
    *,
    tick_seconds: float | None = None,
    times: ArrayLike | None = None,
    actions: ArrayLike | None = None,
    vocabulary: tuple[str, ...] = (),
    levels: ArrayLike | None = None,
    geometry: Geometry | None = None,
    source: str = "",
    format: str = "",
    rows: ArrayLike | None = None,
) -> Tracks:
    """Build ``Tracks`` from long-form rows, one per (tick, agent).

    Parameters
    ----------
    ticks : array_like of int, shape (N,)
        Frame/tick numbers (any order, gaps allowed).
    agent_ids : array_like, shape (N,)
        Agent ids (integers; words are kept as given).
    xy : array_like of float, shape (N, 2)
        Plane positions in metres.
    tick_seconds : float, optional
        Seconds per tick; tick ``k`` is at ``k * tick_seconds``.
    times : array_like of float, shape (N,), optional
        Seconds per row, instead of ``tick_seconds``; rows of one tick must agree and
        times must increase with the tick.
    actions : array_like of int, shape (N,), optional
        Codes into ``vocabulary``. Without them the actions are all -1 and the
        vocabulary is ``()`` (``read_log`` derives them from speed).
    vocabulary : tuple of str
    levels : array_like of int, shape (N,), optional
        Floor index per row.
    geometry, source, format
        Passed through to ``Tracks``; ``source`` names the file in messages.
    rows : array_like of int, shape (N,), optional
        Line or record number of each row, for messages ('file.txt:14').

    Returns
    -------
    Tracks
        ``T`` = distinct ticks present, ``A`` = distinct agents, both sorted.

    Raises
    ------
    LogError
        Shapes disagree, a value is not finite or not an integer where one is needed,
        an action code is outside the vocabulary, or a (tick, agent) pair repeats.
    """
    rows = None if rows is None else np.asarray(rows)
    tick_col = _tick_column(ticks, source, rows)
    n = tick_col.shape[0]
    if rows is not None and rows.shape != (n,):
        raise LogError(f"{place(source or None)}: rows has shape {rows.shape}, expected ({n},)")
    if n == 0:
        raise LogError(
            f"{place(source or None)}: no trajectory rows; expected at least one "
            "(tick, agent, x, y) record"
        )
    ids = _agent_column(agent_ids, n, source, rows)
    pos = _position_column(xy, n, source, rows)
    tick_values, ti = _distinct(tick_col)
    agent_values, ai = _distinct(ids)
    order = _tick_major(ti, ai, agent_values.shape[0], tick_values, agent_values, source, rows)
    tick_times = _tick_times(
        ti, tick_values.shape[0], tick_values, tick_seconds, times, source, rows
    )
    vocabulary = tuple(vocabulary)
    codes = _action_codes(actions, n, vocabulary, source, rows)
    level = None
    if levels is not None:
        level = _as_column("levels", levels, n, source).astype(np.int64)[order]
    table = Rows(
        ti[order].astype(np.int32), ai[order].astype(np.int32), pos[order], codes[order], level
    )
    return Tracks(
        agent_values,
        tick_times,
        table,
        vocabulary,
        geometry=geometry,
        source=str(source),
        format=format,
        metadata={"ticks": tick_values},
    )


def require_unique_rows(
    ticks: ArrayLike, agent_ids: ArrayLike, *, source: str = "", rows: ArrayLike | None = None
) -> None:
    """Raise ``LogError`` naming both rows of the first repeated (tick, agent) pair.

    ``tracks_from_rows`` checks this itself; a reader that joins several files calls it
    per file first, so the message names the right file and line.
    """
    rows = None if rows is None else np.asarray(rows)
    tick_values, ti = _distinct(_tick_column(ticks, source, rows))
    agent_values, ai = _distinct(_agent_column(agent_ids, len(ti), source, rows))
    _tick_major(ti, ai, agent_values.size, tick_values, agent_values, source, rows)


def require_increasing_ticks(
    ticks: ArrayLike,
    *,
    source: str = "",
    rows: ArrayLike | None = None,
    what: str = "tick",
    agents: ArrayLike | None = None,
) -> None:
    """Raise ``LogError`` at the first row whose tick is smaller than the one before it.

    For formats written tick by tick (jpscore, the native log), where a tick going
    backwards means a broken or concatenated file rather than another sort order. With
    ``agents`` (N,) the order is checked per agent instead (rows of one agent in file
    order), for layouts that may be sorted by agent, then tick (PeTrack exports).
    """
    t = np.asarray(ticks)
    order = np.arange(t.size) if agents is None else np.argsort(agents, kind="stable")
    ts = t[order]
    back = ts[1:] < ts[:-1]
    if agents is not None:
        a = np.asarray(agents)[order]
        back &= a[1:] == a[:-1]
    if back.any():
        k = int(np.argmax(back)) + 1
        i, j = int(order[k]), int(order[k - 1])
        rows = None if rows is None else np.asarray(rows)
        who = "" if agents is None else f" for agent {np.asarray(agents)[i]:g}"
        raise LogError(
            f"{_where(source, rows, i)}: {what} {t[i]:g} comes after {what} "
            f"{t[j]:g}{who}; expected {what}s in increasing order"
        )
