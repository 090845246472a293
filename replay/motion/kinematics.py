"""Kinematics: forward kinematics, the rest pose, heading and yaw, height and units,
angular velocity.

Pure functions over :class:`~replay.motion.skeleton.Clip` and plain arrays, vectorised over
frames, joints and any leading batch dimensions (no Python loop over frames or joints;
forward kinematics loops over skeleton depth levels only). Clip operations build on
these in :mod:`replay.motion.clips`, joins in :mod:`replay.motion.joins` and seam
metrics in :mod:`replay.motion.seams`.

Conventions: quaternions w-x-y-z ``(..., 4)``; world frame Y up, the ground plane is X-Z;
the heading (facing) of a pose is the yaw of the root's forward axis projected on X-Z,
``atan2(x, z)``, so 0 faces +Z and a rotation about +Y by ``a`` adds ``a``. Lengths are in
the clip's own units (CMU: about 0.0564 m a unit) unless a name says ``_m``.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import MotionError
from replay.motion import quat
from replay.motion.skeleton import Clip, Skeleton

# Metres per file unit, tried in turn by detect_units; "cmu" is CMU's (1 / 0.45) inch.
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048, "cmu": 2.54 / 45.0}
HUMAN_HEIGHT_M = (1.0, 2.3)  # plausible rest-pose heights (children to very tall adults)
_TYPICAL_HEIGHT_M = 1.7


# ----------------------------------------------------------------- forward kinematics
@lru_cache(maxsize=64)
def _levels(parents: tuple[int, ...]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """(joints, their parents) per depth level below the roots."""
    depth = np.zeros(len(parents), dtype=np.int64)
    for j, p in enumerate(parents):  # parents come before children: one pass suffices
        depth[j] = 0 if p < 0 else depth[p] + 1
    par = np.asarray(parents, dtype=np.int64)
    # One stable sort, then a slice per level: linear in J for a chain as for a bush.
    order = np.argsort(depth, kind="stable")
    bounds = np.searchsorted(depth[order], np.arange(1, depth.max(initial=0) + 2))
    return tuple((order[a:b], par[order[a:b]]) for a, b in itertools.pairwise(bounds) if b > a)


def forward_kinematics(
    parents: ArrayLike, rotations: ArrayLike, positions: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Global joint rotations and positions from local ones.

    Parameters
    ----------
    parents : array_like of int, shape (J,)
        Parent index per joint, -1 for a root; parents before children.
    rotations : array_like, shape (..., J, 4)
        Local rotations (w-x-y-z) relative to the parent.
    positions : array_like, shape (..., J, 3)
        Local translations in the parent's frame (a root's is in the world frame).
        Leading dimensions broadcast against those of ``rotations``.

    Returns
    -------
    global_rotations : ndarray, shape (..., J, 4)
    global_positions : ndarray, shape (..., J, 3)
    """
    parents = tuple(int(p) for p in np.asarray(parents).ravel())
    rot = np.asarray(rotations, dtype=np.float64)
    pos = np.asarray(positions, dtype=np.float64)
    j = len(parents)
    if rot.shape[-2:] != (j, 4) or pos.shape[-2:] != (j, 3):
        raise MotionError(
            f"forward_kinematics: expected rotations (..., {j}, 4) and "
            f"positions (..., {j}, 3), got {rot.shape} and {pos.shape}"
        )
    batch = np.broadcast_shapes(rot.shape[:-2], pos.shape[:-2])
    grot = np.array(np.broadcast_to(rot, batch + (j, 4)))
    gpos = np.array(np.broadcast_to(pos, batch + (j, 3)))
    # Each level reads only finished parents, so in-place updates are safe.
    for idx, par in _levels(parents):
        parent_rot = grot[..., par, :]
        gpos[..., idx, :] = gpos[..., par, :] + quat.apply(parent_rot, gpos[..., idx, :])
        grot[..., idx, :] = quat.mul(parent_rot, grot[..., idx, :])
    return grot, gpos


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """Rest-pose joint and End Site positions, shape (J + E, 3), root at the origin."""
    j = len(skeleton)
    _, gpos = forward_kinematics(skeleton.parents, quat.identity(j), skeleton.offsets)
    gpos[..., :] -= gpos[0]
    ends = [gpos[p] + off for p, off in skeleton.end_sites]
    return np.concatenate([gpos, np.reshape(ends, (-1, 3))])


def global_positions(clip: Clip) -> np.ndarray:
    """World joint positions of every frame, shape (F, J, 3)."""
    return forward_kinematics(clip.skeleton.parents, clip.rotations, clip.positions)[1]


# ------------------------------------------------------------------- heading, height
# Left/right markers in joint names. Words and separated letters always count; a
# capital-led letter (LFoot, lFoot) counts before another capital; a bare lowercase
# letter (lhand) only where the mirrored name exists, so lowerback is not a left joint.
_SEP = r"[\s_.\-]"
_SIDE_FORMS = (
    re.compile(rf"^(?P<side>left|right){_SEP}*(?P<rest>.+)$", re.IGNORECASE),
    re.compile(rf"^(?P<rest>.+?)(?:{_SEP}+(?P<side>(?i:left|right))|(?P<camel>Left|Right))$"),
    re.compile(rf"^(?P<side>[lr]){_SEP}+(?P<rest>.+)$", re.IGNORECASE),
    re.compile(rf"^(?P<rest>.+?){_SEP}+(?P<side>[lr])$", re.IGNORECASE),
    re.compile(r"^(?P<side>[LlRr])(?P<rest>[A-Z].*)$"),
)
_BARE_SIDE = re.compile(r"^(?P<side>[lr])(?P<rest>[a-z].*)$", re.IGNORECASE)


def _side_key(name: str) -> tuple[str, str] | None:
    base = re.split(r"[:|]", name)[-1]  # namespaces: mixamorig:LeftFoot, rig|L_foot
    for form in _SIDE_FORMS:
        m = form.match(base)
        if m:
            word = m.group("side") or m.groupdict().get("camel") or ""
            rest = re.sub(_SEP, "", m.group("rest")).lower()
            if word and rest:
                return word[0].lower(), rest
    return None


def joint_sides(names: Sequence[str]) -> list[tuple[str, str] | None]:
    """Body side of each joint from its name: ``("l" or "r", key)`` or None.

    ``key`` is the name without its side marker, lower case and without separators,
    so that the two sides of one joint share it (``LeftArm`` and ``RightArm`` give
    ``("l", "arm")`` and ``("r", "arm")``). Recognised: ``LeftFoot`` / ``left_foot`` /
    ``Left Foot``, ``FootLeft`` / ``foot_left``, ``L_Foot`` / ``l.foot``, ``Foot_L`` /
    ``foot.l``, ``LFoot`` / ``lFoot`` (a side letter before a capital), and ``lfoot`` /
    ``rfoot`` (a bare side letter) where the mirrored name is also a joint; a namespace
    (``mixamorig:``) is ignored.

    >>> joint_sides(["Hips", "LFoot", "RFoot", "foot_l", "lowerback", "lhand", "rhand"])
    [None, ('l', 'foot'), ('r', 'foot'), ('l', 'foot'), None, ('l', 'hand'), ('r', 'hand')]
    """
    names = list(names)
    out = [_side_key(n) for n in names]
    bare = {}
    for i, name in enumerate(names):
        m = _BARE_SIDE.match(re.split(r"[:|]", name)[-1])
        if out[i] is None and m:
            bare[i] = (m.group("side").lower(), m.group("rest").lower())
    keys = set(bare.values())
    for i, (side, rest) in bare.items():
        if ({"l": "r", "r": "l"}[side], rest) in keys:
            out[i] = (side, re.sub(_SEP, "", rest))
    return out


def rest_forward(skeleton: Skeleton) -> np.ndarray:
    """Forward axis of the rest pose in the root's frame, unit, horizontal, shape (3,).

    Found from left/right joint pairs (:func:`joint_sides`: ``LeftArm``/``RightArm``,
    ``LHipJoint``/``RHipJoint``): forward = (left - right) x up. Falls back to +Z (the
    BVH and CMU convention) when the names give no usable pair.
    """
    keys = {side: i for i, side in enumerate(joint_sides(skeleton.names)) if side}
    rest = rest_positions(skeleton)
    pairs = [(keys[k], keys[("r", k[1])]) for k in keys if k[0] == "l" and ("r", k[1]) in keys]
    left = sum((rest[li] - rest[ri] for li, ri in pairs), np.zeros(3))
    forward = np.cross(left, [0.0, 1.0, 0.0])
    forward[1] = 0.0
    norm = np.linalg.norm(forward)
    return forward / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])


def heading(clip: Clip, *, forward: ArrayLike | None = None) -> np.ndarray:
    """Yaw of the root's forward axis on the ground plane per frame, radians, shape (F,).

    ``forward`` (3,) overrides :func:`rest_forward`. Values are unwrapped along time.
    """
    fwd = rest_forward(clip.skeleton) if forward is None else np.asarray(forward, float)
    f = quat.apply(clip.rotations[:, 0], fwd)
    return np.unwrap(np.arctan2(f[:, 0], f[:, 2]))


def yaw_rotation(angle: ArrayLike) -> np.ndarray:
    """Rotation about +Y by ``angle`` radians, shape (..., 4)."""
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, np.sin(half), zero], axis=-1)


def rest_height(skeleton: Skeleton) -> float:
    """Rest-pose height in file units: vertical extent of joints and End Sites.

    A rest pose that is wider than twice its height is taken to be lying along another
    axis (a Z-up rig); its largest extent is used instead (arm span ~ height).
    """
    extent = np.ptp(rest_positions(skeleton), axis=0)
    return float(extent[1] if extent[1] >= 0.5 * extent.max() else extent.max())


def detect_units(height: float) -> tuple[str, float] | None:
    """``(unit name, metres per unit)`` making ``height`` a plausible human, or None.

    Tries the scales in ``UNIT_SCALES``; of those putting the height within
    ``HUMAN_HEIGHT_M`` the one closest (in ratio) to 1.7 m wins.
    """
    fits = [
        (abs(np.log(height * s / _TYPICAL_HEIGHT_M)), name, s)
        for name, s in UNIT_SCALES.items()
        if height > 0 and HUMAN_HEIGHT_M[0] <= height * s <= HUMAN_HEIGHT_M[1]
    ]
    return min(fits)[1:] if fits else None


# ------------------------------------------------------------------ angular velocity
def angular_velocity(local_rotations: ArrayLike, /, *, fps: float) -> np.ndarray:
    """Local angular velocity into each frame, rad/s in each joint's own frame.

    ``w(i) = 2 log(q(i-1)⁻¹ q(i)) fps`` after making the series sign-continuous.

    Parameters
    ----------
    local_rotations : array_like, shape (F, ..., 4)
        Rotations over frames (axis 0), any batch after it (agents, joints).
    fps : float, keyword-only
        Frames per second.

    Returns
    -------
    ndarray, shape (F - 1, ..., 3)
    """
    q = quat.unroll(local_rotations, axis=0)
    return 2.0 * quat.log(quat.mul(quat.inv(q[:-1]), q[1:])) * fps
