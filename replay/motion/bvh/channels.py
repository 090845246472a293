"""BVH channel values to and from clips: Euler angles in degrees <-> quaternions.

The channel layout and angle conventions are those of :mod:`replay.motion.bvh` (docs/bvh.md):
each joint keeps its own channel subset and order, ``"Zrotation Xrotation Yrotation"``
means R = Rz · Rx · Ry (intrinsic, order ``"ZXY"``), missing rotation channels are 0°
and missing position axes keep the OFFSET value. Channel arrays are (F, C) in file
order. :mod:`replay.motion.bvh` (reading) and :mod:`replay.motion.bvh.writer` (writing) both use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import BVHError
from replay.motion import quat
from replay.motion.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Clip, Skeleton


@dataclass(frozen=True)
class _Layout:
    """Where each channel of a skeleton goes, as index arrays (built once per call)."""

    n_channels: int
    pos_joint: np.ndarray  # (P,) joint of each position channel
    pos_axis: np.ndarray  # (P,) axis 0-2
    pos_col: np.ndarray  # (P,) column in the (F, C) channel array
    # order -> (joints (G,), columns (G, 3) with -1 for a missing rotation channel)
    groups: dict[str, tuple[np.ndarray, np.ndarray]]


def _layout(skeleton: Skeleton) -> _Layout:
    pos: list[tuple[int, int, int]] = []  # (joint, axis, column)
    groups: dict[str, list[tuple[int, list[int]]]] = {}  # order -> (joint, columns)
    col = 0
    for j, chans in enumerate(skeleton.channels):
        axes, cols = [], []
        for name in chans:
            if name in POSITION_CHANNELS:
                pos.append((j, POSITION_CHANNELS.index(name), col))
            else:
                axes.append(name[0])
                cols.append(col)
            col += 1
        if axes:
            # Missing rotation axes go last with angle 0, so they leave R unchanged.
            order = "".join(axes) + "".join(a for a in "XYZ" if a not in axes)
            groups.setdefault(order, []).append((j, cols + [-1] * (3 - len(cols))))
    pos_arr = np.array(pos, dtype=np.int64).reshape(-1, 3)
    return _Layout(
        col,
        pos_arr[:, 0],
        pos_arr[:, 1],
        pos_arr[:, 2],
        {
            order: (np.array([j for j, _ in g]), np.array([c for _, c in g]))
            for order, g in groups.items()
        },
    )


def clip_from_channels(skeleton: Skeleton, channels: ArrayLike, fps: float) -> Clip:
    """Build a clip from raw BVH channel values.

    Parameters
    ----------
    skeleton : Skeleton
    channels : array_like, shape (F, C)
        Channel values in file order, angles in degrees.
    fps : float
    """
    values = np.asarray(channels, dtype=np.float64)
    lay = _layout(skeleton)
    if values.ndim != 2 or values.shape[1] != lay.n_channels:
        raise BVHError(f"expected channels of shape (F, {lay.n_channels}), got {values.shape}")
    n, n_joints = len(values), len(skeleton)
    positions = np.repeat(skeleton.offsets[None], n, axis=0)
    positions[:, lay.pos_joint, lay.pos_axis] = values[:, lay.pos_col]
    if any((cols < 0).any() for _, cols in lay.groups.values()):
        # A zero column stands in for missing rotation channels (index -1 picks it).
        values = np.concatenate([values, np.zeros((n, 1))], axis=1)
    if len(lay.groups) == 1 and len(next(iter(lay.groups.values()))[0]) == n_joints:
        # Every joint rotates in the same order (most files): no scatter copy.
        ((order, (_, cols)),) = lay.groups.items()
        return Clip(skeleton, quat.from_euler(values[:, cols], order, degrees=True), positions, fps)
    rotations = np.zeros((n, n_joints, 4))
    rotations[..., 0] = 1.0
    for order, (joints, cols) in lay.groups.items():
        rotations[:, joints] = quat.from_euler(values[:, cols], order, degrees=True)
    return Clip(skeleton, rotations, positions, fps)


def channels_from_clip(clip: Clip) -> np.ndarray:
    """Channel values (F, C) of a clip in its skeleton's layout, the inverse of
    :func:`clip_from_channels` (angles in degrees, continuous from frame to frame)."""
    lay = _layout(clip.skeleton)
    values = np.zeros((clip.frames, lay.n_channels + 1))
    values[:, lay.pos_col] = clip.positions[:, lay.pos_joint, lay.pos_axis]
    for order, (joints, cols) in lay.groups.items():
        euler = quat.to_euler(clip.rotations[:, joints], order, degrees=True)
        full = np.asarray(np.all(cols >= 0, axis=1))
        euler = np.where(full[:, None], _continuous_branch(euler), _zero_last_branch(euler))
        values[:, cols] = np.unwrap(euler, period=360.0, axis=0)
    return values[:, :-1]


def _wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def _other_branch(euler):
    """The second Euler triple of the same rotation: (a + 180, 180 - b, c + 180)."""
    return np.stack([euler[..., 0] + 180.0, 180.0 - euler[..., 1], euler[..., 2] + 180.0], axis=-1)


def _continuous_branch(euler):
    """Per frame, the Euler branch that continues the previous frame's.

    The canonical branch (middle angle within ±90°) is kept unless it flips: a step that
    jumps by a half turn in the first and last angle (summed steps over 270°) where the
    other branch moves less than 90°. Anything else (a T-pose frame 0, noisy finger data)
    stays canonical, so values within ±90° come back as the file had them. Whether to
    switch between frames t and t+1 does not depend on the branch frame t took (the step
    sizes are symmetric), so the choice is a cumulative parity: no loop over frames.
    """
    other = _other_branch(euler)
    stay = np.abs(_wrap(np.diff(euler, axis=0))).sum(axis=-1)
    switch = np.abs(_wrap(other[1:] - euler[:-1])).sum(axis=-1)
    flips = np.cumsum((switch < 90.0) & (stay > 270.0), axis=0) % 2 == 1
    flips = np.concatenate([np.zeros((1,) + flips.shape[1:], dtype=bool), flips], axis=0)
    return np.where(flips[..., None], other, euler)


def _zero_last_branch(euler):
    """For joints with fewer than 3 rotation channels: the branch whose unwritten last
    angle is 0 (the canonical one may put 180 there)."""
    return np.where(np.abs(_wrap(euler[..., 2:])) > 90.0, _other_branch(euler), euler)


def has_tpose_frame(clip: Clip, *, min_change_deg: float = 20.0) -> bool:
    """Whether frame 0 is an artificial pose (CMU conversions add an integer T-pose).

    True when every rotation channel of frame 0 is a whole number of degrees, frame 1's
    are not all whole, and some joint turns by more than ``min_change_deg`` between
    frames 0 and 1 (real capture at 30-120 fps moves far less).
    """
    if clip.frames < 2:
        return False
    angles = channels_from_clip(clip[:2])
    rot_cols = [
        c for c, name in enumerate(_flat_channels(clip.skeleton)) if name in ROTATION_CHANNELS
    ]
    if not rot_cols:
        return False
    frac = np.abs(angles[:, rot_cols] - np.round(angles[:, rot_cols]))
    whole = frac.max(axis=1) < 1e-6
    change = np.degrees(quat.angle_between(clip.rotations[0], clip.rotations[1])).max()
    return bool(whole[0] and not whole[1] and change > min_change_deg)


def _flat_channels(skeleton: Skeleton) -> list[str]:
    return [name for chans in skeleton.channels for name in chans]
