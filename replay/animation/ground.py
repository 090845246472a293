"""Ground contact: no part of a body below the floor, whatever the motion or the blend.

A body is a set of *probes*: points of its surface, each rigid with one joint (the
convex hull of the surface points its heaviest skin weight binds to that joint: the
lowest point of a rigid part, in any orientation, is a hull vertex). At each frame the
animator raises the root by as much as the lowest probe lies below the agent's floor,
and by nothing where none does. It is a function of the frame's pose alone, so windows
stay exact; the raise is continuous wherever the pose is (a maximum of continuous
functions), so it adds no jump. Crawls that put hands and shins through the floor,
blends between a crawl's low hips and a standing leg, all get the same treatment: the
class of fault, not its instances.

Conventions: world frame Y up, metres; quaternions w-x-y-z; in the rest pose every
joint's world rotation is the identity (as the avatar stage builds its bodies).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True, eq=False)
class Body:
    """``joints`` (P,) the joint each probe rides with, sorted; ``offsets`` (P, 3) the
    probe in that joint's frame (metres)."""

    joints: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return self.joints.shape[0]

    @property
    def groups(self) -> np.ndarray:
        """The joints that carry probes."""
        return np.unique(self.joints)

    @property
    def bounds(self) -> list[tuple[int, int]]:
        """(start, stop) of each of ``groups``' probes in the arrays."""
        starts = np.searchsorted(self.joints, self.groups)
        stops = np.searchsorted(self.joints, self.groups, side="right")
        return list(zip(starts.tolist(), stops.tolist(), strict=True))


def body_from_mesh(vertices: ArrayLike, heaviest: ArrayLike, rest_joints: ArrayLike) -> Body:
    """The probes of a skinned mesh: rest ``vertices`` (V, 3), the ``heaviest`` (V,)
    joint of each, and the joints' rest positions ``rest_joints`` (J, 3)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    heaviest = np.asarray(heaviest, dtype=np.int64)
    rest = np.asarray(rest_joints, dtype=np.float64)
    from scipy.spatial import ConvexHull, QhullError  # here: scipy costs the CLI's start-up

    joints, offsets = [], []
    for j in np.unique(heaviest):
        mine = vertices[heaviest == j]
        keep = mine
        if len(mine) > 4:
            try:
                keep = mine[ConvexHull(mine).vertices]
            except QhullError:  # flat or degenerate: keep every point
                keep = mine
        joints.append(np.full(len(keep), j))
        offsets.append(keep - rest[j])
    return Body(np.concatenate(joints), np.concatenate(offsets))


def lowest(body: Body, rotations: ArrayLike, positions: ArrayLike) -> np.ndarray:
    """Height (...,) of the lowest probe for world joint rotations (..., J, 4) and
    positions (..., J, 3)."""
    q = np.asarray(rotations)
    w, x, y, z = np.moveaxis(q, -1, 0)
    # The y row of every joint's rotation matrix: a probe's height is row . offset.
    row = np.stack([2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)], -1)
    heights = np.asarray(positions)[..., 1]
    out = np.full(q.shape[:-2], np.inf)
    for j, (start, stop) in zip(body.groups, body.bounds, strict=True):
        lows = (row[..., j, :] @ body.offsets[start:stop].T).min(axis=-1) + heights[..., j]
        out = np.minimum(out, lows)
    return out


def lift(body: Body, rotations: ArrayLike, positions: ArrayLike, floor: ArrayLike) -> np.ndarray:
    """Metres (...,) to raise a pose so that no probe is below ``floor`` (...,)."""
    return np.maximum(np.asarray(floor) - lowest(body, rotations, positions), 0.0)
