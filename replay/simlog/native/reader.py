"""The native ``replay-log`` text format: read (streaming) and write.

The format is specified in ``docs/log-format.md``. In short: ``# key: value`` header
lines (the first is ``# replay-log 1``), then one comma-separated column line, then one
row per tick and agent. ``space: grid`` rows give a cell (``col``, ``row``), ``space:
network`` rows a ``node`` (optionally ``to`` another node at ``fraction`` of the edge),
``space: continuous`` rows ``x``, ``y`` in metres. ``action`` (a free word) and
``level`` columns are optional.

Rows are parsed in one pass, a block of text at a time, with ``numpy.loadtxt`` into
compact arrays (codes for words), so memory grows with the arrays, not with Python
objects per line; agent ids and ticks become indices once every block is in. Positions
are in metres; grid agents stand at the centre of their cell.

This module is the public face (``sniff``, ``read``, ``write_native``) and the reader's
pass over the file; the header is parsed in :mod:`.header`, the data rows in
:mod:`.rows`; :mod:`.writer` writes the format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replay.errors import LogError, place
from replay.simlog.native.header import CHUNK_LINES, MAGIC, _Header, _parse_header
from replay.simlog.native.rows import _check_columns, _data_chunks, _locate, _Words
from replay.simlog.rows import require_increasing_ticks
from replay.simlog.tracks import Rows, Tracks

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
        return _read(path, chunk=chunk_lines)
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
    """What the pass learns besides the rows: the (T, A) frame of the arrays."""

    header: _Header
    columns: list[str]
    tick_values: np.ndarray  # (T,) sorted
    times: np.ndarray  # (T,) seconds
    agent_ids: np.ndarray  # (A,) sorted


def _read(path: Path, *, chunk: int) -> Tracks:
    """The one pass: check the header and every row, gather the columns block by block,
    then turn tick numbers and agent ids into indices.

    Per row only what the Tracks keep is gathered (the agent's id, position, action,
    level); ticks are kept as runs of equal ticks and line numbers as blocks of
    consecutive lines, for the messages that name a line.
    """
    name = path.name
    with open(path, encoding="utf-8-sig", newline="") as fh:
        header, columns, column_line = _parse_header(fh, name)
        _check_columns(columns, header.space, name, column_line)
        vocab = _Words(header.actions)
        nodes = _Words(header.network.node_ids if header.network is not None else ())
        ticks, tick_runs, time_runs = _Ticks(name), [], []
        gathered, lines = _Columns(columns, header.space), _Lines()
        for data, numbers in _data_chunks(
            fh, header, columns, column_line + 1, chunk=chunk, name=name
        ):
            tick = np.asarray(data["tick"])
            starts, counts = ticks.runs(tick, numbers)
            tick_runs.append((tick[starts], numbers[starts], counts))
            if "time" in columns:
                time_runs.append(
                    _run_times(np.asarray(data["time"]), starts, counts, tick, numbers, name)
                )
            located = _locate(data, numbers, header, nodes, name)
            if "level" in columns:
                located["level"] = data["level"]
            actions = (
                vocab.encode(data["action"], numbers, name, "action").astype(np.int16)
                if "action" in columns
                else None
            )
            gathered.add(np.asarray(data["agent"]), located, actions)
            lines.add(numbers)
    if not tick_runs:
        raise LogError(
            f"{name}: no rows after the column line; expected at least one "
            f"row ({','.join(columns)})"
        )
    tv = np.concatenate([t for t, _, _ in tick_runs])
    run_lines = np.concatenate([n for _, n, _ in tick_runs])
    first = np.flatnonzero(np.diff(tv, prepend=tv[0] - 1))  # a tick may span blocks
    if "time" in columns:
        times = _tick_times(tv, np.concatenate(time_runs), run_lines, first, name)
    elif header.tick is None:
        raise LogError(
            f"{name}: no time step; expected a '# tick: SECONDS' header line or a 'time' column"
        )
    else:
        times = tv[first].astype(np.float64) * header.tick
    cols = gathered.columns()
    agent_ids = np.unique(cols["agent"])
    scan = _Scan(header, columns, tv[first], times, agent_ids)
    cols["agent"] = np.searchsorted(agent_ids, cols["agent"]).astype(np.int32)
    # Ticks never decrease (checked block by block): each run's index, repeated.
    run_tick = (np.cumsum(np.diff(tv, prepend=tv[0] - 1) != 0) - 1).astype(np.int32)
    cols["tick"] = np.repeat(run_tick, np.concatenate([c for _, _, c in tick_runs]))
    return _tracks(scan, _sorted_rows(cols, scan, name, lines), vocab, source=str(path))


class _Lines:
    """Line numbers of the gathered rows, kept as blocks of consecutive lines (a few
    bytes a block, not 8 a row), looked up only for a message."""

    def __init__(self):
        self.offsets, self.firsts, self.exceptions = [0], [], {}

    def add(self, numbers: np.ndarray) -> None:
        block = len(self.firsts)
        if numbers.size and numbers[-1] - numbers[0] != numbers.size - 1:
            self.exceptions[block] = numbers  # a block with blank or comment lines
        self.firsts.append(int(numbers[0]) if numbers.size else 0)
        self.offsets.append(self.offsets[-1] + numbers.size)

    def of(self, row: int) -> int:
        block = int(np.searchsorted(self.offsets, row, side="right")) - 1
        k = row - self.offsets[block]
        if block in self.exceptions:
            return int(self.exceptions[block][k])
        return self.firsts[block] + k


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
    """Row values gathered block by block (memory: the rows)."""

    def __init__(self, columns: list[str], space: str):
        self.keys = ["agent", "xy"]
        if "action" in columns:
            self.keys.append("action")
        if "level" in columns or space == "network":
            self.keys.append("level")
        if space == "network":
            self.keys += ["node", "to", "fraction"]
        self.parts: dict[str, list] = {key: [] for key in self.keys}

    def add(self, agents, located: dict, actions) -> None:
        if agents.size and -(2**31) <= agents.min() and agents.max() < 2**31:
            agents = agents.astype(np.int32)  # ids are small: half the memory until encoded
        values = {"agent": agents, "xy": located["xy"], "action": actions}
        for key in self.keys:
            self.parts[key].append(np.asarray(values[key] if key in values else located[key]))

    def columns(self) -> dict:
        """Every column concatenated, each column's blocks freed as it is joined."""
        # int32 and int64 agent blocks concatenate to int64.
        return {key: np.concatenate(self.parts.pop(key)) for key in list(self.parts)}


def _sorted_rows(cols: dict, scan: _Scan, name: str, lines: _Lines) -> dict:
    """The columns in (tick, agent) order, after checking that no pair repeats.

    Rows already in order (the usual case: one tick after the other, agents sorted) are
    not copied again.
    """
    key = cols["tick"].astype(np.int64) * scan.agent_ids.size + cols["agent"]
    if key.size < 2 or np.all(key[1:] > key[:-1]):
        return cols
    order = np.argsort(key, kind="stable")  # rows of a tick may come in any agent order
    same = np.flatnonzero(key[order][1:] == key[order][:-1])
    if same.size:
        pairs = np.stack([order[same], order[same + 1]], axis=-1)
        numbers = np.vectorize(lines.of)(pairs)  # the error path: a few lookups
        first, second = np.sort(pairs[np.argmin(numbers.max(axis=1))])
        raise LogError(
            f"{place(name, lines.of(int(second)))}: agent "
            f"{scan.agent_ids[cols['agent'][second]]} appears twice at tick "
            f"{scan.tick_values[cols['tick'][second]]} (also at line {lines.of(int(first))}); "
            "expected one row per tick and agent"
        )
    del key
    for name_ in list(cols):
        cols[name_] = cols[name_][order]
    return cols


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
