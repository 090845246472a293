"""Joining, looping and blending clips (the seams a join makes are measured in
:mod:`replay.motion.seams`).

Built on :mod:`replay.motion.kinematics`, with the same conventions: pure functions over
:class:`~replay.motion.skeleton.Clip`, vectorised over frames and joints; quaternions w-x-y-z;
world frame Y up, heading ``atan2(x, z)`` on the X-Z ground plane; lengths in the clip's
own units.

CMU's artificial T-pose frame 0 (``replay.motion.bvh.has_tpose_frame``) never reaches a seam or
a blend: :func:`join`, :func:`loop` and :func:`blend` drop it (``drop_tpose=True``), see
docs/motion.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from replay.errors import MotionError
from replay.motion import quat
from replay.motion.bvh import has_tpose_frame
from replay.motion.clips import _positive, resample, trim
from replay.motion.curves import smoothstep
from replay.motion.kinematics import heading, rest_forward, yaw_rotation
from replay.motion.skeleton import POSITION_CHANNELS, Clip, Skeleton

# Default cross-fade between joined clips, seconds: long enough for walking -> standing
# on the spot to slow down without a visible jolt (measured in docs/motion.md).
DEFAULT_TRANSITION = 1.0
# Finite-difference window for root velocities at a seam (join and seams.measure_join): a few
# frames, far shorter than a footstep, long enough to average single-frame mocap jitter.
VELOCITY_WINDOW = 0.025


# ------------------------------------------------------------------------------ loop
def loop(
    clip: Clip,
    n: int | None = None,
    *,
    duration: float | None = None,
    transition: float = DEFAULT_TRANSITION,
    drop_tpose: bool = True,
) -> Clip:
    """The clip played ``n`` times, or repeated and trimmed to ``duration`` seconds.

    Each repeat is joined with :func:`join` (root carried on, heading aligned, cross-fade
    of ``transition`` seconds), so a locomotion clip keeps travelling.
    """
    if (n is None) == (duration is None):
        raise MotionError("loop: give exactly one of n (repeats) or duration (seconds)")
    if drop_tpose and has_tpose_frame(clip):
        clip = clip[1:]
    overlap = _transition_frames(transition, clip.fps)
    if duration is not None:
        need = _positive(duration, "duration") * clip.fps + 1
        step = clip.frames - overlap
        if step < 1:
            raise MotionError(
                f"loop: transition of {overlap} frames leaves nothing of a {clip.frames}-frame clip"
            )
        n = max(1, int(np.ceil((need - clip.frames) / step)) + 1)
    try:
        repeats = int(n)  # type: ignore[arg-type]  # None is caught here too
        whole = repeats == n and repeats >= 1
    except (TypeError, ValueError):
        whole = False
    if not whole:
        raise MotionError(f"loop: n must be a whole number >= 1, got {n!r}")
    out = clip if repeats == 1 else join(*[clip] * repeats, transition=transition, drop_tpose=False)
    return out if duration is None else trim(out, 0.0, duration)


# ------------------------------------------------------------------------------ join
@dataclass(frozen=True)
class Seam:
    """Where one clip starts in a joined clip: its first frame and the cross-fade length."""

    frame: int
    transition_frames: int


def join(
    a: Clip,
    b: Clip,
    *more: Clip,
    transition: float = DEFAULT_TRANSITION,
    drop_tpose: bool = True,
    labels: Sequence[str] | None = None,
) -> Clip:
    """Clip ``b`` (then each of ``more``) after ``a``; see :func:`join_seams`."""
    return join_seams(a, b, *more, transition=transition, drop_tpose=drop_tpose, labels=labels)[0]


def join_seams(
    a: Clip,
    b: Clip,
    *more: Clip,
    transition: float = DEFAULT_TRANSITION,
    drop_tpose: bool = True,
    labels: Sequence[str] | None = None,
) -> tuple[Clip, tuple[Seam, ...]]:
    """Join clips one after another (a left fold) and say where each seam is.

    Each next clip is resampled to the first clip's fps, rotated about +Y so its heading
    continues the previous clip's, and re-based on the ground plane so its root carries
    on from the previous root with its own per-frame deltas, starting with its first
    delta (the root never stalls). Its root height is its own. Over ``transition``
    seconds the last frames of the previous clip and the first of the next overlap and
    cross-fade with a smoothstep weight: log-quaternion blend of local rotations,
    blended root velocity and height (``transition=0`` is a hard cut).

    Parameters
    ----------
    a, b, *more : Clip
        Same joint names and nesting; bone lengths may differ (``a``'s offsets are used).
    transition : float
        Cross-fade length in seconds; shortened at a seam where a clip is too short for
        it (fades never overlap; ``Seam.transition_frames`` is what was used).
    drop_tpose : bool
        Drop a CMU artificial T-pose frame 0 from every clip (``has_tpose_frame``).
    labels : sequence of str, optional
        Names for the clips in error messages (file names), default "clip 1", ...

    Returns
    -------
    joined : Clip
        At ``a``'s fps, with ``a``'s skeleton.
    seams : tuple of Seam
        One per joined clip after the first: the first joined frame it influences.
    """
    clips = _prepare([a, b, *more], drop_tpose=drop_tpose, labels=labels)
    n = _transition_frames(transition, clips[0].fps)
    out, seams, free = clips[0], [], clips[0].frames
    for i, clip in enumerate(clips[1:], start=2):
        # Fades never overlap: each uses at most the previous clip's unfaded frames
        # (keeping one) and, when another clip follows, half of this one.
        room = clip.frames - 1 if i == len(clips) else clip.frames // 2
        fade = max(0, min(n, free - 1, room))
        seams.append(Seam(out.frames - fade, fade))
        out, free = _join_two(out, clip, fade), clip.frames - fade
    return out, tuple(seams)


def _join_two(a: Clip, b: Clip, n: int) -> Clip:
    s = a.frames - n  # joined frame where b's frame 0 lands
    k = np.arange(b.frames)
    w = np.where(k < n, smoothstep((k + 1) / (n + 1)), 1.0)
    ha, hb = heading(a), heading(b, forward=rest_forward(a.skeleton))
    # Hard cut: carry on with b's own first turn, as the root carries on with its first step.
    target = ha[s] if n else ha[-1] + (hb[1] - hb[0] if b.frames > 1 else 0.0)
    turn = yaw_rotation(target - hb[0])
    rot = b.rotations.copy()
    rot[:, 0] = quat.mul(turn, rot[:, 0])
    pos = b.positions.copy()
    if n:
        pair = np.stack([a.rotations[s:], rot[:n]], axis=-2)
        rot[:n] = quat.log_blend(pair, np.stack([1 - w[:n], w[:n]], axis=-1)[:, None, :])
        pos[:n] = (1 - w[:n, None, None]) * a.positions[s:] + w[:n, None, None] * pos[:n]
    pos[:, 0] = _root_path(a, quat.apply(turn, b.root_positions), s, w)
    rotations = np.concatenate([a.rotations[:s], rot])
    positions = np.concatenate([a.positions[:s], pos])
    return _with_offsets(Clip(a.skeleton, rotations, positions, a.fps), a.skeleton)


def _root_path(a: Clip, root_b: np.ndarray, s: int, w: np.ndarray) -> np.ndarray:
    """Root positions (F_b, 3) of b's frames once joined after ``a[:s]``."""
    n = a.frames - s
    # Ground-plane steps into each of b's frames; frame 0 borrows b's first step.
    first = root_b[1] - root_b[0] if len(root_b) > 1 else np.zeros(3)
    step = np.diff(root_b, axis=0, prepend=(root_b[0] - first)[None])
    if n:
        # Blend the clips' mean velocities at the fade's edges rather than their
        # per-frame steps, so neither clip's stride-by-stride speed ripple is smeared in.
        v0 = _edge_velocity(a.root_positions[:s], -1, a.fps)
        v1 = _edge_velocity(root_b[n:], 0, a.fps)
        step[:n] = (1 - w[:n, None]) * v0 + w[:n, None] * v1
    root = np.empty_like(root_b)
    root[:, [0, 2]] = a.root_positions[s - 1, [0, 2]] + np.cumsum(step[:, [0, 2]], axis=0)
    root[:, 1] = root_b[:, 1]  # height: b's own, faded in from a's
    root[:n, 1] = (1 - w[:n]) * a.root_positions[s:, 1] + w[:n] * root_b[:n, 1]
    return root


def _edge_velocity(path, end: int, fps: float) -> np.ndarray:
    """Mean per-frame step (3,) over ``VELOCITY_WINDOW`` at the start (0) or end (-1)."""
    h = min(_window_frames(VELOCITY_WINDOW, fps), len(path) - 1)
    if h < 1:
        return np.zeros(3)
    return (path[h] - path[0]) / h if end == 0 else (path[-1] - path[-1 - h]) / h


# ----------------------------------------------------------------------------- blend
def blend(
    clips: Sequence[Clip],
    weights: np.ndarray,
    *,
    drop_tpose: bool = True,
    labels: Sequence[str] | None = None,
) -> Clip:
    """Weighted blend of time-aligned clips of one topology.

    Clips are resampled to the first clip's fps and cut to the shortest; rotations are
    blended per joint and frame in log-quaternion space (``quat.log_blend``), positions
    linearly; joints without position channels keep the first clip's offsets.

    Parameters
    ----------
    clips : sequence of Clip, length N
    weights : array_like, shape (N,) or (F, N)
        Per clip, constant or per frame of the shortest clip; >= 0, summing to > 0
        (normalised here).
    drop_tpose : bool
        Drop a CMU artificial T-pose frame 0 from every clip first.
    labels : sequence of str, optional
        Names for the clips in error messages.

    Returns
    -------
    Clip
        At the first clip's fps, with its skeleton, as long as the shortest clip.
    """
    clips = _prepare(list(clips), drop_tpose=drop_tpose, labels=labels, minimum=1)
    frames = min(c.frames for c in clips)
    w = _blend_weights(weights, len(clips), frames)
    rot = np.stack([c.rotations[:frames] for c in clips], axis=-2)  # (F, J, N, 4)
    pos = np.stack([c.positions[:frames] for c in clips], axis=-2)  # (F, J, N, 3)
    out = Clip(
        clips[0].skeleton,
        quat.log_blend(rot, w[:, None, :]),
        np.einsum("fn,fjnc->fjc", w, pos),
        clips[0].fps,
    )
    return _with_offsets(out, clips[0].skeleton)


def _blend_weights(weights, n: int, frames: int) -> np.ndarray:
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise MotionError(f"blend: weights must be numbers, got {weights!r}") from err
    if w.shape not in ((n,), (frames, n)):
        raise MotionError(
            f"blend: expected {n} weights (one per clip) or an array "
            f"({frames}, {n}), got shape {w.shape}"
        )
    if not np.all(np.isfinite(w)):
        raise MotionError("blend: weights must be finite numbers")
    if np.any(w < 0):
        raise MotionError(f"blend: weights must be >= 0, got {w.min():g}")
    total = w.sum(axis=-1, keepdims=True)
    if np.any(total <= 0):
        raise MotionError("blend: weights must not all be zero")
    return np.broadcast_to(w / total, (frames, n))


# ------------------------------------------------------------------------ validation
def _labels(labels, n: int) -> list[str]:
    return list(labels) if labels is not None else [f"clip {i + 1}" for i in range(n)]


def _prepare(clips: list[Clip], *, drop_tpose: bool, labels, minimum: int = 2) -> list[Clip]:
    """Drop T-pose frames, check topology, resample to the first clip's fps."""
    names = _labels(labels, len(clips))
    if len(clips) < minimum or len(names) != len(clips):
        raise MotionError(
            f"expected at least {minimum} clips (and one label each), got "
            f"{len(clips)} clips, {len(names)} labels"
        )
    first = clips[0].skeleton
    for clip, name in zip(clips[1:], names[1:], strict=True):
        if not first.same_topology(clip.skeleton):
            raise MotionError(
                f"{name} has a different skeleton from {names[0]}: "
                f"{_topology_diff(first, clip.skeleton)}"
            )
    if drop_tpose:
        clips = [c[1:] if c.frames > 1 and has_tpose_frame(c) else c for c in clips]
    out = [
        c if c.fps == clips[0].fps else resample(c, clips[0].fps, source=name)
        for c, name in zip(clips, names, strict=True)
    ]
    for clip, name in zip(out, names, strict=True):
        if clip.frames < 1:
            raise MotionError(f"{name} has no frames")
    return out


def _topology_diff(a: Skeleton, b: Skeleton) -> str:
    if len(a) != len(b):
        extra = sorted(set(a.names) ^ set(b.names))
        return (
            f"{len(a)} vs {len(b)} joints; joints in only one: "
            f"{', '.join(extra[:8]) or '(none: same names, other order)'}"
        )
    diff = [
        f"{x!r} vs {y!r}" if x != y else f"{x!r} (parent)"
        for x, y, pa, pb in zip(a.names, b.names, a.parents, b.parents, strict=True)
        if x != y or pa != pb
    ]
    more = f" and {len(diff) - 6} more" if len(diff) > 6 else ""
    return "joints differ: " + ", ".join(diff[:6]) + more


def _with_offsets(clip: Clip, skeleton: Skeleton) -> Clip:
    """Joints without position channels take ``skeleton``'s offsets (the first clip's)."""
    fixed = np.array(
        [not any(c in POSITION_CHANNELS for c in ch) for ch in skeleton.channels], dtype=bool
    )
    pos = clip.positions.copy()
    pos[:, fixed] = skeleton.offsets[fixed]
    return replace(clip, positions=pos)


def _window_frames(seconds: float, fps: float) -> int:
    return max(1, round(seconds * fps))


def _transition_frames(transition, fps: float) -> int:
    try:
        t = float(transition)
    except (TypeError, ValueError) as err:
        raise MotionError(f"transition must be seconds >= 0, got {transition!r}") from err
    if not (np.isfinite(t) and t >= 0):
        raise MotionError(f"transition must be seconds >= 0, got {transition!r}")
    return round(t * fps)
