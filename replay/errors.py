"""One exception family for every stage.

Each message names the place (file, line or record), what was expected and what was
found, e.g. ``BVHError: walk.bvh:14: expected 3 numbers after OFFSET, got 2 ('0.0 1.5')``.
The command line prints the message and exits non-zero, without a traceback.

Messages stay one line of reasonable length whatever the input holds: :func:`place`
and :func:`echo` escape line breaks and control characters and cut what they show of
the input to :data:`ECHO_LIMIT` characters (with ``…``).
"""

from __future__ import annotations

import functools
import os

#: Characters of input text (a token, a line, a file name) an error message shows.
ECHO_LIMIT = 80


class ReplayError(Exception):
    """Base class of every error replay reports to a user."""


class BVHError(ReplayError):
    """A BVH file could not be read or written."""


class MotionError(ReplayError):
    """Clips cannot be combined as asked (topology, frame rate, weights ...)."""


class LogError(ReplayError):
    """A simulation log could not be read."""


class SceneError(ReplayError):
    """A scene or catalog file is invalid."""


class RenderError(ReplayError):
    """Rendering or video output failed."""


class OptionError(ReplayError):
    """A setting is out of range: a field of an options record (``RenderOptions``,
    ``SpeedThresholds``, ...), which a scene-file key or a command-line option fills.

    ``record`` and ``key`` name the field (``"RenderOptions"``, ``"quality"``) and
    ``detail`` says what was expected and what was found, so that whoever read the value
    can name its place instead: ``demo.toml: [render] quality: expected ...``.
    """

    def __init__(self, record: str, key: str, detail: str):
        self.record, self.key, self.detail = record, key, detail
        super().__init__(f"{record}.{key}: {detail}")

    def __reduce__(self):  # pickling (multiprocessing) rebuilds from the three parts
        return (type(self), (self.record, self.key, self.detail))


class LimitError(ReplayError):
    """A size the input implies is over a limit (see :mod:`replay.limits`)."""


class OutputError(ReplayError):
    """An output cannot be written where asked, or would replace what it must not."""


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (``\\n``)."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit] + "…"


def echo(value: object, limit: int = ECHO_LIMIT) -> str:
    """How a message shows a piece of input: quoted, one line, at most ``limit`` characters.

    >>> echo("0.0 1.5")
    "'0.0 1.5'"
    >>> echo("x" * 100)[-4:]
    "xx…'"
    """
    if isinstance(value, bytes):
        value = value.decode("latin-1")
    if isinstance(value, str):
        quoted = repr(value[: limit + 1])
        return quoted if len(value) <= limit else quoted[: limit + 1] + "…" + quoted[-1]
    return _cut(one_line(repr(value)), limit)


def place(path: str | os.PathLike[str] | None, line: int | None = None) -> str:
    """``'walk.bvh:14'`` style prefix for messages (file name only, not the full path).

    The name is shown on one line (control characters escaped) and cut to
    :data:`ECHO_LIMIT` characters.
    """
    if path is None:
        name = "<input>"
    else:
        name = _shown_name(
            os.fsdecode(path) if isinstance(path, bytes | os.PathLike) else str(path)
        )
    return f"{name}:{line}" if line is not None else name


@functools.lru_cache(maxsize=256)  # readers name the same file on every line they check
def _shown_name(text: str) -> str:
    name = os.path.basename(text.rstrip("/" + os.sep)) or text
    return _cut(one_line(name), ECHO_LIMIT)
