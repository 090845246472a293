"""Motion-quality report of an animation: does it follow the simulation, and look human?

All measures are over valid agent-frames at the animation's frame rate:

* path tracking: horizontal distance from the root (hips) to the simulated position;
* heading error: body facing (the root's forward axis on the ground) against the direction
  of the simulated velocity (measured over +-0.25 s, or +-1 tick if ticks are longer),
  while walking: where that speed exceeds 0.5 m/s (slower, a queue shuffles on the spot
  and the spin measure below judges the facing);
  the facing is averaged over 1 s, about one gait cycle, so the pelvis' own swing within
  a stride does not count;
* foot skating: share of foot-frames with a foot (toe joint) within 5 cm of its contact
  level moving faster than 0.5 m/s horizontally, against the same measure on the source
  motions played as recorded, averaged over the agent-frames each one dominates;
* angular-velocity steps: the largest change between consecutive frames of any joint's
  angular velocity (deg/s per frame), near state switches versus elsewhere, and inside the
  source motions themselves at the same frame rate;
* root jumps: the largest per-frame root displacement beyond the simulated displacement
  (floor height included, interpolated between ticks);
* spins: agents whose facing turns more than 90 deg within 1.5 s while slower than
  0.5 m/s, unless the path itself turns that much over the same time (the direction of
  travel into the window's middle against that out of it: each the displacement over
  half the window, stretched outward until it is 10 cm long, or no direction, 0 deg,
  where the agent did not move that far); the largest turning rate of the facing (deg/s);
* colour flips: an agent's action colour going A -> B -> A with B held under 0.5 s;
* disappearances (appearances) away from an opening: an agent's drawn presence ending
  (beginning) before the log's last (after its first) frame farther than
  ``EXIT_REACH_M`` + ``walk_on_m`` from every opening of the animation
  (:mod:`replay.simlog.exits`: a track that ends up to ``EXIT_REACH_M`` inside an opening
  walks on up to ``walk_on_m`` beyond it);
  pops: such ends and beginnings where the agent is drawn at more than half opacity (it
  vanishes or appears in one frame instead of walking out or fading).

Poses are evaluated in chunks of frames, so memory stays bounded for long logs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

from replay.animation.catalog import CONTACT_HEIGHT_M, CONTACT_SPEED_M_S
from replay.animation.poses import layers, pose_window
from replay.animation.schedule import Animation
from replay.motion import kinematics, quat
from replay.simlog.exits import EXIT_REACH_M

HEADING_MIN_SPEED = 0.5
HEADING_WINDOW_S = 0.25
FACING_WINDOW_S = 1.0
SPIN_WINDOW_S = 1.5
SPIN_TURN_DEG = 90.0
SPIN_SPEED_M_S = 0.5
SPIN_MIN_DISPLACEMENT_M = 0.1
FLIP_S = 0.5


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
    spins: int
    turn_rate_max_deg_s: float
    color_flips: int
    disappearances_away: int
    appearances_away: int
    pops: int

    def as_dict(self) -> dict:
        return asdict(self)


def measure_motion(anim: Animation, /, *, chunk: int = 96) -> MotionMetrics:
    """The report for every agent of ``anim`` (see the module docstring).

    Windows of ``chunk`` frames, each with the frames around it that its measures need
    (differences, the heading's one-second facing average): memory follows a window.
    """
    fps = anim.fps
    forward = kinematics.rest_forward(anim.catalog.skeleton)
    feet = list(anim.catalog.feet)
    # Velocity over at least one simulation tick: a cell model's path is a staircase.
    times = anim.tracks.times
    tick = float(np.median(np.diff(times))) if len(times) > 1 else 0.0
    half = max(1, round(max(HEADING_WINDOW_S, tick) * fps))
    spin = max(2, round(SPIN_WINDOW_S * fps))
    pad = max(half, round(FACING_WINDOW_S * fps) // 2 + 1, 2 * spin + 1, round(FLIP_S * fps) + 1)
    usage = np.zeros(len(anim.bank.motions))  # agent-frames each bank clip dominates
    acc: dict[str, Any] = {
        "err": [],
        "heading": [],
        "low": 0,
        "skate": 0,
        "seam": 0.0,
        "inside": 0.0,
        "jump": 0.0,
        "spinners": set(),
        "turn": 0.0,
        "flips": 0,
        "gone": 0,
        "came": 0,
        "pops": 0,
    }
    for begin in range(0, anim.n_frames, chunk):
        end = min(begin + chunk, anim.n_frames)
        lo, hi = max(begin - pad, 0), min(end + pad, anim.n_frames)
        win = anim.window(np.arange(lo, hi))
        core = slice(begin - lo, end - lo)
        valid = win.valid
        p = pose_window(anim, win)
        # The clip each present agent mostly plays in each frame (the heaviest layer).
        clip, _, weight = layers(anim, win)
        main = np.take_along_axis(clip, np.argmax(weight, axis=-1)[..., None], -1)[..., 0]
        usage += np.bincount(main[core][valid[core]], minlength=len(usage))
        grot, gpos = p.global_joints()
        sim = win.sim_plane
        err = np.hypot(
            p.root_positions[..., 0] - sim[..., 0], -p.root_positions[..., 2] - sim[..., 1]
        )
        acc["err"].append(err[core][valid[core]])
        facing = quat.apply(grot[:, :, 0], forward)
        body_yaw = np.arctan2(facing[..., 0], facing[..., 2])
        sim_velocity = _window_velocity(sim, valid, fps, half / fps)
        heading = _heading_error(body_yaw, sim_velocity, valid, fps, keep=core)
        acc["heading"].append(heading)
        # Differences between consecutive frames: those ending in this chunk's frames.
        first = begin - lo
        both = valid[1:] & valid[:-1]
        floor = win.height + anim.catalog.foot_level
        _skating(gpos[:, :, feet], floor, both, fps, acc, first, end - lo)
        _steps(p.rotations, valid, _near_seams(anim, win), fps, acc, first, end - lo)
        root_step = np.linalg.norm(np.diff(p.root_positions, axis=0), axis=-1)
        sim3 = np.concatenate([sim, win.sim_height[..., None]], axis=-1)
        sim_step = np.linalg.norm(np.diff(sim3, axis=0), axis=-1)
        rows = slice(max(first - 1, 0), end - lo - 1)
        jump = (root_step - sim_step)[rows][both[rows]]
        acc["jump"] = max(acc["jump"], float(jump.max(initial=0.0)))
        _facing(win, anim.agent_ids, fps, spin, acc, first, end - lo)
        acc["flips"] += _color_flips(win.color, valid, round(FLIP_S * fps), first, end - lo)
        _presence_edges(anim, win, acc, first, end - lo)
    err = np.concatenate(acc["err"]) if acc["err"] else np.zeros(0)
    heading = np.degrees(np.concatenate(acc["heading"])) if acc["heading"] else np.zeros(0)
    return MotionMetrics(
        agents=int(anim.agent_ids.shape[0]),
        frames=int(anim.n_frames),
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
        spins=len(acc["spinners"]),
        turn_rate_max_deg_s=acc["turn"],
        color_flips=acc["flips"],
        disappearances_away=acc["gone"],
        appearances_away=acc["came"],
        pops=acc["pops"],
    )


def _presence_edges(anim: Animation, win, acc, first: int, stop: int) -> None:
    """Presence ends and beginnings in frames ``first..stop-1`` of ``win``: counted away
    from openings, and as pops where drawn at over half opacity (module docstring)."""
    valid = win.valid
    n = valid.shape[0]
    before = np.zeros_like(valid)
    after = np.zeros_like(valid)
    before[1:], after[:-1] = valid[:-1], valid[1:]
    rows = np.zeros(n, bool)
    rows[first:stop] = True
    g = win.frames
    ends = valid & ~after & (rows & (np.arange(n) < n - 1) & (g < anim.n_frames - 1))[:, None]
    begins = valid & ~before & (rows & (np.arange(n) > 0) & (g > 0))[:, None]
    for mask, key in ((ends, "gone"), (begins, "came")):
        f, a = np.nonzero(mask)
        if f.size == 0:
            continue
        _, dist, _ = anim.openings.nearest(win.plane[f, a])
        acc[key] += int(np.sum(dist > EXIT_REACH_M + anim.options.walk_on_m))
        acc["pops"] += int(np.sum(win.alpha[f, a] > 0.5))


def _facing(win, agent_ids, fps, k: int, acc, first: int, stop: int) -> None:
    """Spinning agents and the largest turning rate, over 1.5 s windows (``k`` frames)
    that start in frames ``first..stop-1`` of ``win``."""
    h, valid = win.heading, win.valid
    both = valid[1:] & valid[:-1]
    rate = np.degrees(np.abs(np.diff(h, axis=0))) * fps
    rows = slice(max(first - 1, 0), stop - 1)
    acc["turn"] = max(acc["turn"], float(rate[rows][both[rows]].max(initial=0.0)))
    n = h.shape[0]
    if n <= k:
        return
    # Windows [t, t + k]: all frames valid, all slower than the spin speed.
    centre = k // 2
    size = k + 1
    ok = minimum_filter1d(valid.astype(np.int8), size, axis=0, origin=-centre) > 0
    slow = maximum_filter1d(win.speed, size, axis=0, origin=-centre) < SPIN_SPEED_M_S
    turn = maximum_filter1d(h, size, axis=0, origin=-centre) - minimum_filter1d(
        h, size, axis=0, origin=-centre
    )
    starts = np.arange(n)[:, None]
    inside = (starts + k < n) & (starts >= first) & (starts < stop)
    path_turn = _path_turn(win.sim_plane, valid, centre, k)
    spin = inside & ok & slow & (np.degrees(turn) > SPIN_TURN_DEG) & (path_turn < SPIN_TURN_DEG)
    acc["spinners"].update(agent_ids[win.agents[np.flatnonzero(spin.any(axis=0))]].tolist())


def _path_turn(plane, valid, centre: int, k: int) -> np.ndarray:
    """(n, a) degrees the path turns over the window [t, t + k]: the direction of travel
    into its middle against the direction out of it. Each is the displacement over half
    the window, stretched outward (up to one more window) until it is at least
    ``SPIN_MIN_DISPLACEMENT_M`` long; where one stays shorter the path has no direction
    and turns 0 deg."""
    n = plane.shape[0]
    t = np.arange(n)
    mid = np.clip(t + centre, 0, n - 1)

    def travel(ends):
        """Displacement from/to the first candidate end far enough from the middle."""
        out = np.zeros(plane.shape)
        found = np.zeros(valid.shape, bool)
        for end in ends:
            e = np.clip(end, 0, n - 1)
            d = plane[np.maximum(e, mid)] - plane[np.minimum(e, mid)]
            ok = valid[e] & (np.linalg.norm(d, axis=-1) >= SPIN_MIN_DISPLACEMENT_M) & ~found
            out = np.where(ok[..., None], d, out)
            found |= ok
        return out, found

    d1, ok1 = travel([t, t - centre, t - k])
    d2, ok2 = travel([t + k, t + k + centre, t + 2 * k])
    l1, l2 = np.linalg.norm(d1, axis=-1), np.linalg.norm(d2, axis=-1)
    cos = np.einsum("...i,...i->...", d1, d2) / np.maximum(l1 * l2, 1e-12)
    return np.where(ok1 & ok2, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), 0.0)


def _color_flips(color, valid, short: int, first: int, stop: int) -> int:
    """A -> B -> A changes with B shorter than ``short`` frames, B ending in the frames
    ``first..stop-1``."""
    c = np.where(valid, color.astype(np.int64), -2)
    n, a = c.shape
    if n < 3:
        return 0
    flat = c.T.ravel()  # agent-major, so runs never span agents
    agent = np.repeat(np.arange(a), n)
    frame = np.tile(np.arange(n), a)
    change = np.r_[True, (flat[1:] != flat[:-1]) | (agent[1:] != agent[:-1])]
    starts = np.flatnonzero(change)
    ends = np.r_[starts[1:], flat.size]
    value = flat[starts]
    same_agent = agent[starts[:-2]] == agent[starts[2:]]
    flip = (
        same_agent
        & (value[:-2] == value[2:])
        & (value[1:-1] >= 0)
        & (value[:-2] >= 0)
        & ((ends[1:-1] - starts[1:-1]) < short)
    )
    last = frame[ends[1:-1] - 1]
    return int(np.sum(flip & (last >= first) & (last < stop)))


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


def _heading_error(body_yaw, velocity, valid, fps, *, keep=slice(None)) -> np.ndarray:
    """|body facing - travel direction| where moving, over the frames ``keep``; the
    facing is averaged over FACING_WINDOW_S (about a gait cycle) so the pelvis' swing
    within a step is not error."""
    width = max(1, round(FACING_WINDOW_S * fps))
    v = valid.astype(np.float64)
    c = uniform_filter1d(np.cos(body_yaw) * v, width, axis=0, mode="nearest")
    s = uniform_filter1d(np.sin(body_yaw) * v, width, axis=0, mode="nearest")
    body = np.arctan2(s, c)
    speed = np.linalg.norm(velocity, axis=-1)
    moving = valid & (np.nan_to_num(speed) > HEADING_MIN_SPEED)
    travel = np.arctan2(velocity[..., 0], -velocity[..., 1])
    return np.abs(np.angle(np.exp(1j * (body - travel))))[keep][moving[keep]]


def _skating(feet, floor, both, fps, acc, first, stop=None) -> None:
    """Foot-frames low and fast; counted over the frames from ``first`` to ``stop``."""
    height = feet[..., 1] - floor[..., None]
    hspeed = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=0), axis=-1) * fps
    low = (height[1:] < CONTACT_HEIGHT_M) & both[..., None]
    rows = slice(max(first - 1, 0), None if stop is None else stop - 1)
    acc["low"] += int(np.sum(both[rows])) * feet.shape[2]
    acc["skate"] += int(np.sum(low[rows] & (hspeed[rows] > CONTACT_SPEED_M_S)))


def _angular_steps(rotations, fps) -> np.ndarray:
    """|change of angular velocity| per joint between consecutive frames, deg/s."""
    omega = kinematics.angular_velocity(rotations, fps=fps)  # (n-1, ..., J, 3)
    return np.degrees(np.linalg.norm(np.diff(omega, axis=0), axis=-1))  # (n-2, ..., J)


def _steps(rotations, valid, seam, fps, acc, first, stop=None) -> None:
    if rotations.shape[0] < 3:
        return
    step = _angular_steps(rotations, fps).max(axis=-1)  # (n-2, A)
    ok = valid[2:] & valid[1:-1] & valid[:-2]
    near = seam[1:-1]
    rows = slice(max(first - 2, 0), None if stop is None else stop - 2)
    step, ok, near = step[rows], ok[rows], near[rows]
    acc["seam"] = max(acc["seam"], float(step[ok & near].max(initial=0.0)))
    acc["inside"] = max(acc["inside"], float(step[ok & ~near].max(initial=0.0)))


def _near_seams(anim: Animation, win) -> np.ndarray:
    """(n, a) frames of ``win`` within a state cross-fade (or a motion's part fades) of a
    switch, or two frames before one."""
    tl = anim.timeline
    ok = win.run >= 0
    run = np.maximum(win.run, 0)
    prev = np.where(ok, tl.run_previous[run], -1)
    before = np.where(prev >= 0, tl.run_state[np.maximum(prev, 0)], 0)
    fade = anim.transitions[before, tl.run_state[run]] + anim.options.part_fade_s
    since = win.times[:, None] - tl.run_begin[run]
    pad = 2.0 / anim.fps
    near = ok & (prev >= 0) & (since <= fade + pad)
    # Two frames before the next run begins.
    has_next = ok & tl.run_has_next[run]
    near |= has_next & (tl.run_end[run] - win.times[:, None] <= pad)
    # A motion with enter/exit parts switches parts inside its run, too.
    cat = anim.catalog
    parted = [
        i
        for i, s in enumerate(anim.states)
        if i and (cat.motions[s].enter is not None or cat.motions[s].exit is not None)
    ]
    return near | (ok & np.isin(tl.run_state[run], parted))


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
    fps = anim.fps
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
    fps = anim.fps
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
