"""Clip operations: resampling, trimming, retargeting by joint name, loop cuts and
splitting the root's travel from the pose.

Pure functions over :class:`~replay.motion.skeleton.Clip`, vectorised over frames and
joints, with the conventions of :mod:`replay.motion.kinematics` (quaternions w-x-y-z, Y up,
heading ``atan2(x, z)`` on the X-Z ground plane, lengths in the clip's own units unless
a name says ``_m``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from replay import limits
from replay.errors import MotionError
from replay.motion import kinematics, quat
from replay.motion.skeleton import Clip, Skeleton


# ------------------------------------------------------------------ resample, trim
def resample(clip: Clip, fps: float, *, source: str = "clip") -> Clip:
    """The clip sampled at ``fps``: slerp for rotations, linear for translations.

    Frames are taken at ``k / fps`` from 0 up to the clip's duration (the last source
    frame is kept only if it falls on the new grid). The rate and the frame count are
    checked against the ``fps`` and ``frames`` limits (:mod:`replay.limits`) first;
    ``source`` names the clip there.
    """
    fps = _positive(fps, "fps")
    limits.check("fps", fps, where=source, asked="resampling rate")
    if clip.frames < 2 or fps == clip.fps:
        return replace(clip, fps=fps)
    size = np.floor(clip.duration * fps + 1e-6) + 1  # a float: it cannot overflow
    limits.check(
        "frames",
        size,
        where=source,
        asked=f"{limits.count(clip.duration)} s at {limits.count(fps)} fps",
    )
    n = int(size)
    u = np.arange(n) * (clip.fps / fps)
    i0 = np.minimum(np.floor(u + 1e-9).astype(np.int64), clip.frames - 1)
    i1 = np.minimum(i0 + 1, clip.frames - 1)
    t = np.clip(u - i0, 0.0, 1.0)
    rot = quat.slerp(clip.rotations[i0], clip.rotations[i1], t[:, None])
    pos = clip.positions[i0] + t[:, None, None] * (clip.positions[i1] - clip.positions[i0])
    return Clip(clip.skeleton, rot, pos, fps)


def trim(clip: Clip, start_s: float = 0.0, end_s: float | None = None) -> Clip:
    """Frames whose times lie in ``[start_s, end_s]`` seconds (``end_s=None``: to the end)."""
    end_s = clip.duration if end_s is None else float(end_s)
    tol = 1e-6
    if not (-tol <= start_s <= end_s <= clip.duration + tol):
        raise MotionError(
            f"trim: need 0 <= start <= end <= {clip.duration:.4g} s (the "
            f"clip's duration), got start {start_s:.4g} s, end {end_s:.4g} s"
        )
    i0 = int(np.ceil(start_s * clip.fps - tol))
    i1 = int(np.floor(end_s * clip.fps + tol))
    return clip[i0 : i1 + 1]


# ------------------------------------------------------------------------ validation
def _positive(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise MotionError(f"{what} must be a positive number, got {value!r}") from err
    if not (np.isfinite(v) and v > 0):
        raise MotionError(f"{what} must be a positive number, got {value!r}")
    return v


# ------------------------------------------------------------------ retarget, loops
@dataclass(frozen=True, eq=False)
class JointMap:
    """How the joints of a source skeleton map by name onto a target skeleton.

    Attributes
    ----------
    source_index : ndarray of int, shape (J_target,)
        Index of each target joint's namesake in the source, -1 where it has none.
    at_rest : tuple of str
        Target joints the source lacks: they keep their rest rotation.
    dropped : tuple of str
        Source joints the target lacks: their rotations are left out.
    root_scale : float
        Factor on the root's translation: target leg length over source leg length
        (in target units).
    """

    source_index: np.ndarray
    at_rest: tuple[str, ...]
    dropped: tuple[str, ...]
    root_scale: float

    @property
    def matched(self) -> int:
        return int(np.sum(self.source_index >= 0))

    def describe(self) -> str:
        """One line: what matched, what stays at rest, what was dropped, the root scale."""

        def names(what):
            return ", ".join(what[:6]) + (f" and {len(what) - 6} more" if len(what) > 6 else "")

        parts = [f"{self.matched} of {len(self.source_index)} joints matched"]
        if self.at_rest:
            parts.append(f"at rest: {names(self.at_rest)}")
        if self.dropped:
            parts.append(f"dropped: {names(self.dropped)}")
        parts.append(f"root scaled x{self.root_scale:.3f} (leg length)")
        return "; ".join(parts)


def map_joints(source: Skeleton, target: Skeleton, /, *, units: float = 1.0) -> JointMap:
    """Map ``source``'s joints onto ``target``'s by name (see :class:`JointMap`).

    Only leaves may differ: the roots must share a name, every matched joint must hang
    from the namesake of its parent (or both from unmatched joints), and a joint without
    a namesake must have none below it, because a local rotation copied under another
    parent would point its bone elsewhere. ``units`` is target units per source unit.
    """
    if source.names[0] != target.names[0]:
        raise MotionError(
            f"root joint {source.names[0]!r} does not match the skeleton's {target.names[0]!r}"
        )
    index = {n: i for i, n in enumerate(source.names)}
    mapped = np.array([index.get(n, -1) for n in target.names], dtype=np.int64)
    if np.mean(mapped >= 0) < 0.5:
        raise MotionError(
            f"only {int(np.sum(mapped >= 0))} of {len(target)} joints found by name "
            f"(joints: {', '.join(target.names[:8])} ...)"
        )
    for j in np.flatnonzero(mapped >= 0)[1:]:
        parent = int(target.parents[j])
        if mapped[parent] < 0 or source.parents[mapped[j]] != mapped[parent]:
            raise MotionError(
                f"joint {target.names[j]!r} hangs from {target.names[parent]!r} in one "
                f"skeleton and from {source.names[source.parents[mapped[j]]]!r} in the "
                f"other; only leaf joints may differ"
            )
    known = set(source.names) & set(target.names)
    at_rest = tuple(n for n in target.names if n not in known)
    dropped = tuple(n for n in source.names if n not in known)
    scale = _leg_length(target) / (_leg_length(source) * units)
    return JointMap(mapped, at_rest, dropped, float(scale))


def retarget(
    clip: Clip, skeleton: Skeleton, /, *, units: float = 1.0, joint_map: JointMap | None = None
) -> Clip:
    """``clip`` on ``skeleton`` by joint name: local rotations copied, the root's
    translation converted by ``units`` (skeleton units per clip unit) and scaled by the
    ratio of leg lengths; every other joint takes ``skeleton``'s offsets.

    Joints the clip lacks keep their rest rotation (identity); joints only the clip has
    are dropped (:func:`map_joints`, which ``joint_map`` may give already).
    """
    m = map_joints(clip.skeleton, skeleton, units=units) if joint_map is None else joint_map
    have = m.source_index >= 0
    rotations = quat.identity((clip.frames, len(skeleton)))
    rotations[:, have] = clip.rotations[:, m.source_index[have]]
    positions = np.broadcast_to(skeleton.offsets, (clip.frames,) + skeleton.offsets.shape).copy()
    positions[:, 0] = clip.positions[:, 0] * units * m.root_scale
    return Clip(skeleton, rotations, positions, clip.fps)


def _leg_length(skeleton: Skeleton) -> float:
    """Root height above the lowest joint in the rest pose (a leg length stand-in)."""
    rest = kinematics.rest_positions(skeleton)[: len(skeleton)]
    return float(max(rest[0, 1] - rest[:, 1].min(), 1e-9))


def _pose_features(clip: Clip) -> np.ndarray:
    """Per-frame pose vector: heading-free joint rotations plus their velocities."""
    yaw = kinematics.yaw_rotation(-kinematics.heading(clip))
    rot = clip.rotations.copy()
    rot[:, 0] = quat.mul(yaw, rot[:, 0])
    rot = quat.unroll(rot, axis=0)
    vel = np.gradient(rot, axis=0) * clip.fps * 0.1  # 0.1 s of velocity ~ one pose unit
    return np.concatenate([rot.reshape(clip.frames, -1), vel.reshape(clip.frames, -1)], 1)


def cut_loop(
    clip: Clip, /, *, min_seconds: float = 0.6
) -> tuple[Clip, np.ndarray, tuple[int, int], float]:
    """The best loop ``clip[i:j]`` (frame j ~ frame i) with its seam error spread out.

    The pair (i, j) minimises the pose distance (joint rotations and their velocities,
    heading removed) with ``j - i >= min_seconds``. The rotation still separating frame j
    from frame i is spread linearly over the loop in log space, and so is the root
    height's difference, so the loop closes exactly. Returns the loop, the root's
    advance over one period (frame j - frame i, shape (3,)), (i, j) and the largest joint
    angle that was closed, in degrees.
    """
    f = _pose_features(clip)
    gap = max(2, round(min_seconds * clip.fps))
    if clip.frames <= gap + 1:
        raise MotionError(
            f"cut_loop: a loop needs more than {min_seconds} s of frames, "
            f"the clip has {clip.duration:.2f} s"
        )
    sq = np.sum(f * f, axis=1)
    dist = sq[:, None] + sq[None, :] - 2.0 * f @ f.T
    i_idx, j_idx = np.indices(dist.shape)
    dist[j_idx - i_idx < gap] = np.inf
    i, j = (int(k) for k in np.unravel_index(np.argmin(dist), dist.shape))
    part = clip[i:j]
    close = quat.mul(quat.inv(clip.rotations[j]), clip.rotations[i])  # (J, 4)
    ramp = np.arange(part.frames) / part.frames
    rotations = quat.mul(part.rotations, quat.exp(ramp[:, None, None] * quat.log(close)))
    positions = part.positions.copy()
    advance = clip.positions[j, 0] - clip.positions[i, 0]
    positions[:, 0, 1] -= ramp * advance[1]
    advance[1] = 0.0
    error = float(np.degrees(quat.angle(close)).max())
    return Clip(clip.skeleton, rotations, positions, clip.fps), advance, (i, j), error


def split_root(
    clip: Clip, *, travel: bool, advance: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Heading-free rotations, root height, sway about the travel line, forward speed.

    ``advance`` (3,) is a loop's root advance per period (from :func:`cut_loop`); without
    it the line is a least-squares fit. The sway is centred so that the root's mean
    position is on the line, which the animator puts on the simulated path.
    """
    root = clip.root_positions
    xz = root[:, [0, 2]]
    t = np.arange(clip.frames) / clip.fps
    if advance is not None:
        velocity = np.asarray(advance, dtype=np.float64)[[0, 2]] * clip.fps / clip.frames
    else:
        velocity = np.polyfit(t, xz, 1)[0]
    speed = float(np.hypot(*velocity))
    # The reference is the mean facing, also for travelling motions: the animator moves
    # the root along the agent's heading, so the body faces where the agent goes. (CMU
    # 02_01 walks 3.4 deg off its facing; its feet then drift sideways by ~7 cm/s.)
    h = kinematics.heading(clip)
    ref = float(np.arctan2(np.mean(np.sin(h)), np.mean(np.cos(h))))
    d = xz - t[:, None] * velocity
    d -= d.mean(axis=0)
    c, s = np.cos(ref), np.sin(ref)
    # Express the offset in the motion's own frame (rotate by -ref about +Y).
    sway = np.stack([d[:, 0] * c - d[:, 1] * s, d[:, 0] * s + d[:, 1] * c], axis=-1)
    rotations = clip.rotations.copy()
    rotations[:, 0] = quat.mul(kinematics.yaw_rotation(-ref), rotations[:, 0])
    return rotations, root[:, 1].copy(), sway, speed if travel else 0.0
