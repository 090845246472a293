"""The data section of a native ``replay-log``: chunks of rows parsed into arrays.

Rows are parsed in chunks with ``numpy.loadtxt`` into structured arrays (word columns
become int codes through :class:`_Words`); a chunk loadtxt refuses is filtered and
diagnosed line by line, so messages name the bad line. Positions are in metres; grid
agents stand at the centre of their cell.
"""

from __future__ import annotations

import io
import warnings

import numpy as np

from replay.errors import LogError, echo, place
from replay.simlog.native.header import (
    _FLOAT,
    _INT,
    _WORD,
    _WORDCOL,
    ALLOWED,
    COLUMN_TYPES,
    REQUIRED,
)
from replay.simlog.validate import LogWarning

# Words are first parsed this wide (most are short); see _data_chunks.
_NARROW = 16


def _check_columns(columns: list[str], space: str, name: str, line: int) -> None:
    allowed = set(REQUIRED[space]) | ALLOWED[space]
    for col in columns:
        if col not in allowed:
            raise LogError(
                f"{place(name, line)}: unknown column {echo(col)} for space {space}; "
                f"expected some of: {', '.join(sorted(allowed))}"
            )
    if len(set(columns)) != len(columns):
        dup = next(c for c in columns if columns.count(c) > 1)
        raise LogError(f"{place(name, line)}: column {echo(dup)} appears twice")
    missing = [c for c in REQUIRED[space] if c not in columns]
    if missing:
        raise LogError(
            f"{place(name, line)}: missing column(s) {', '.join(missing)}; a "
            f"{space} log needs {', '.join(REQUIRED[space])}"
        )
    if ("to" in columns) != ("fraction" in columns):
        raise LogError(f"{place(name, line)}: columns 'to' and 'fraction' go together")


def _diagnose(lines, numbers, columns, name) -> tuple[int, str]:
    """Find the first bad line of a chunk loadtxt refused; return (line, message)."""
    for text, number in zip(lines, numbers, strict=True):
        fields = text.rstrip("\r\n").split(",")
        if len(fields) != len(columns):
            return number, (
                f"expected {len(columns)} comma-separated fields "
                f"({','.join(columns)}), got {len(fields)} ({echo(text.strip())})"
            )
        for col, value in zip(columns, fields, strict=True):
            kind = COLUMN_TYPES[col]
            try:
                if kind == _INT:
                    int(value)
                elif kind == _FLOAT:
                    float(value)
            except ValueError:
                what = "an integer" if kind == _INT else "a number"
                return number, f"column {echo(col)}: expected {what}, got {echo(value.strip())}"
    return numbers[0], "could not parse these lines"


class _Words:
    """Running vocabulary of a word column: words become int codes chunk by chunk.

    Lookup is a ``searchsorted`` into the sorted raw spellings seen so far, so a chunk
    costs O(rows log words); only spellings not seen before go through Python.
    """

    def __init__(self, declared: tuple[str, ...] = ()):
        self.declared = bool(declared)
        self.codes = {w: i for i, w in enumerate(declared)}  # word -> code
        self.raw = dict(self.codes)  # spelling as found (may carry spaces) -> code

    def encode(self, words: np.ndarray, numbers: np.ndarray, name: str, col: str) -> np.ndarray:
        codes = self._lookup(words)
        missing = codes < 0
        if missing.any():
            self._learn(words[missing], numbers[missing], name, col)
            codes = self._lookup(words)
        return codes

    def _lookup(self, words: np.ndarray) -> np.ndarray:
        if not self.raw:
            return np.full(words.shape, -1, dtype=np.int32)
        # The keys' own width: a declared word may be longer than this chunk's column
        # (parsed narrow when its words are short), and must not be cut to fit it.
        spellings = sorted(self.raw)
        keys = np.asarray(spellings, dtype=str)
        values = np.asarray([self.raw[k] for k in spellings], dtype=np.int32)
        idx = np.minimum(np.searchsorted(keys, words), len(keys) - 1)
        return np.where(keys[idx] == words, values[idx], -1)

    def _learn(self, words, numbers, name, col) -> None:
        uniq, first = np.unique(words, return_index=True)
        for raw, i in zip(uniq.tolist(), first.tolist(), strict=True):  # new spellings only
            word = raw.strip()
            if not word or len(raw) >= _WORD:
                what = "nothing" if not word else f"more than {_WORD - 1} characters"
                raise LogError(
                    f"{place(name, int(numbers[i]))}: column {col!r}: expected a word, got {what}"
                )
            if word not in self.codes:
                if self.declared:
                    raise LogError(
                        f"{place(name, int(numbers[i]))}: {col} {echo(word)} is not "
                        f"declared; known: {', '.join(self.codes)}"
                    )
                self.codes[word] = len(self.codes)
            self.raw[raw] = self.codes[word]

    @property
    def words(self) -> tuple[str, ...]:
        return tuple(self.codes)


#: Characters read per block for each line of ``chunk`` asked for (a native row is about
#: 20-40 characters): a block is parsed by one loadtxt call.
_CHARS_PER_LINE = 32


def _blocks(fh, first_number: int, chunk: int):
    """Yield (text of whole lines, number of its first line, is_last) for blocks of the
    data section of about ``chunk`` lines, read as text (no Python object per line)."""
    number, carry = first_number, ""
    size = max(chunk * _CHARS_PER_LINE, 64)
    while True:
        text = fh.read(size)
        if not text:
            if carry:
                yield carry, number, True
            return
        text = carry + text
        cut = text.rfind("\n") + 1
        if cut == 0:  # no line end yet: read on
            carry = text
            continue
        block, carry = text[:cut], text[cut:]
        following = carry or fh.read(1)  # is anything left after this block?
        if following and not carry:
            carry = following
        yield block, number, not following
        number += block.count("\n")


def _lines(text: str) -> list[str]:
    """``text`` split as a file is read: at LF, CR and CR LF only (``str.splitlines``
    also splits at form feeds and Unicode separators, which a word may hold)."""
    return io.StringIO(text, newline="").readlines()


def _loadtxt(lines, dtype):
    return np.loadtxt(lines, delimiter=",", dtype=dtype, ndmin=1, comments=None)


def _refuse_non_ascii_numbers(block, first, columns, name) -> None:
    """A ``LogError`` for the first number field holding a non-ASCII character.

    Numbers are ASCII; and numpy's loadtxt (2.4.6) crashes the interpreter (SIGSEGV) on
    some characters above U+CFFFF in an integer field (found by tests/test_fuzz.py), so
    such a field must never reach it. Only the lines that are not ASCII are split here.
    """
    numeric = [k for k, c in enumerate(columns) if COLUMN_TYPES[c] in (_INT, _FLOAT)]
    for i, line in enumerate(block):
        if line.isascii() or not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.rstrip("\r\n").split(",")
        for k in numeric:
            if k < len(fields) and not fields[k].isascii():
                what = "an integer" if COLUMN_TYPES[columns[k]] == _INT else "a number"
                raise LogError(
                    f"{place(name, first + i)}: column {columns[k]!r}: expected {what}, "
                    f"got {echo(fields[k].strip())}"
                )


def _parse_block(block: str, first, columns, dtype, name, is_last):
    """Rows of one block of text and their line numbers.

    The fast path hands the block to loadtxt whole (as a stream: no object per line).
    Only a block that fails or comes out short (blank or comment lines, or a bad line) is
    split into lines, filtered and, if still refused, diagnosed; a cut-off final line of
    the file is dropped with a warning.
    """
    count = block.count("\n") + (not block.endswith("\n"))
    if not block.isascii():  # one C-speed pass; data rows are ASCII but words
        _refuse_non_ascii_numbers(_lines(block), first, columns, name)
    try:
        data = _loadtxt(io.StringIO(block), dtype)
        if data.shape[0] == count:
            return data, np.arange(first, first + count, dtype=np.int64)
    except ValueError:
        pass
    every = _lines(block)
    keep = [i for i, s in enumerate(every) if s.strip() and not s.lstrip().startswith("#")]
    lines = [every[i] for i in keep]
    numbers = np.asarray(keep, dtype=np.int64) + first
    if not lines:
        return np.zeros(0, dtype=dtype), numbers
    try:
        return _loadtxt(lines, dtype), numbers
    except ValueError as err:
        line, why = _diagnose(lines, numbers, columns, name)
        if not (is_last and line == numbers[-1] and not lines[-1].endswith("\n")):
            raise LogError(f"{place(name, line)}: {why}") from err
    warnings.warn(
        f"{place(name, int(numbers[-1]))}: file ends mid-line ({why}); read it up "
        f"to line {int(numbers[-1]) - 1} and stopped there",
        LogWarning,
        stacklevel=5,
    )
    if len(lines) == 1:
        return np.zeros(0, dtype=dtype), numbers[:0]
    try:
        return _loadtxt(lines[:-1], dtype), numbers[:-1]
    except ValueError as err:
        line, why = _diagnose(lines[:-1], numbers[:-1], columns, name)
        raise LogError(f"{place(name, line)}: {why}") from err


def _data_chunks(fh, header, columns, first_number, *, chunk, name, words=True):
    """Yield (structured rows, line numbers) of the data section, chunk by chunk.

    Word columns are parsed 16 characters wide, and again 64 wide only for a chunk where
    a word fills the 16 (loadtxt would cut it silently): short words halve the parse
    time. ``words=False`` parses them one character wide, for a pass that ignores them
    but must still see them as fields.
    """
    wide = [k for k, c in enumerate(columns) if COLUMN_TYPES[c] == _WORDCOL]

    def dtype(width):
        return np.dtype(
            [(c, f"U{width}" if k in wide else COLUMN_TYPES[c]) for k, c in enumerate(columns)]
        )

    narrow = dtype(_NARROW if words else 1)
    for block, first, last in _blocks(fh, first_number, chunk):
        data, numbers = _parse_block(block, first, columns, narrow, name, last)
        if (
            words
            and data.shape[0]
            and any(np.char.str_len(data[columns[k]]).max() >= _NARROW for k in wide)
        ):
            data, numbers = _parse_block(block, first, columns, dtype(_WORD), name, last)
        del block
        if data.shape[0]:
            yield data, numbers


def _locate(data, numbers, header, nodes, name) -> dict:
    """Plane positions (and levels, network places) of one chunk's rows."""
    if header.space == "grid":
        return {"xy": _grid_positions(data["col"], data["row"], numbers, header.grid, name)}
    if header.space == "network":
        return _network_positions(data, numbers, header.network, header.edge_keys, nodes, name)
    xy = np.stack([data["x"], data["y"]], axis=-1)
    bad = ~np.isfinite(xy).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise LogError(
            f"{place(name, int(numbers[i]))}: expected a finite position in "
            f"metres, got ({xy[i, 0]}, {xy[i, 1]})"
        )
    return {"xy": xy}


def _encode_nodes(values, numbers, nodes, name, col):
    blank = np.char.strip(values) == ""
    codes = np.full(values.shape, -1, dtype=np.int32)
    if col == "node" and blank.any():
        line = int(numbers[np.argmax(blank)])
        raise LogError(f"{place(name, line)}: column 'node': expected a node id, got nothing")
    if (~blank).any():
        codes[~blank] = nodes.encode(values[~blank], numbers[~blank], name, "node")
    return codes


def _fractions(values, numbers, name):
    stripped = np.char.strip(values)
    try:
        frac = np.where(stripped == "", "nan", stripped).astype(np.float64)
    except ValueError as err:
        bad = next(i for i, s in enumerate(stripped.tolist()) if not _is_float(s or "nan"))
        raise LogError(
            f"{place(name, int(numbers[bad]))}: column 'fraction': expected a "
            f"number from 0 to 1, got {echo(str(stripped[bad]))}"
        ) from err
    outside = ~np.isnan(frac) & ~((frac >= 0) & (frac <= 1))
    if outside.any():
        i = int(np.argmax(outside))
        raise LogError(
            f"{place(name, int(numbers[i]))}: column 'fraction': expected a number "
            f"from 0 to 1, got {echo(str(stripped[i]))}"
        )
    return frac


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _grid_positions(cols_, rows_, lines, grid, name):
    outside = (cols_ < 0) | (cols_ >= grid.shape[0]) | (rows_ < 0) | (rows_ >= grid.shape[1])
    if outside.any():
        i = int(np.argmax(outside))
        raise LogError(
            f"{place(name, int(lines[i]))}: cell ({cols_[i]}, {rows_[i]}) is outside "
            f"the grid; expected col 0-{grid.shape[0] - 1}, row 0-{grid.shape[1] - 1}"
        )
    return grid.cell_centres(cols_, rows_)


def _network_positions(data, numbers, network, edge_keys, nodes, name) -> dict:
    """Plane positions, levels and (node, to, fraction) of agents at nodes or on edges."""
    node = _encode_nodes(data["node"], numbers, nodes, name, "node")
    if "to" in data.dtype.names:
        to = _encode_nodes(data["to"], numbers, nodes, name, "to")
        frac = _fractions(data["fraction"], numbers, name)
    else:
        to, frac = np.full(node.shape, -1, dtype=np.int32), np.full(node.shape, np.nan)
    half = (to >= 0) != ~np.isnan(frac)
    if half.any():
        i = int(np.argmax(half))
        raise LogError(
            f"{place(name, int(numbers[i]))}: 'to' and 'fraction' must both be "
            "given (agent on an edge) or both be empty (agent at a node)"
        )
    on_edge = to >= 0
    # Sorted edge keys (see _Header.edge_keys): memory follows the edges, not nodes^2.
    key = node.astype(np.int64) * len(network.node_ids) + np.maximum(to, 0)
    at = np.minimum(np.searchsorted(edge_keys, key), max(edge_keys.size - 1, 0))
    known = edge_keys[at] == key if edge_keys.size else np.zeros(key.shape, dtype=bool)
    missing = on_edge & ~known
    if missing.any():
        i = int(np.argmax(missing))
        raise LogError(
            f"{place(name, int(numbers[i]))}: no edge {network.node_ids[node[i]]} - "
            f"{network.node_ids[to[i]]} in the header; declare it with "
            "'# edge: A B'"
        )
    f = np.where(on_edge, frac, 0.0)
    other = np.where(on_edge, to, node)
    xy = (1 - f[:, None]) * network.coordinates[node] + f[:, None] * network.coordinates[other]
    levels = np.where(f < 0.5, network.levels[node], network.levels[other])
    return {"xy": xy, "level": levels, "node": node, "to": to, "fraction": frac}
