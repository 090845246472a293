"""The native ``replay-log`` text format: read (streaming) and write.

The format is specified in ``docs/log-format.md``. In short: ``# key: value`` header
lines (the first is ``# replay-log 1``), then one comma-separated column line, then one
row per tick and agent. ``space: grid`` rows give a cell (``col``, ``row``), ``space:
network`` rows a ``node`` (optionally ``to`` another node at ``fraction`` of the edge),
``space: continuous`` rows ``x``, ``y`` in metres. ``action`` (a free word) and
``level`` columns are optional.

Rows are parsed in chunks with ``numpy.loadtxt`` into compact arrays (codes for words),
so memory grows with the arrays, not with Python objects per line. Positions are in
metres; grid agents stand at the centre of their cell.

This module is the public face (``sniff``, ``read``, ``write_native``) and the reader's
two passes over the file; the header is parsed in :mod:`.header`, the data rows in
:mod:`.rows`; :mod:`.writer` writes the format.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replay.errors import LogError, place
from replay.simlog.native.header import CHUNK_LINES, MAGIC, _Header, _parse_header
from replay.simlog.native.rows import _check_columns, _data_chunks, _locate, _Words
from replay.simlog.rows import require_increasing_ticks
from replay.simlog.tracks import Rows, Tracks
from replay.simlog.validate import LogWarning

NAME = "native"


def sniff(path: Path, head: bytes) -> bool:
    """True if ``head`` (the file's first bytes) starts with the ``# replay-log`` line."""
    return head.removeprefix(b"\xef\xbb\xbf").lstrip(b" \t").startswith(MAGIC.encode())


def read(path: Path, *, chunk_lines: int = CHUNK_LINES) -> Tracks:
    """Read a native ``replay-log`` file into ``Tracks``.

    Parameters
    ----------
    path : Path
    chunk_lines : int, keyword-only
        Lines parsed per numpy call (memory/speed trade-off; results do not depend on it).

    Raises
    ------
    LogError
        Naming file and line: bad header (unknown key, newer version, missing value),
        unknown or missing column, a field that is not a number, a tick going backwards,
        a repeated (tick, agent), a cell outside the grid, an unknown node or edge.
    """
    path = Path(path)
    if not isinstance(chunk_lines, int) or chunk_lines < 1:
        raise LogError(f"{path.name}: chunk_lines must be a whole number >= 1, got {chunk_lines!r}")
    try:
        return _fill(path, _scan(path, chunk=chunk_lines), chunk=chunk_lines)
    except UnicodeDecodeError as err:
        raise LogError(
            f"{place(path.name, _first_bad_line(path))}: expected UTF-8 text, got "
            f"byte {err.object[err.start]:#04x} ({err.reason})"
        ) from err


def _first_bad_line(path: Path) -> int | None:
    """Number of the first line that is not valid UTF-8 (error path only)."""
    with open(path, "rb") as fh:
        for number, raw in enumerate(fh, start=1):
            try:
                raw.decode("utf-8")
            except UnicodeDecodeError:
                return number
    return None


class _Ids:
    """Agent id -> index into the sorted ids of the first pass (``searchsorted``)."""

    def __init__(self, ids: np.ndarray, name: str):
        self.ids, self.name = ids, name

    def encode(self, ids: np.ndarray, numbers: np.ndarray) -> np.ndarray:
        idx = np.minimum(np.searchsorted(self.ids, ids), self.ids.size - 1)
        new = self.ids[idx] != ids
        if new.any():
            i = int(np.argmax(new))
            raise LogError(
                f"{place(self.name, int(numbers[i]))}: agent {ids[i]} was not in the "
                "file a moment ago; it changed while being read (read it again "
                "once the simulation has finished)"
            )
        return idx


class _Ticks:
    """Checks that ticks never decrease, across chunks, and splits a chunk into runs."""

    def __init__(self, name: str):
        self.name = name
        self.last: tuple[int, int] | None = None  # (tick, line) of the previous row

    def runs(self, ticks: np.ndarray, numbers: np.ndarray):
        """Start index and length of each run of equal ticks in the chunk."""
        if self.last is None:
            require_increasing_ticks(ticks, source=self.name, rows=numbers)
        else:
            require_increasing_ticks(
                np.concatenate([[self.last[0]], ticks]),
                source=self.name,
                rows=np.concatenate([[self.last[1]], numbers]),
            )
        self.last = (int(ticks[-1]), int(numbers[-1]))
        starts = np.flatnonzero(np.diff(ticks, prepend=ticks[0] - 1))
        return starts, np.diff(np.append(starts, ticks.size))


@dataclass
class _Scan:
    """What the first pass learns: the (T, A) frame of the arrays and where rows end."""

    header: _Header
    columns: list[str]
    column_line: int
    tick_values: np.ndarray  # (T,) sorted
    times: np.ndarray  # (T,) seconds
    agent_ids: np.ndarray  # (A,) sorted
    last_line: int  # number of the last row read (a later, growing file is not read)


def _scan(path: Path, *, chunk: int) -> _Scan:
    """First pass: check the header and every row's shape; collect ticks, times, agents.

    Keeps nothing per row, so the second pass can write straight into arrays of the
    final size: the reader never holds more than those arrays and one chunk.
    """
    name = path.name
    with open(path, encoding="utf-8-sig", newline="") as fh:
        header, columns, column_line = _parse_header(fh, name)
        _check_columns(columns, header.space, name, column_line)
        ticks, tick_runs, time_runs, agents = _Ticks(name), [], [], []
        last_line = column_line
        for data, numbers in _data_chunks(
            fh, header, columns, column_line + 1, chunk=chunk, name=name, words=False
        ):
            tick = np.asarray(data["tick"])
            starts, counts = ticks.runs(tick, numbers)
            tick_runs.append((tick[starts], numbers[starts]))
            if "time" in columns:
                time_runs.append(
                    _run_times(np.asarray(data["time"]), starts, counts, tick, numbers, name)
                )
            agents.append(np.unique(data["agent"]))
            last_line = int(numbers[-1])
    if not agents:
        raise LogError(
            f"{name}: no rows after the column line; expected at least one "
            f"row ({','.join(columns)})"
        )
    tv = np.concatenate([t for t, _ in tick_runs])
    lines = np.concatenate([n for _, n in tick_runs])
    first = np.flatnonzero(np.diff(tv, prepend=tv[0] - 1))  # a tick may span chunks
    if "time" in columns:
        times = _tick_times(tv, np.concatenate(time_runs), lines, first, name)
    elif header.tick is None:
        raise LogError(
            f"{name}: no time step; expected a '# tick: SECONDS' header line or a 'time' column"
        )
    else:
        times = tv[first].astype(np.float64) * header.tick
    return _Scan(
        header, columns, column_line, tv[first], times, np.unique(np.concatenate(agents)), last_line
    )


def _run_times(times, starts, counts, ticks, numbers, name) -> np.ndarray:
    """Time of each run of equal ticks; every row of a tick must carry the same time."""
    expected = np.repeat(times[starts], counts)
    off = ~np.isfinite(times) | (np.abs(times - expected) > 1e-6 * np.maximum(1.0, np.abs(times)))
    if off.any():
        i = int(np.argmax(off))
        raise LogError(
            f"{place(name, int(numbers[i]))}: time {times[i]} s differs from other "
            f"rows of tick {ticks[i]} ({expected[i]} s)"
        )
    return times[starts]


def _tick_times(tv, tt, lines, first, name) -> np.ndarray:
    """One time per distinct tick from per-run times; they must agree and increase."""
    split = np.abs(tt - np.repeat(tt[first], np.diff(np.append(first, tv.size)))) > 1e-6
    if split.any():  # a tick continued in the next chunk with another time
        i = int(np.argmax(split))
        raise LogError(
            f"{place(name, int(lines[i]))}: time {tt[i]} s differs from other rows of tick {tv[i]}"
        )
    times = tt[first]
    back = np.diff(times) <= 0
    if back.any():
        k = int(np.argmax(back)) + 1
        raise LogError(
            f"{place(name, int(lines[first[k]]))}: tick {tv[first[k]]} has time "
            f"{times[k]} s, expected later than tick {tv[first[k - 1]]} "
            f"({times[k - 1]} s)"
        )
    return times


class _Columns:
    """Row values gathered chunk by chunk by the second pass (memory: the rows)."""

    def __init__(self, scan: _Scan):
        self.keys = ["tick", "agent", "xy", "line"]
        if "action" in scan.columns:
            self.keys.append("action")
        if "level" in scan.columns or scan.header.space == "network":
            self.keys.append("level")
        if scan.header.space == "network":
            self.keys += ["node", "to", "fraction"]
        self.parts: dict[str, list] = {key: [] for key in self.keys}

    def add(self, ti, ai, numbers, located: dict, actions) -> None:
        values = {"tick": ti, "agent": ai, "xy": located["xy"], "line": numbers, "action": actions}
        for key in self.keys:
            self.parts[key].append(np.asarray(values[key] if key in values else located[key]))

    def rows(self, scan: _Scan, name: str) -> dict:
        """Every column concatenated in (tick, agent) order, after checking no pair repeats.

        Each column's chunks are freed as it is joined, and rows already in order (the
        usual case: one tick after the other, agents sorted) are not copied again.
        """
        cols = {key: np.concatenate(self.parts.pop(key)) for key in list(self.parts)}
        key = cols["tick"].astype(np.int64) * scan.agent_ids.size + cols["agent"]
        if key.size < 2 or np.all(key[1:] > key[:-1]):
            del cols["line"]
            return cols
        order = np.argsort(key, kind="stable")  # rows of a tick may come in any agent order
        same = np.flatnonzero(key[order][1:] == key[order][:-1])
        if same.size:
            lines = cols["line"]
            pairs = np.stack([order[same], order[same + 1]], axis=-1)
            first, second = np.sort(pairs[np.argmin(lines[pairs].max(axis=1))])
            raise LogError(
                f"{place(name, int(lines[second]))}: agent {scan.agent_ids[cols['agent'][second]]}"
                f" appears twice at tick {scan.tick_values[cols['tick'][second]]} (also at line "
                f"{int(lines[first])}); expected one row per tick and agent"
            )
        del cols["line"], key
        for name_ in list(cols):
            cols[name_] = cols[name_][order]
        return cols


def _fill(path: Path, scan: _Scan, *, chunk: int) -> Tracks:
    """Second pass: parse again, writing each chunk straight into the final arrays."""
    name, header = path.name, scan.header
    vocab = _Words(header.actions)
    nodes = _Words(header.network.node_ids if header.network is not None else ())
    ids, ticks, columns = _Ids(scan.agent_ids, name), _Ticks(name), _Columns(scan)
    with open(path, encoding="utf-8-sig", newline="") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)  # the first pass has said it already
        _parse_header(fh, name)
        for data, numbers in _data_chunks(
            fh, header, scan.columns, scan.column_line + 1, chunk=chunk, name=name
        ):
            keep = numbers <= scan.last_line
            if not keep.all():  # rows appended since the first pass
                data, numbers = data[keep], numbers[keep]
                if not data.shape[0]:
                    break
            tick = np.asarray(data["tick"])
            starts, counts = ticks.runs(tick, numbers)
            ti = np.repeat(np.searchsorted(scan.tick_values, tick[starts]), counts).astype(np.int32)
            ai = ids.encode(np.asarray(data["agent"]), numbers).astype(np.int32)
            located = _locate(data, numbers, header, nodes, name)
            if "level" in scan.columns:
                located["level"] = data["level"]
            actions = (
                vocab.encode(data["action"], numbers, name, "action").astype(np.int16)
                if "action" in scan.columns
                else None
            )
            columns.add(ti, ai, numbers, located, actions)
    return _tracks(scan, columns.rows(scan, name), vocab, source=str(path))


def _tracks(scan: _Scan, cols: dict, vocab: _Words, *, source: str) -> Tracks:
    header = scan.header
    metadata = {
        "ticks": scan.tick_values,
        "space": header.space,
        "version": header.version,
        "header": header.extra,
    }
    if header.space == "network":  # per row, like the rows themselves
        metadata["network_place"] = {key: cols[key] for key in ("node", "to", "fraction")}
    n = cols["tick"].shape[0]
    if "action" in cols:
        words, actions = vocab.words, cols["action"]
        if not vocab.declared:
            # Codes follow first appearance; sorted words make the vocabulary independent
            # of the order of rows.
            order = np.argsort(np.asarray(words, dtype=object))
            remap = np.full(len(words) + 1, -1, dtype=np.int16)  # [-1] stays -1
            remap[order] = np.arange(order.size, dtype=np.int16)
            actions = remap[actions]
            words = tuple(words[i] for i in order)
    else:
        words, actions = (), np.full(n, -1, dtype=np.int16)
    level = cols["level"].astype(np.int64) if "level" in cols else None
    rows = Rows(
        cols["tick"].astype(np.int32, copy=False),
        cols["agent"].astype(np.int32, copy=False),
        cols["xy"],
        np.asarray(actions, dtype=np.int16),
        level,
    )
    return Tracks(
        scan.agent_ids,
        scan.times,
        rows,
        words,
        geometry=header.geometry(),
        source=source,
        format=NAME,
        actions_derived=header.actions_derived and bool(words),
        metadata=metadata,
    )
