"""Numeric text tables: the parser the text readers (jpscore, PedPy CSV, Vadere) share.

numpy's C ``loadtxt`` reads the numbers, and a chunked byte scan finds the line number
of every data row, so an error can name its line without a Python loop over rows on the
fast path. The rows then go to :func:`replay.simlog.rows.tracks_from_rows`.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from replay.errors import LogError, echo, place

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
                f"got {len(fields)} ({echo(text)})"
            )
        for col, name in zip(usecols, names, strict=False):
            try:
                float(fields[col].strip('"'))
            except ValueError:
                return LogError(
                    f"{place(path, number)}: expected a number for {name}, got {echo(fields[col])}"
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
    path: str | os.PathLike[str],
    *,
    usecols: Sequence[int],
    names: Sequence[str],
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
    source: Path | io.StringIO = path
    cut = None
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
