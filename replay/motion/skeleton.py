"""Skeletons and clips as arrays (the motion core's data model).

Conventions (see docs/conventions.md):

* Joints are ordered parents before children; ``parents[0] == -1`` for the root.
* Quaternions are ``(..., 4)`` float64 arrays in **w, x, y, z** order, unit length.
* Local rotations ``(F, J, 4)`` rotate a joint's frame relative to its parent's.
* Local translations ``positions`` ``(F, J, 3)`` are the joint's origin in its parent's
  frame: the OFFSET for joints without position channels, the channel values for joints
  that have them (the root, usually). ``Clip.root_positions`` is ``positions[:, 0]``.
* Units are whatever the source file used (CMU: about 0.0564 m a unit) until a clip is
  scaled; world frame Y up; radians inside the code.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import MotionError

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy.

    Attributes
    ----------
    names : tuple of str, length J
    parents : ndarray of int, shape (J,)
        Parent index of each joint, -1 for the root; parents come before children.
    offsets : ndarray, shape (J, 3)
        Rest translation of each joint in its parent's frame.
    channels : tuple of tuple of str, length J
        BVH channel names per joint in file order (e.g. ``("Zrotation", "Yrotation",
        "Xrotation")``); kept so a clip can be written back with the layout it came with.
    end_sites : tuple of (int, ndarray (3,))
        End Site blocks as (parent joint index, offset).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[tuple[int, np.ndarray], ...] = field(default=())

    def __post_init__(self):
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        n = len(self.names)
        if parents.shape != (n,) or offsets.shape != (n, 3) or len(self.channels) != n:
            raise MotionError(
                f"skeleton arrays disagree: {n} names, parents {parents.shape}, "
                f"offsets {offsets.shape}, {len(self.channels)} channel lists"
            )
        if n and (
            parents[0] != -1 or np.any(parents[1:] >= np.arange(1, n)) or np.any(parents[1:] < 0)
        ):
            raise MotionError(
                "skeleton parents must list the root first (-1) and each parent before its children"
            )
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "channels", tuple(tuple(c) for c in self.channels))

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name`` (a ``MotionError`` listing the names if absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise MotionError(f"no joint named {name!r}; joints: {', '.join(self.names)}") from None

    def same_topology(self, other: Skeleton) -> bool:
        """Same joint names and nesting (bone lengths may differ)."""
        return self.names == other.names and np.array_equal(self.parents, other.parents)

    def with_offsets(self, offsets: ArrayLike) -> Skeleton:
        return replace(self, offsets=np.asarray(offsets, dtype=np.float64))


@dataclass(frozen=True, eq=False)
class Clip:
    """An animation of one skeleton.

    Attributes
    ----------
    skeleton : Skeleton
    rotations : ndarray, shape (F, J, 4)
        Local joint rotations, unit quaternions w-x-y-z.
    positions : ndarray, shape (F, J, 3)
        Local joint translations (see module docstring).
    fps : float
        Frames per second.
    """

    skeleton: Skeleton
    rotations: np.ndarray
    positions: np.ndarray
    fps: float

    def __post_init__(self):
        rotations = np.asarray(self.rotations, dtype=np.float64)
        positions = np.asarray(self.positions, dtype=np.float64)
        j = len(self.skeleton)
        if rotations.ndim != 3 or rotations.shape[1:] != (j, 4):
            raise MotionError(f"rotations must have shape (F, {j}, 4), got {rotations.shape}")
        if positions.shape != rotations.shape[:2] + (3,):
            raise MotionError(
                f"positions must have shape {rotations.shape[:2] + (3,)}, got {positions.shape}"
            )
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionError(f"fps must be a positive number, got {self.fps!r}")
        object.__setattr__(self, "rotations", rotations)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "fps", float(self.fps))

    @property
    def frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return max(self.frames - 1, 0) / self.fps

    @property
    def root_positions(self) -> np.ndarray:
        """Root translation per frame, shape (F, 3)."""
        return self.positions[:, 0]

    def __getitem__(self, frames) -> Clip:
        """Frame range as a new clip: ``clip[1:]`` drops a CMU T-pose frame 0."""
        if not isinstance(frames, slice):
            frames = np.atleast_1d(frames)
        return replace(self, rotations=self.rotations[frames], positions=self.positions[frames])
