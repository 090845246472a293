"""One exception family for every stage.

Each message names the place (file, line or record), what was expected and what was
found, e.g. ``BVHError: walk.bvh:14: expected 3 numbers after OFFSET, got 2 ('0.0 1.5')``.
The command line prints the message and exits non-zero, without a traceback.
"""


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


def place(path, line=None) -> str:
    """``'walk.bvh:14'`` style prefix for messages (file name only, not the full path)."""
    from pathlib import Path

    name = Path(path).name if path is not None else "<input>"
    return f"{name}:{line}" if line is not None else name
