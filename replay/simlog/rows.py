"""Long-form log rows (one per tick and agent) to ``Tracks``.

Every reader parses its file into flat arrays of N rows -- tick, agent id, plane
position, optionally an action code and a level -- and hands them to
:func:`tracks_from_rows`, which numbers ticks and agents with one table lookup (or sort)
per axis and orders the rows by tick, then agent (no Python loop over rows, agents or
ticks; memory follows the rows, never ticks x agents).
Text readers get those rows from :func:`read_table` (numpy's C ``loadtxt`` plus a byte
scan for line numbers).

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

import io
import warnings
from pathlib import Path

import numpy as np

from replay.errors import LogError, place
from replay.simlog.tracks import Geometry, Rows, Tracks

# Rows of one tick may carry times that differ by float noise (text round-off).
_TIME_TOLERANCE = 1e-6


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
        bad = ~np.isfinite(ids) | (ids != np.round(ids))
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
        if bad.any():
            i = int(np.argmax(bad))
            raise LogError(
                f"{_where(source, rows, i)}: expected an integer tick, got {arr[i].item()!r}"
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
    ticks,
    agent_ids,
    xy,
    *,
    tick_seconds: float | None = None,
    times=None,
    actions=None,
    vocabulary: tuple[str, ...] = (),
    levels=None,
    geometry: Geometry | None = None,
    source: str = "",
    format: str = "",
    rows=None,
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


def require_unique_rows(ticks, agent_ids, *, source: str = "", rows=None) -> None:
    """Raise ``LogError`` naming both rows of the first repeated (tick, agent) pair.

    ``tracks_from_rows`` checks this itself; a reader that joins several files calls it
    per file first, so the message names the right file and line.
    """
    rows = None if rows is None else np.asarray(rows)
    tick_values, ti = _distinct(_tick_column(ticks, source, rows))
    agent_values, ai = _distinct(_agent_column(agent_ids, len(ti), source, rows))
    _tick_major(ti, ai, agent_values.size, tick_values, agent_values, source, rows)


def require_increasing_ticks(
    ticks, *, source: str = "", rows=None, what: str = "tick", agents=None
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


# --- Numeric text tables ------------------------------------------------------------
# The text readers (jpscore, PedPy CSV, Vadere) share one parser: numpy's C loadtxt for
# the numbers, and a chunked byte scan for the line number of every data row, so an error
# can name its line without a Python loop over rows on the fast path.

_CHUNK = 1 << 24
_NOT_DATA = (ord("#"), ord("\n"), ord("\r"))


def _scan_lines(path: Path, comment: int) -> tuple[np.ndarray, int, bool]:
    """1-based numbers of lines that may hold data, the line count, and whether the
    file ends with a newline. Reads the file in chunks; memory is 8 bytes a data line."""
    found, newlines, at_start, last = [], 0, True, b"\n"
    not_data = np.array([comment, *_NOT_DATA[1:]], dtype=np.uint8)
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            buf = np.frombuffer(chunk, dtype=np.uint8)
            nl = np.flatnonzero(buf == 10)
            starts = nl + 1
            numbers = newlines + 1 + np.arange(1, nl.size + 1)
            keep = starts < buf.size  # a line starting at the chunk's end starts the next one
            starts, numbers = starts[keep], numbers[keep]
            if at_start:
                starts = np.r_[0, starts]
                numbers = np.r_[newlines + 1, numbers]
            data = ~np.isin(buf[starts], not_data)
            found.append(numbers[data])
            newlines += nl.size
            at_start = chunk.endswith(b"\n")
            last = chunk[-1:]
    lines = np.concatenate(found) if found else np.zeros(0, dtype=np.int64)
    return lines.astype(np.int64), newlines + (last != b"\n"), last == b"\n"


def _split(line: str, delimiter: str | None) -> list[str]:
    return [f.strip() for f in line.split(delimiter)] if delimiter else line.split()


def _text_lines(path: Path):
    with open(path, encoding="utf-8", errors="replace", newline=None) as f:
        yield from enumerate(f, 1)


def _find_bad_line(path: Path, usecols, names, delimiter, skip_lines, comment) -> LogError:
    """Locate the first line numpy could not parse (error path only: a Python loop)."""
    need = max(usecols) + 1
    for number, line in _text_lines(path):
        text = line.strip()
        if number <= skip_lines or not text or text.startswith(comment):
            continue
        fields = _split(text, delimiter)
        if len(fields) < need:
            return LogError(
                f"{place(path, number)}: expected at least {need} fields, "
                f"got {len(fields)} ({text[:60]!r})"
            )
        for col, name in zip(usecols, names, strict=False):
            try:
                float(fields[col].strip('"'))
            except ValueError:
                return LogError(
                    f"{place(path, number)}: expected a number for {name}, got {fields[col][:30]!r}"
                )
    return LogError(f"{place(path)}: could not read the numeric table")


def _slow_line_numbers(path: Path, skip_lines: int, comment: str) -> np.ndarray:
    """Data-line numbers for files the byte scan misjudges (indented comments, lone CR)."""
    return np.array(
        [
            n
            for n, line in _text_lines(path)
            if n > skip_lines and line.strip() and not line.strip().startswith(comment)
        ],
        dtype=np.int64,
    )


def read_table(
    path,
    *,
    usecols,
    names,
    delimiter: str | None = None,
    skip_lines: int = 0,
    comment: str = "#",
    n_fields: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Parse the numbers of a text log at numpy speed.

    Parameters
    ----------
    path : path-like
    usecols : sequence of int
        Field indices to read (0-based).
    names : sequence of str
        Name of each field in ``usecols``, for messages.
    delimiter : str, optional
        Field separator; None splits on runs of whitespace.
    skip_lines : int
        Leading lines that are not data (a CSV header line).
    comment : str
        Lines starting with it are skipped.
    n_fields : int, optional
        Fields a whole line has; a last line without a newline and with fewer fields is
        taken as cut off: it is dropped with a ``LogWarning`` naming it.

    Returns
    -------
    values : ndarray of float64, shape (N, len(usecols))
    lines : ndarray of int64, shape (N,)
        1-based line number of each row.
    """
    # Imported here so rows.py never takes part in an import cycle through validate.
    from replay.simlog.validate import LogWarning

    path = Path(path)
    usecols, names = tuple(usecols), tuple(names)
    lines, n_lines, ends_with_newline = _scan_lines(path, ord(comment))
    lines = lines[lines > skip_lines]
    source, cut = path, None
    if not ends_with_newline and lines.size and lines[-1] == n_lines:
        data = path.read_bytes()
        head, tail = data.rsplit(b"\n", 1) if b"\n" in data else (b"", data)
        got = len(_split(tail.decode("utf-8", "replace").strip(), delimiter))
        whole = n_fields or max(usecols) + 1
        if got < whole:
            # Parse only the whole lines; a copy in memory, but only for a cut-off file.
            lines = lines[:-1]
            source = io.StringIO(head.decode("utf-8", "replace") + "\n")
            cut = f"{place(path, n_lines)}: file ends mid-line (expected {whole} fields, got {got})"
    if lines.size == 0:  # or line ends the byte scan does not know (lone CR)
        lines = _slow_line_numbers(path, skip_lines, comment)
    if lines.size == 0:
        raise LogError(f"{place(path)}: no data rows; expected lines of {' '.join(names)}")
    try:
        values = np.loadtxt(
            source,
            usecols=usecols,
            delimiter=delimiter,
            comments=comment,
            skiprows=skip_lines,
            ndmin=2,
            quotechar='"',
            encoding="utf-8",
            dtype=np.float64,
        )
    except (ValueError, UnicodeDecodeError) as err:
        raise _find_bad_line(path, usecols, names, delimiter, skip_lines, comment) from err
    if values.shape[0] != lines.size:
        lines = _slow_line_numbers(path, skip_lines, comment)[: values.shape[0]]
    if cut:
        warnings.warn(
            f"{cut}; read the {values.shape[0]} whole rows before it", LogWarning, stacklevel=3
        )
    return values, lines
