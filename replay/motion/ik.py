"""Two-bone inverse kinematics: put the end of a hinged chain (hip-knee-ankle,
shoulder-elbow-wrist) on a goal, batched over any leading dimensions.

World frame, quaternions w-x-y-z (see :mod:`replay.motion.quat`). The hinge bends about a
given axis by the angle the triangle of the two bone lengths and the reach needs, then
the whole chain turns about its top joint by the shortest arc onto the goal, so the
chain's plane and twist change as little as possible; the end joint keeps its world
rotation (a foot stays flat, a hand stays on its palm).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from replay.motion import quat


def two_bone_ik(
    world_positions: ArrayLike,
    world_rotations: ArrayLike,
    goal: ArrayLike,
    /,
    *,
    axis: ArrayLike,
    reach: ArrayLike | None = None,
    max_reach: float = 0.9999,
) -> np.ndarray:
    """Local rotations of a chain's top, hinge and end joints that put the end at ``goal``.

    Parameters
    ----------
    world_positions : array_like, shape (..., 3, 3)
        World positions of the top (hip), hinge (knee) and end (ankle) joints.
    world_rotations : array_like, shape (..., 4, 4)
        World rotations of the top joint's parent, the top, the hinge and the end joint.
    goal : array_like, shape (..., 3)
        Where the end joint should go.
    axis : array_like, shape (..., 3), keyword-only
        Hinge axis in the world frame: a positive turn about it bends the hinge further.
    reach : array_like, shape (...), optional, keyword-only
        Distance from the top joint to the end wanted (for callers that damp or limit
        it); by default ``|goal - top|`` clipped to what the bones can reach.
    max_reach : float, keyword-only
        Longest default reach as a share of the straight chain: near a straight hinge the
        angle is ill-conditioned.

    Returns
    -------
    ndarray, shape (..., 3, 4)
        New local rotations of the top, hinge and end joints (the end's world rotation
        kept).

    A straight leg (hip 1 m up, knee 0.5 m, ankle on the ground) reaching half a metre
    forward and up: the knee bends 90 degrees, the hip stays, the foot turns back level.

    >>> positions = np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])
    >>> local = two_bone_ik(positions, quat.identity(4), [0.0, 0.5, 0.5], axis=[-1.0, 0, 0])
    >>> np.round(np.degrees(quat.angle(local)), 6)
    array([ 0., 90., 90.])
    """
    pos = np.asarray(world_positions, dtype=np.float64)
    rot = np.asarray(world_rotations, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    top, mid, end = pos[..., 0, :], pos[..., 1, :], pos[..., 2, :]
    g_parent, g_top, g_mid, g_end = (rot[..., k, :] for k in range(4))
    upper, lower = mid - top, end - mid
    l1 = np.linalg.norm(upper, axis=-1)
    l2 = np.linalg.norm(lower, axis=-1)
    if reach is None:
        shortest = np.abs(l1 - l2) + 1e-6 * (l1 + l2)
        reach = np.clip(np.linalg.norm(goal - top, axis=-1), shortest, (l1 + l2) * max_reach)
    cos_now = np.clip(np.sum(upper * lower, axis=-1) / (l1 * l2), -1.0, 1.0)
    cos_want = np.clip((np.square(reach) - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    bend = np.arccos(cos_want) - np.arccos(cos_now)
    hinge_axis = np.asarray(axis, dtype=np.float64)
    hinge_axis = hinge_axis / np.maximum(np.linalg.norm(hinge_axis, axis=-1, keepdims=True), 1e-12)
    r_mid = quat.exp(hinge_axis * (0.5 * bend)[..., None])
    bent_end = mid + quat.apply(r_mid, lower)
    r_top = quat.between(bent_end - top, goal - top)
    new_top = quat.mul(r_top, g_top)
    new_mid = quat.mul(r_top, quat.mul(r_mid, g_mid))
    local = np.stack(
        [
            quat.mul(quat.inv(g_parent), new_top),
            quat.mul(quat.inv(new_top), new_mid),
            quat.mul(quat.inv(new_mid), g_end),
        ],
        axis=-2,
    )
    return quat.normalize(local)
