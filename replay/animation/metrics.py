"""Motion-quality report of an animation: does it follow the simulation, and look human?

All measures are over valid agent-frames at the animation's frame rate:

* path tracking: horizontal distance from the root (hips) to the simulated position;
* heading error: body facing (the root's forward axis on the ground) against the direction
  of the simulated velocity (measured over +-0.25 s, or +-1 tick if ticks are longer),
  where that speed exceeds 0.3 m/s;
  the facing is averaged over 1 s, about one gait cycle, so the pelvis' own swing within
  a stride does not count;
* foot skating: share of foot-frames with a foot (toe joint) within 5 cm of its contact
  level moving faster than 0.5 m/s horizontally, against the same measure on the source
  motions played as recorded, averaged over the agent-frames each one dominates;
* angular-velocity steps: the largest change between consecutive frames of any joint's
  angular velocity (deg/s per frame), near state switches versus elsewhere, and inside the
  source motions themselves at the same frame rate;
* root jumps: the largest per-frame root displacement beyond the simulated displacement
  (floor height included, interpolated between ticks).

Poses are evaluated in chunks of frames, so memory stays bounded for long logs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from replay.animation.catalog import CONTACT_HEIGHT_M, CONTACT_SPEED_M_S
from replay.animation.schedule import Animation, layers
from replay.motion import kinematics, quat

HEADING_MIN_SPEED = 0.3
HEADING_WINDOW_S = 0.25
FACING_WINDOW_S = 1.0


@dataclass(frozen=True)
class MotionMetrics:
    agents: int
    frames: int
    root_rms_m: float
    root_max_m: float
    heading_mean_deg: float
    heading_p95_deg: float
    heading_max_deg: float
    foot_skating: float
    source_foot_skating: float
    seam_step_max: float
    inside_step_max: float
    clip_step_max: float
    root_jump_max_m: float

    def as_dict(self) -> dict:
        return asdict(self)


def measure_motion(anim: Animation, /, *, chunk: int = 96) -> MotionMetrics:
    """The report for every agent of ``anim`` (see the module docstring)."""
    f_total = anim.n_frames
    fps = anim.options.fps
    forward = kinematics.rest_forward(anim.catalog.skeleton)
    feet = list(anim.catalog.feet)
    seam = _near_seams(anim)
    # Velocity over at least one simulation tick: a cell model's path is a staircase.
    tick = float(np.median(np.diff(anim.tick_times))) if len(anim.tick_times) > 1 else 0.0
    sim_velocity = _window_velocity(anim.sim_plane, anim.valid, fps, max(HEADING_WINDOW_S, tick))
    body_yaw = np.zeros(anim.valid.shape)
    usage = np.zeros(len(anim.bank.motions))  # agent-frames each bank clip dominates
    acc = {"err": [], "low": 0, "skate": 0, "seam": 0.0, "inside": 0.0, "jump": 0.0}
    for begin in range(0, f_total, chunk):
        frames = np.arange(max(begin - 2, 0), min(begin + chunk, f_total))
        first = begin - frames[0]  # frames before `first` only give differences
        p = anim.poses(frames)
        valid = p.valid
        # The clip each present agent mostly plays in each frame (the heaviest layer).
        clip, _, weight = layers(anim, frames[first:], np.arange(valid.shape[1]))
        main = np.take_along_axis(clip, np.argmax(weight, axis=-1)[..., None], -1)[..., 0]
        usage += np.bincount(main[valid[first:]], minlength=len(usage))
        grot, gpos = p.global_joints()
        sim = anim.sim_plane[frames]
        err = np.hypot(
            p.root_positions[..., 0] - sim[..., 0], -p.root_positions[..., 2] - sim[..., 1]
        )
        acc["err"].append(err[first:][valid[first:]])
        facing = quat.apply(grot[first:, :, 0], forward)
        body_yaw[frames[first:]] = np.arctan2(facing[..., 0], facing[..., 2])
        both = valid[1:] & valid[:-1]
        floor = anim.height[frames] + anim.catalog.foot_level
        _skating(gpos[:, :, feet], floor, both, fps, acc, first)
        _steps(p.rotations, valid, seam[frames], fps, acc, first)
        root_step = np.linalg.norm(np.diff(p.root_positions, axis=0), axis=-1)
        sim3 = np.concatenate([sim, anim.sim_height[frames][..., None]], axis=-1)
        sim_step = np.linalg.norm(np.diff(sim3, axis=0), axis=-1)
        jump = (root_step - sim_step)[max(first - 1, 0) :][both[max(first - 1, 0) :]]
        acc["jump"] = max(acc["jump"], float(jump.max(initial=0.0)))
    err = np.concatenate(acc["err"]) if acc["err"] else np.zeros(0)
    heading = np.degrees(_heading_error(body_yaw, sim_velocity, anim.valid, fps))
    return MotionMetrics(
        agents=int(anim.agent_ids.shape[0]),
        frames=int(f_total),
        root_rms_m=_rms(err),
        root_max_m=float(err.max(initial=0.0)),
        heading_mean_deg=float(heading.mean()) if heading.size else 0.0,
        heading_p95_deg=float(np.percentile(heading, 95)) if heading.size else 0.0,
        heading_max_deg=float(heading.max(initial=0.0)),
        foot_skating=acc["skate"] / max(acc["low"], 1),
        source_foot_skating=_source_skating(anim, usage),
        seam_step_max=acc["seam"],
        inside_step_max=acc["inside"],
        clip_step_max=_clip_steps(anim),
        root_jump_max_m=acc["jump"],
    )


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if np.size(x) else 0.0


def _window_velocity(plane, valid, fps, half_window) -> np.ndarray:
    """Velocity over +-half_window, or over the window's valid side next to an entry or
    exit (so the first frames after an agent appears are checked too); NaN otherwise."""
    k = max(1, round(half_window * fps))
    f = plane.shape[0]
    v = np.full(plane.shape, np.nan)
    if f <= k:
        return v
    ahead = np.zeros(valid.shape, bool)
    behind = np.zeros(valid.shape, bool)
    ahead[:-k] = valid[:-k] & valid[k:]
    behind[k:] = valid[k:] & valid[:-k]
    forward = np.full(plane.shape, np.nan)
    backward = np.full(plane.shape, np.nan)
    forward[:-k] = (plane[k:] - plane[:-k]) * (fps / k)
    backward[k:] = (plane[k:] - plane[:-k]) * (fps / k)
    central = 0.5 * (forward + backward)
    v = np.where(
        (ahead & behind)[..., None],
        central,
        np.where(ahead[..., None], forward, np.where(behind[..., None], backward, np.nan)),
    )
    return v


def _heading_error(body_yaw, velocity, valid, fps) -> np.ndarray:
    """|body facing - travel direction| where moving; the facing is averaged over
    FACING_WINDOW_S (about a gait cycle) so the pelvis' swing within a step is not error."""
    width = max(1, round(FACING_WINDOW_S * fps))
    v = valid.astype(np.float64)
    c = uniform_filter1d(np.cos(body_yaw) * v, width, axis=0, mode="nearest")
    s = uniform_filter1d(np.sin(body_yaw) * v, width, axis=0, mode="nearest")
    body = np.arctan2(s, c)
    speed = np.linalg.norm(velocity, axis=-1)
    moving = valid & (np.nan_to_num(speed) > HEADING_MIN_SPEED)
    travel = np.arctan2(velocity[..., 0], -velocity[..., 1])
    return np.abs(np.angle(np.exp(1j * (body - travel))))[moving]


def _skating(feet, floor, both, fps, acc, first) -> None:
    """Foot-frames low and fast; counted over frames from `first` on."""
    height = feet[..., 1] - floor[..., None]
    hspeed = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=0), axis=-1) * fps
    low = (height[1:] < CONTACT_HEIGHT_M) & both[..., None]
    s = max(first - 1, 0)
    acc["low"] += int(np.sum(both[s:])) * feet.shape[2]
    acc["skate"] += int(np.sum(low[s:] & (hspeed[s:] > CONTACT_SPEED_M_S)))


def _angular_steps(rotations, fps) -> np.ndarray:
    """|change of angular velocity| per joint between consecutive frames, deg/s."""
    omega = kinematics.angular_velocity(rotations, fps=fps)  # (n-1, ..., J, 3)
    return np.degrees(np.linalg.norm(np.diff(omega, axis=0), axis=-1))  # (n-2, ..., J)


def _steps(rotations, valid, seam, fps, acc, first) -> None:
    if rotations.shape[0] < 3:
        return
    step = _angular_steps(rotations, fps).max(axis=-1)  # (n-2, A)
    ok = valid[2:] & valid[1:-1] & valid[:-2]
    near = seam[1:-1]
    s = max(first - 2, 0)
    step, ok, near = step[s:], ok[s:], near[s:]
    acc["seam"] = max(acc["seam"], float(step[ok & near].max(initial=0.0)))
    acc["inside"] = max(acc["inside"], float(step[ok & ~near].max(initial=0.0)))


def _near_seams(anim: Animation) -> np.ndarray:
    """(F, A) frames within a state cross-fade (or a motion's part fades) of a switch."""
    fps = anim.options.fps
    pad = 2
    switch = anim.seg_previous >= 0
    width = (
        np.ceil((anim.seg_transition[switch] + anim.options.part_fade) * fps).astype(np.int64) + pad
    )
    agents = np.argmax(
        anim.segment[anim.seg_start[switch]] == np.flatnonzero(switch)[:, None], axis=1
    )
    marks = np.zeros((anim.n_frames + 1, anim.agent_ids.shape[0]), dtype=np.int64)
    starts = anim.seg_start[switch]
    np.add.at(marks, (np.maximum(starts - pad, 0), agents), 1)
    np.add.at(marks, (np.minimum(starts + width, anim.n_frames), agents), -1)
    near = np.cumsum(marks, axis=0)[:-1] > 0
    # A motion with enter/exit parts switches parts inside its segment, too.
    cat = anim.catalog
    parted = [
        i
        for i, s in enumerate(anim.states)
        if i and (cat.motions[s].enter is not None or cat.motions[s].exit is not None)
    ]
    return near | np.isin(anim.state, parted)


def _source_skating(anim: Animation, usage: np.ndarray) -> float:
    """The source motions' own foot skating at the animation's frame rate, measured like
    the animation's, averaged over the agent-frames in which each motion (or part) is the
    heaviest layer: an agent standing is held to idle's skating, one walking to walk's."""
    if usage.sum() <= 0:
        return 0.0
    used = np.flatnonzero(usage > 1e-9)
    values = [_motion_skating(anim, int(c)) for c in used]
    return float(np.average(values, weights=usage[used]))


def _motion_skating(anim: Animation, clip: int) -> float:
    """Foot skating of one bank clip played as recorded (its travel put back)."""
    bank = anim.bank
    m = bank.motions[clip]
    fps = anim.options.fps
    t = np.arange(max(3, int(m.duration * fps))) / fps
    rot, height, sway = bank.sample(np.full(t.shape, clip), t)
    sk = anim.catalog.skeleton
    pos = np.broadcast_to(sk.offsets, rot.shape[:-1] + (3,)).copy()
    pos[:, 0] = np.stack([sway[:, 0], height, sway[:, 1] + m.facts.speed * t], axis=-1)
    _, gpos = kinematics.forward_kinematics(sk.parents, rot, pos)
    acc = {"low": 0, "skate": 0}
    feet = gpos[:, None, list(anim.catalog.feet)]  # one "agent"
    floor = np.full((len(t), 1), anim.catalog.foot_level)
    _skating(feet, floor, np.ones((len(t) - 1, 1), bool), fps, acc, 1)
    return acc["skate"] / max(acc["low"], 1)


def _clip_steps(anim: Animation) -> float:
    """Largest angular-velocity step inside the source motions, at the animation's fps."""
    bank = anim.bank
    fps = anim.options.fps
    worst = 0.0
    for clip in range(len(bank.frames)):
        duration = bank.frames[clip] / bank.fps
        n = int(duration * fps) + (2 if bank.loop[clip] else 0)
        if n < 3:
            continue
        t = np.arange(n) / fps
        rot, _, _ = bank.sample(np.full(n, clip), t)
        worst = max(worst, float(_angular_steps(rot, fps).max()))
    return worst
