"""BVH motion files: read into :class:`~replay.motion.skeleton.Skeleton` and :class:`Clip`.

Conventions (see docs/bvh.md):

* Every joint keeps its own channel layout (``Skeleton.channels``): any subset of the six
  channels, in any order. ``"Zrotation Xrotation Yrotation"`` means R = Rz · Rx · Ry
  (intrinsic, order ``"ZXY"``), angles in degrees in the file, quaternions w-x-y-z in the
  clip. Missing rotation channels are 0°; missing position axes keep the OFFSET value.
* ``positions[:, j]`` is the OFFSET for joints without position channels and the channel
  values for joints with them (usually only the root).
* Reading keeps every frame, including the artificial T-pose frame 0 of the CMU
  conversions; :func:`has_tpose_frame` detects it and ``clip[1:]`` drops it.
* Line endings may be LF, CRLF or lone CR, mixed in one file; indentation is free;
  keywords are case-insensitive; joint and End Site names may contain spaces.

The hierarchy is small and parsed in Python; the MOTION numbers are parsed in one
``np.loadtxt`` call (numpy's C parser, which also checks that every line has the same
number of columns). Only when that fails does a slow Python pass find the exact line
and token for the error message.

This module is the reader; the clip <-> channel conversion lives in :mod:`.channels`
and the writer in :mod:`.writer`; :mod:`replay.motion.bvh` re-exports all three.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from replay import limits
from replay.errors import BVHError, echo, place
from replay.motion.bvh.channels import clip_from_channels
from replay.motion.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Clip, Skeleton

_CHANNEL_NAMES = {c.lower(): c for c in POSITION_CHANNELS + ROTATION_CHANNELS}
_KNOWN_CHANNELS = ", ".join(POSITION_CHANNELS + ROTATION_CHANNELS)
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
# Control bytes other than tab, LF, VT, FF and CR never occur in a text file.
_BINARY = re.compile(rb"[\x00-\x08\x0e-\x1f]")
_COUNT = re.compile(r"[0-9]+")
_NON_BLANK = re.compile(rb"\S")
# CRLF, LF and lone CR each end one line (editors count lines the same way).
_EOL = re.compile(rb"\r\n?|\n")
_EOL_TEXT = re.compile(r"\r\n?|\n")
_FRAMES = re.compile(r"frames\s*:\s*(.*)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s+time\s*:\s*(.*)", re.IGNORECASE)


# --------------------------------------------------------------------------- reading


def read_bvh(path: str | os.PathLike[str]) -> Clip:
    """Read a BVH file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Clip
        ``rotations`` (F, J, 4) w-x-y-z, ``positions`` (F, J, 3), ``fps = 1 / Frame Time``.

    Raises
    ------
    BVHError
        The file cannot be read or is not valid BVH; the message names the line.
    """
    skeleton, channels, fps = read_bvh_channels(path)
    return clip_from_channels(skeleton, channels, fps)


def parse_bvh(text: str | bytes, *, source: str = "<string>") -> Clip:
    """Parse BVH text (``str`` or ``bytes``); ``source`` names the input in messages."""
    skeleton, channels, fps = _parse(_as_bytes(text), source)
    return clip_from_channels(skeleton, channels, fps)


def read_bvh_channels(path: str | os.PathLike[str]) -> tuple[Skeleton, np.ndarray, float]:
    """Read a BVH file without converting angles.

    Returns
    -------
    skeleton : Skeleton
    channels : ndarray, shape (F, C)
        The MOTION numbers as written (degrees and file units), C = total channel count.
    fps : float
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise BVHError(f"{path.name}: cannot read: {err.strerror or err}") from err
    return _parse(data, str(path))


def _as_bytes(text) -> bytes:
    if isinstance(text, bytes | bytearray | memoryview):
        return bytes(text)
    if isinstance(text, str):
        return text.encode("utf-8")
    raise TypeError(f"parse_bvh expects str or bytes, got {type(text).__name__}")


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _parse(data: bytes, source: str) -> tuple[Skeleton, np.ndarray, float]:
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if _BINARY.search(data, 0, 4096):
        raise BVHError(
            f"{place(source)}: expected a BVH text file, got binary data (starts {data[:8]!r})"
        )
    tokens = _Tokens(data, source)
    skeleton = _parse_hierarchy(tokens)
    n_frames, frame_time, frames_line = _parse_motion_header(tokens)
    n_channels = sum(len(c) for c in skeleton.channels)
    values = _parse_frames(data, tokens.pos, tokens.line + 1, n_channels, source)
    if len(values) != n_frames:
        raise BVHError(
            f"{place(source, frames_line)}: expected {n_frames} frames as "
            f"'Frames:' says, got {len(values)} data lines"
        )
    return skeleton, values, 1.0 / frame_time


class _Tokens:
    """Whitespace tokens of the hierarchy, line by line.

    The lines before the first ``MOTION`` are split in one go; later lines are read one
    at a time, so a file without MOTION is not tokenised whole. Braces are tokens of
    their own even when glued to a name (``JOINT Hips{``). Each line's tokens are kept
    reversed, so taking the next one is a ``pop()``: linear in the tokens of a line
    however many it holds (a whole hierarchy may sit on one line).
    """

    def __init__(self, data: bytes, source: str):
        self.data, self.source = data, source
        self.line = 0  # number of the current line (1-based once read)
        self._toks: list[str] = []  # the current line's remaining tokens, reversed
        cut = data.find(b"MOTION")
        cut = max(data.rfind(b"\n", 0, cut), data.rfind(b"\r", 0, cut)) + 1 if cut > 0 else 0
        lines = _EOL_TEXT.split(_decode(data[:cut]).replace("{", " { ").replace("}", " } "))
        # The chunk ends with a line break, so the split's last item is the empty rest.
        self._ahead = [line.split()[::-1] for line in reversed(lines[:-1])]
        self.pos = cut  # byte offset just after the current line, once past the chunk

    def where(self, line=None) -> str:
        return place(self.source, self.line if line is None else line)

    def error(self, message: str, line=None) -> BVHError:
        return BVHError(f"{self.where(line)}: {message}")

    def _read_line(self) -> bool:
        if self._ahead:
            self._toks = self._ahead.pop()
            self.line += 1
            return True
        if self.pos >= len(self.data):
            return False
        eol = _EOL.search(self.data, self.pos)
        end, after = (eol.start(), eol.end()) if eol else (len(self.data), len(self.data))
        raw = self.data[self.pos : end]
        self.pos, self.line = after, self.line + 1
        self._toks = _decode(raw).replace("{", " { ").replace("}", " } ").split()[::-1]
        return True

    def peek(self) -> str | None:
        """Next token (reading on to the next non-blank line), or None at end of file."""
        while not self._toks:
            if not self._read_line():
                return None
        return self._toks[-1]

    def next(self, expected: str) -> str:
        tok = self.peek()
        if tok is None:
            raise self.error(f"expected {expected}, got end of file")
        return self._toks.pop()

    def peek_line(self) -> bool:
        """Whether tokens remain on the current line."""
        return bool(self._toks)

    def take_line(self) -> list[str]:
        """All remaining tokens of the current line."""
        out, self._toks = self._toks[::-1], []
        return out

    def rest_of_line(self) -> list[str]:
        """The remaining tokens of the current line up to (not including) a brace."""
        out = []
        while self._toks and self._toks[-1] not in "{}":
            out.append(self._toks.pop())
        return out


@dataclass
class _Block:
    kind: str  # "ROOT", "JOINT" or "End Site"
    name: str
    line: int
    index: int  # joint index, or the parent's index for an End Site
    offset: np.ndarray | None = None
    channels: tuple[str, ...] | None = None

    @property
    def label(self) -> str:
        """``JOINT 'Spine'``, ``End Site 'tip'`` or, unnamed, ``End Site of 'Spine'``."""
        return f"{self.kind} {echo(self.name)}" if self.name else f"End Site of {echo(self.parent)}"

    parent: str = ""  # for messages about an unnamed End Site


@dataclass
class _Hierarchy:
    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[np.ndarray] = field(default_factory=list)
    channels: list[tuple[str, ...]] = field(default_factory=list)
    end_sites: list[tuple[int, np.ndarray]] = field(default_factory=list)
    seen: dict[str, int] = field(default_factory=dict)  # joint name -> index


def _parse_hierarchy(tok: _Tokens) -> Skeleton:
    first = tok.next("'HIERARCHY'")
    if first.upper() != "HIERARCHY":
        raise tok.error(f"expected 'HIERARCHY' at the start of a BVH file, got {echo(first)}")
    if (root := tok.next("'ROOT'")).upper() != "ROOT":
        raise tok.error(f"expected 'ROOT' after HIERARCHY, got {echo(root)}")
    h = _Hierarchy()
    root_line = tok.line
    stack = [_open_block(tok, h, "ROOT", parent=-1)]
    while stack:
        block = stack[-1]
        word = tok.peek()
        if word is None or word.upper() in ("MOTION", "ROOT"):
            got = "end of file" if word is None else repr(word)
            raise tok.error(
                f"unbalanced braces: expected '}}' to close {block.label} "
                f"(opened at line {block.line}), got {got}"
            )
        tok.next("a keyword")
        key = word.upper()
        if word == "}":
            _close_block(tok, h, stack.pop())
        elif key == "OFFSET":
            if block.offset is not None:
                raise tok.error(f"expected one OFFSET in {block.label}, got a second one")
            block.offset = _read_offset(tok)
        elif key == "CHANNELS" and block.kind != "End Site":
            if block.channels is not None:
                raise tok.error(f"expected one CHANNELS line in {block.label}, got a second one")
            block.channels = _read_channels(tok)
            h.channels[block.index] = block.channels
        elif key == "JOINT" and block.kind != "End Site":
            stack.append(_open_block(tok, h, "JOINT", parent=block.index))
        elif key == "END" and block.kind != "End Site":
            stack.append(_open_end_site(tok, block.index, block.name))
        else:
            allowed = (
                "OFFSET or '}'"
                if block.kind == "End Site"
                else "OFFSET, CHANNELS, JOINT, End Site or '}'"
            )
            raise tok.error(f"expected {allowed} in {block.label}, got {echo(word)}")
    if tok.peek() == "}":
        raise tok.error(
            "unbalanced braces: expected 'MOTION' after the ROOT block, got an extra '}'"
        )
    if not any(h.channels):
        raise tok.error("expected CHANNELS on at least one joint, got none", root_line)
    return Skeleton(
        tuple(h.names),
        np.array(h.parents),
        np.array(h.offsets),
        tuple(h.channels),
        tuple(h.end_sites),
    )


def _open_block(tok: _Tokens, h: _Hierarchy, kind: str, *, parent: int) -> _Block:
    line = tok.line
    name = " ".join(tok.rest_of_line())
    if not name:
        got = repr(tok.take_line()[0]) if tok.peek_line() else "end of line"
        raise tok.error(f"expected a joint name after {kind}, got {got}")
    if name in h.seen:
        raise tok.error(
            f"expected unique joint names, got {echo(name)} twice (first at joint {h.seen[name]})"
        )
    limits.check("joints", len(h.names) + 1, where=tok.where(), what="joints or more")
    _expect_open_brace(tok, f"{kind} {name}")
    h.seen[name] = len(h.names)
    h.names.append(name)
    h.parents.append(parent)
    h.offsets.append(np.zeros(3))
    h.channels.append(())
    return _Block(kind, name, line, len(h.names) - 1)


def _open_end_site(tok: _Tokens, parent: int, parent_name: str) -> _Block:
    line = tok.line
    words = tok.rest_of_line()
    if not words or words[0].upper() != "SITE":
        raise tok.error(f"expected 'End Site', got {echo(' '.join(['End'] + words))}")
    _expect_open_brace(tok, "End Site")
    return _Block("End Site", " ".join(words[1:]), line, parent, parent=parent_name)


def _expect_open_brace(tok: _Tokens, what: str) -> None:
    got = tok.next(f"'{{' after {what}")
    if got != "{":
        raise tok.error(f"expected '{{' after {what}, got {echo(got)}")


def _close_block(tok: _Tokens, h: _Hierarchy, block: _Block) -> None:
    if block.offset is None:
        raise tok.error(f"expected OFFSET in {block.label} (opened at line {block.line}), got '}}'")
    if block.kind == "End Site":
        h.end_sites.append((block.index, block.offset))
    else:
        h.offsets[block.index] = block.offset


def _read_offset(tok: _Tokens) -> np.ndarray:
    words = tok.rest_of_line()
    if len(words) != 3:
        raise tok.error(
            f"expected 3 numbers after OFFSET, got {len(words)} ({echo(' '.join(words))})"
        )
    return np.array([_number(tok, w, "after OFFSET") for w in words])


def _number(tok: _Tokens, word: str, where: str) -> float:
    if not (_NUMBER.fullmatch(word) and np.isfinite(float(word))):
        raise tok.error(f"expected a finite number {where}, got {echo(word)}")
    return float(word)


def _read_channels(tok: _Tokens) -> tuple[str, ...]:
    words = tok.rest_of_line()
    if not words or not _COUNT.fullmatch(words[0]):
        got = repr(words[0]) if words else "end of line"
        raise tok.error(f"expected a channel count after CHANNELS, got {got}")
    count, names = int(words[0]), words[1:]
    if len(names) != count:
        raise tok.error(
            f"expected {count} channel names after CHANNELS {count}, got "
            f"{len(names)} ({echo(' '.join(names))})"
        )
    out = []
    for name in names:
        canonical = _CHANNEL_NAMES.get(name.lower())
        if canonical is None:
            raise tok.error(f"expected a channel name ({_KNOWN_CHANNELS}), got {echo(name)}")
        if canonical in out:
            raise tok.error(f"expected each channel once per joint, got {canonical} twice")
        out.append(canonical)
    return tuple(out)


def _parse_motion_header(tok: _Tokens) -> tuple[int, float, int]:
    word = tok.next("'MOTION' after the hierarchy")
    if word.upper() != "MOTION":
        raise tok.error(f"expected 'MOTION' after the hierarchy, got {echo(word)}")
    if rest := tok.rest_of_line():
        raise tok.error(f"expected nothing after MOTION on its line, got {echo(' '.join(rest))}")
    frames = _header_line(tok, _FRAMES, "'Frames: <count>' after MOTION")
    if not _COUNT.fullmatch(frames):
        raise tok.error(f"expected a whole number of frames after 'Frames:', got {echo(frames)}")
    frames_line = tok.line
    text = _header_line(tok, _FRAME_TIME, "'Frame Time: <seconds>' after 'Frames:'")
    if not _NUMBER.fullmatch(text):
        raise tok.error(f"expected a number of seconds after 'Frame Time:', got {echo(text)}")
    frame_time = float(text)
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise tok.error(f"expected a Frame Time > 0 seconds, got {echo(text)}")
    # 1 / 1e-300 is finite, and 1e300 fps makes any resampling enormous.
    limits.check("fps", 1.0 / frame_time, where=tok.where(), asked=f"Frame Time: {text} s")
    return int(frames), frame_time, frames_line


def _header_line(tok: _Tokens, pattern: re.Pattern, expected: str) -> str:
    if tok.peek() is None:
        raise tok.error(f"expected {expected}, got end of file")
    line = " ".join(tok.take_line())
    match = pattern.fullmatch(line)
    if match is None:
        raise tok.error(f"expected {expected}, got {echo(line)}")
    return match.group(1).strip()


def _parse_frames(
    data: bytes, start: int, first_line: int, n_channels: int, source: str
) -> np.ndarray:
    """MOTION numbers (F, C) from ``data[start:]``; F comes from the data, never the header."""
    if _NON_BLANK.search(data, start) is None:
        raise BVHError(
            f"{place(source, first_line - 1)}: expected frame data after "
            "'Frame Time:', got no frames (empty MOTION section)"
        )
    block = io.BytesIO(data)
    block.seek(start)
    try:
        values = _loadtxt(block)
    except ValueError as err:
        if b"\r" not in data[start:]:
            raise _frames_error(data, start, first_line, n_channels, source, err) from err
        # loadtxt reads LF and CRLF but not lone CR: normalise (a copy, so only now).
        try:
            values = _loadtxt(io.BytesIO(_lf(data[start:])))
        except ValueError as err2:
            raise _frames_error(data, start, first_line, n_channels, source, err2) from err2
    if values.shape[1] != n_channels or not np.isfinite(values).all():
        raise _frames_error(data, start, first_line, n_channels, source, None)
    return values


def _loadtxt(block: io.BytesIO) -> np.ndarray:
    return np.loadtxt(block, dtype=np.float64, comments=None, ndmin=2, encoding="latin-1")


def _lf(data: bytes) -> bytes:
    return data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")


def _frames_error(
    data: bytes, start: int, first_line: int, n_channels: int, source: str, err: Exception | None
) -> BVHError:
    """Slow path, only after the fast parse failed: the error for the first bad line."""
    frame = 0
    lines = _lf(data[start:]).decode("latin-1").split("\n")
    for line_no, line in enumerate(lines, first_line):
        words = line.split()
        if not words:
            continue
        frame += 1
        at = f"{place(source, line_no)}: expected"
        for col, word in enumerate(words, 1):
            if not (_NUMBER.fullmatch(word) and np.isfinite(float(word))):
                kind = "a finite number" if _non_finite(word) else "a number"
                return BVHError(
                    f"{at} {kind} on frame line {frame}, got {echo(word)} (value {col})"
                )
        if len(words) != n_channels:
            return BVHError(
                f"{at} {n_channels} numbers on frame line {frame} (one per "
                f"channel), got {len(words)}"
            )
    return BVHError(f"{place(source)}: cannot read the MOTION numbers: {err}")


def _non_finite(word: str) -> bool:
    """``nan``, ``inf`` and numbers too large for float64 (loadtxt reads them all)."""
    if _NUMBER.fullmatch(word):
        return not np.isfinite(float(word))
    return word.lower().lstrip("+-") in ("nan", "inf", "infinity")
