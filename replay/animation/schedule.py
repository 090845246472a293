"""Crowd animator: simulated tracks + motion catalog -> skeletal poses for every agent.

Two steps, both vectorised over agents and frames:

1. :func:`animate` builds a *schedule* at the output frame rate: the smoothed plane
   path, heading and speed of every agent, the gait phase, and the runs ("segments") of
   one state per agent. A state is either ``locomotion`` — idle and the catalog's gait
   motions blended by speed — or one of the other motions (crouch, jump, crawl ...).
2. :meth:`Animation.poses` samples the catalog for any set of frames: up to three
   weighted clip samples for the current state and three for each of the two states
   being faded out, blended per joint with ``quat.log_blend``; the root is put on the
   simulated path.

The simulator owns the root: its plane position is the smoothed simulated position plus
the motion's small sway, its heading follows the velocity (held while the agent stands).
Gait motions share one phase (cycles), advanced at ``speed / stride`` so feet do not
skate, and stay in step when walk and run blend. Motions with an enter/exit part (crouch
down, hold, up) play the exit before the state ends: the renderer is offline and knows the
future. World frame: Y up; a plane point (x, y) on level k is at (x, k * level_height, -y).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d

from replay.animation import footlock
from replay.animation.catalog import Catalog
from replay.errors import SceneError
from replay.motion import kinematics, quat
from replay.motion.curves import smoothstep
from replay.simlog.tracks import Tracks

LOCOMOTION = "locomotion"
LAYERS = 3  # clip samples per state


@dataclass(frozen=True)
class AnimationOptions:
    """Settings a scene can change; times in seconds, speeds in m/s."""

    fps: float = 30.0
    seed: int = 0
    smoothing: float = 0.1  # Gaussian sigma of the path smoothing
    heading_smoothing: float = 0.15  # Gaussian sigma of the (unwrapped) heading angle
    hold_heading_below: float = 0.2  # keep the last heading while slower than this
    idle_below: float = 0.05  # pure idle at or below this speed ...
    walk_above: float = 0.25  # ... pure gait at or above this one (a slow shuffle walks)
    blend_smoothing: float = 0.5  # Gaussian sigma of the speed that picks idle/walk/run
    transition: float = 0.3  # cross-fade between states with alike poses (longer if not)
    part_fade: float = 0.15  # cross-fade between a motion's enter, hold and exit parts
    level_height: float = 3.0
    variety: float = 0.08  # relative spread of per-agent rates (in-place loops)
    foot_lock: bool = True  # hold planted toes with leg IK (see replay.animation.footlock)

    def __post_init__(self):
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps!r}")
        for name in (
            "smoothing",
            "heading_smoothing",
            "hold_heading_below",
            "idle_below",
            "blend_smoothing",
            "transition",
            "part_fade",
            "level_height",
        ):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.walk_above > self.idle_below:
            raise ValueError(
                f"walk_above ({self.walk_above}) must exceed idle_below ({self.idle_below})"
            )
        if not 0 <= self.variety < 1:
            raise ValueError(f"variety must be in [0, 1), got {self.variety!r}")


@dataclass(frozen=True, eq=False)
class Poses:
    """Poses of all agents for some frames: ``n`` frames, ``A`` agents, ``J`` joints.

    root_positions : (n, A, 3) world metres; rotations : (n, A, J, 4) local, the root's in
    the world frame; valid : (n, A).
    """

    frames: np.ndarray
    root_positions: np.ndarray
    rotations: np.ndarray
    valid: np.ndarray
    parents: np.ndarray
    offsets: np.ndarray

    def local_positions(self) -> np.ndarray:
        """Local joint translations (n, A, J, 3): offsets, with the root's world position."""
        pos = np.broadcast_to(self.offsets, self.rotations.shape[:-1] + (3,)).copy()
        pos[..., 0, :] = self.root_positions
        return pos

    def global_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint rotations (n, A, J, 4) and positions (n, A, J, 3) by FK."""
        return kinematics.forward_kinematics(self.parents, self.rotations, self.local_positions())


@dataclass(frozen=True, eq=False)
class Animation:
    """The schedule of every agent at the output frame rate (see the module docstring)."""

    catalog: Catalog
    options: AnimationOptions
    times: np.ndarray  # (F,) seconds, the log's clock
    tick_times: np.ndarray  # (T,) the log's own ticks
    agent_ids: np.ndarray  # (A,)
    valid: np.ndarray  # (F, A)
    plane: np.ndarray  # (F, A, 2) smoothed simulated path
    sim_plane: np.ndarray  # (F, A, 2) simulated path, interpolated, not smoothed
    sim_height: np.ndarray  # (F, A) floor height, interpolated between ticks
    height: np.ndarray  # (F, A) floor height, smoothed like the path
    heading: np.ndarray  # (F, A) radians, 0 = facing world +Z
    speed: np.ndarray  # (F, A)
    blend_speed: np.ndarray  # (F, A) speed smoothed over blend_smoothing: picks the gait
    distance: np.ndarray  # (F, A) metres travelled since the first frame
    phase: np.ndarray  # (F, A) gait cycles
    states: tuple[str, ...]
    state: np.ndarray  # (F, A) index into states, -1 where not valid
    segment: np.ndarray  # (F, A) segment id, -1 where not valid
    seg_start: np.ndarray  # (M,) first frame of each segment
    seg_end: np.ndarray  # (M,) one past its last frame
    seg_state: np.ndarray  # (M,)
    seg_previous: np.ndarray  # (M,) the same agent's preceding segment if adjacent, else -1
    seg_has_next: np.ndarray  # (M,) an adjacent segment of the same agent follows
    seg_transition: np.ndarray  # (M,) seconds this segment fades in from the previous one
    clock_offset: np.ndarray  # (A,) seconds added to in-place loop clocks
    rate: np.ndarray  # (A,) playback-rate factor of in-place loops
    bank: _Bank  # the catalog's motions stacked for sampling
    # (F, A, feet, 2) horizontal toe offsets (world x, z) that hold planted feet; None: off
    foot_lock: np.ndarray | None = None
    foot_planted: np.ndarray | None = None  # (F, A, feet) where a toe is held

    @property
    def n_frames(self) -> int:
        return self.times.shape[0]

    def poses(self, frames=None, agents=None) -> Poses:
        """Poses for ``frames`` and ``agents`` (indices; default all of each).

        Work and memory are proportional to frames x agents: ask for chunks of frames.
        """
        frames = np.arange(self.n_frames) if frames is None else np.atleast_1d(frames)
        agents = np.arange(self.agent_ids.shape[0]) if agents is None else np.atleast_1d(agents)
        return _poses(self, np.asarray(frames, dtype=np.int64), np.asarray(agents, dtype=np.int64))


# ------------------------------------------------------------------ the schedule
def animate(tracks: Tracks, catalog: Catalog, options: AnimationOptions | None = None) -> Animation:
    """Schedule every agent of ``tracks`` on ``catalog`` motions (see module docstring)."""
    opt = options or AnimationOptions()
    if tracks.n_ticks < 1 or tracks.n_agents < 1:
        raise SceneError(f"{tracks.source}: the log has no agents or no ticks to animate")
    times = _frame_times(tracks.times, opt.fps)
    sim, sim_height, valid, tick = _sample_path(tracks, times, opt.level_height)
    sigma = opt.smoothing * opt.fps
    plane = _smooth(sim, valid, sigma)
    height = _smooth(sim_height[..., None], valid, sigma)[..., 0]
    velocity = _velocity(plane, valid, opt.fps)
    speed = np.linalg.norm(velocity, axis=-1)
    heading = _heading(velocity, speed, valid, opt)
    # Stop-and-go queues change speed every tick; weights that followed it would flick
    # the legs between idle and stride poses.
    blend_speed = _smooth(speed[..., None], valid, opt.blend_smoothing * opt.fps, taper=False)[
        ..., 0
    ]
    states, state = _states(tracks, catalog, tick, valid)
    dt = 1.0 / opt.fps
    distance = np.cumsum(np.where(valid, speed, 0.0), axis=0) * dt
    stride = _stride(catalog, speed)
    ids = tracks.agent_ids
    phase = np.cumsum(np.where(valid, speed / stride, 0.0), axis=0) * dt
    phase += _agent_uniform(opt.seed, ids, 0)
    segment, seg_start, seg_end, seg_state, seg_prev = _segments(state)
    seg_has_next = np.zeros(len(seg_state), dtype=bool)
    seg_has_next[seg_prev[seg_prev >= 0]] = True
    seg_transition = _transitions(catalog, states, opt.transition)[
        np.where(seg_prev >= 0, seg_state[np.maximum(seg_prev, 0)], 0), seg_state
    ]
    clock_offset = _agent_uniform(opt.seed, ids, 1) * 60.0
    rate = 1.0 + opt.variety * (2.0 * _agent_uniform(opt.seed, ids, 2) - 1.0)
    anim = Animation(
        catalog,
        opt,
        times,
        tracks.times,
        tracks.agent_ids,
        valid,
        plane,
        sim,
        sim_height,
        height,
        heading,
        speed,
        blend_speed,
        distance,
        phase,
        states,
        state,
        segment,
        seg_start,
        seg_end,
        seg_state,
        seg_prev,
        seg_has_next,
        seg_transition,
        clock_offset,
        rate,
        _Bank(catalog),
    )
    if not opt.foot_lock:
        return anim
    offsets, planted = _foot_lock(anim)
    return replace(anim, foot_lock=offsets, foot_planted=planted)


def _foot_lock(anim: Animation, chunk: int = 64):
    """Toe offsets and contacts of every frame from one pass over the uncorrected poses
    (only the legs' joints are sampled)."""
    sk = anim.catalog.skeleton
    chains = footlock.leg_chains(sk, anim.catalog.feet)
    joints = np.unique(np.concatenate(chains))  # only the legs' joints: the root first
    slot = {int(j): i for i, j in enumerate(joints)}
    agents = np.arange(anim.agent_ids.shape[0])
    toes = np.zeros(anim.valid.shape + (len(chains), 3), np.float32)  # memory: F x A
    for begin in range(0, anim.n_frames, chunk):
        frames = np.arange(begin, min(begin + chunk, anim.n_frames))
        root, rot = _raw_poses(anim, frames, agents, joints)
        for k, chain in enumerate(chains):
            _, gpos = footlock.chain_fk(rot, root, sk.offsets, chain, slot)
            toes[frames, :, k] = gpos[..., -1, :]
    floor = anim.height + anim.catalog.foot_level
    return footlock.lock_offsets(toes, floor, anim.valid, anim.options.fps)


def _transitions(catalog: Catalog, states, base: float) -> np.ndarray:
    """Cross-fade seconds between every pair of states, chosen from the motions' poses.

    ``base`` for poses alike; longer the further apart the motions' mean poses are (the
    largest joint angle between them), up to 3 x ``base`` at 135 degrees and beyond, so a
    crawl does not snap up to a walk in the time a walk turns into a run."""

    def mean_pose(name):
        m = catalog.motions[name]
        q = quat.unroll(m.rotations, axis=0)
        return quat.normalize(q.mean(axis=0))

    names = [
        (catalog.gait[0] if catalog.gait else catalog.idle) if s == LOCOMOTION else s
        for s in states
    ]
    poses = np.stack([mean_pose(n) for n in names])  # (S, J, 4)
    # Joints below the root only: the heading is the simulator's.
    angle = quat.angle_between(poses[:, None, 1:], poses[None, :, 1:]).max(axis=-1)
    return base * np.clip(angle / np.radians(45.0), 1.0, 3.0)


def _agent_uniform(seed: int, ids: np.ndarray, stream: int) -> np.ndarray:
    """Uniform [0, 1) numbers per agent from (seed, agent id, stream) alone.

    A counter-based hash (SplitMix64's finaliser), so an agent looks the same whatever
    other agents the log holds and in whatever order a reader lists them.
    """
    with np.errstate(over="ignore"):
        x = np.asarray(ids, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(
            (int(seed) * 0xD1B54A32D192ED03 + stream * 0x94D049BB133111EB) % 2**64
        )
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(np.float64) / float(2**53)


def _frame_times(ticks: np.ndarray, fps: float) -> np.ndarray:
    n = int(np.floor((ticks[-1] - ticks[0]) * fps + 1e-6)) + 1
    return ticks[0] + np.arange(n) / fps


def _sample_path(tracks: Tracks, times: np.ndarray, level_height: float):
    """Simulated positions and floor heights linearly interpolated at frame times.

    A frame is valid where both neighbouring ticks are, or where the nearer one is.
    Returns plane positions (F, A, 2), floor heights (F, A), validity and the nearest
    valid tick per frame (for the action).
    """
    ticks = tracks.times
    i1 = np.clip(np.searchsorted(ticks, times, side="right"), 1, max(len(ticks) - 1, 1))
    i0 = i1 - 1
    if len(ticks) == 1:
        i0 = i1 = np.zeros_like(i1)
        w = np.zeros(len(times))
    else:
        w = np.clip((times - ticks[i0]) / (ticks[i1] - ticks[i0]), 0.0, 1.0)
    dense = tracks.dense()
    floor = (
        np.zeros(dense.valid.shape)
        if dense.levels is None
        else np.maximum(dense.levels, 0) * level_height
    )
    # Height rides along as a third coordinate, so a level change becomes a ramp.
    p = np.concatenate([dense.positions, floor[..., None]], axis=-1)
    p0, p1 = p[i0], p[i1]
    v0, v1 = dense.valid[i0], dense.valid[i1]
    wv = w[:, None]
    # Present between two valid ticks, and up to half a tick beyond a first or last one
    # (so an agent seen at a single tick between two frames still gets a frame).
    valid = (v0 & v1) | (v0 & (wv < 0.5)) | (v1 & (wv >= 0.5))
    pos = np.where(
        v0[..., None] & v1[..., None],
        p0 + wv[..., None] * (p1 - p0),
        np.where(v0[..., None], p0, p1),
    )
    pos = np.where(valid[..., None], np.nan_to_num(pos), 0.0)
    nearest = np.where(w < 0.5, i0, i1)
    tick = np.where(
        valid, np.where(v0 & ((wv < 0.5) | ~v1), i0[:, None], i1[:, None]), nearest[:, None]
    )
    return pos[..., :2], pos[..., 2], valid, tick


def _velocity(path, valid, fps: float) -> np.ndarray:
    """Central differences, one-sided where the agent enters or leaves, 0 when alone."""
    p = np.pad(path, ((1, 1), (0, 0), (0, 0)), mode="edge")
    ok = np.pad(valid, ((1, 1), (0, 0)))
    prev, nxt = ok[:-2] & valid, ok[2:] & valid
    central = (p[2:] - p[:-2]) * 0.5
    forward, backward = p[2:] - p[1:-1], p[1:-1] - p[:-2]
    v = np.where(
        (prev & nxt)[..., None],
        central,
        np.where(nxt[..., None], forward, np.where(prev[..., None], backward, 0.0)),
    )
    return v * fps


def _smooth(path, valid, sigma_frames: float, *, taper: bool = True) -> np.ndarray:
    """Valid-aware Gaussian smoothing over frames (normalised convolution).

    A positive kernel makes every output a convex combination of nearby simulated
    positions, so the path never overshoots (through a wall) beyond the simulated ones.
    Near the ends of an agent's presence the kernel is one-sided and would lag behind a
    moving agent, so with ``taper`` the smoothing fades out there (within 3 sigma).
    """
    if sigma_frames <= 0:
        return path.copy()
    v = valid.astype(np.float64)
    num = gaussian_filter1d(path * v[..., None], sigma_frames, axis=0, mode="constant")
    den = gaussian_filter1d(v, sigma_frames, axis=0, mode="constant")[..., None]
    out = np.where(den > 1e-9, num / np.maximum(den, 1e-9), path)
    if not taper:
        return np.where(valid[..., None], out, path)
    keep = smoothstep(_distance_to_gap(valid) / (3.0 * sigma_frames))[..., None]
    return np.where(valid[..., None], keep * out + (1.0 - keep) * path, path)


def _distance_to_gap(valid: np.ndarray) -> np.ndarray:
    """Frames from each (f, a) to the nearest frame where the agent is absent (the frames
    before the first and after the last count as absent)."""
    f = valid.shape[0]
    idx = np.arange(f)[:, None]
    before = np.maximum.accumulate(np.where(valid, -1, idx), axis=0)
    after = np.minimum.accumulate(np.where(valid, f, idx)[::-1], axis=0)[::-1]
    return np.minimum(idx - before, after - idx).astype(np.float64)


def _heading(velocity, speed, valid, opt: AnimationOptions) -> np.ndarray:
    """World yaw from the plane velocity, held while the agent is slower than the limit.

    The held and new headings are unwrapped along time and smoothed as angles: smoothing
    direction vectors instead would pass through zero length when an agent reverses, and
    spin the body in a frame.
    """
    # Plane (vx, vy) is world (vx, 0, -vy); heading = atan2(world x, world z).
    moving = valid & (speed > opt.hold_heading_below)
    yaw = np.where(moving, np.arctan2(velocity[..., 0], -velocity[..., 1]), np.nan)
    yaw = _fill_within_spans(yaw, valid)  # hold the last heading, take the first before
    yaw = np.unwrap(np.where(np.isnan(yaw), 0.0, yaw), axis=0)
    # Valid-aware, so an agent re-entering after a gap does not inherit its old heading.
    return _smooth(yaw[..., None], valid, opt.heading_smoothing * opt.fps, taper=False)[..., 0]


def _fill_within_spans(a: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(F, A) with NaN filled from the last non-NaN value of the same presence span, or
    before the first from the span's first one (vectorised). Spans with no value stay NaN."""
    f = a.shape[0]
    idx = np.arange(f)[:, None]
    span_start = np.maximum.accumulate(
        np.where(valid & ~np.r_[np.zeros((1,) + valid.shape[1:], bool), valid[:-1]], idx, 0), axis=0
    )
    ok = ~np.isnan(a)
    last = np.maximum.accumulate(np.where(ok, idx, -1), axis=0)
    nxt = np.minimum.accumulate(np.where(ok, idx, f)[::-1], axis=0)[::-1]
    span_end = np.minimum.accumulate(np.where(~valid, idx, f)[::-1], axis=0)[::-1]
    use_last = last >= span_start
    use_next = ~use_last & (nxt < span_end)
    pick = np.where(use_last, last, np.where(use_next, nxt, 0))
    filled = np.take_along_axis(a, pick, axis=0)
    return np.where(ok, a, np.where(use_last | use_next, filled, np.nan))


def _states(tracks: Tracks, catalog: Catalog, tick, valid):
    """State per frame and agent: 'locomotion' for idle and the gait, else the motion."""
    locomotion = set(catalog.gait) | {catalog.idle}
    others = [m for m in catalog.motions if m not in locomotion]
    states = (LOCOMOTION, *others)
    code = {LOCOMOTION: 0, **{m: i + 1 for i, m in enumerate(others)}}
    words = tracks.vocabulary
    lookup = np.array(
        [code[LOCOMOTION] if (m := catalog.resolve(w)) in locomotion else code[m] for w in words]
        + [0],
        dtype=np.int16,
    )
    actions = np.take_along_axis(tracks.dense().actions, tick, axis=0)
    state = lookup[np.where(actions >= 0, actions, len(words))]
    return states, np.where(valid, state, -1).astype(np.int16)


def _stride(catalog: Catalog, speed) -> np.ndarray:
    """Stride length (m per gait cycle) of the speed-blended gait at each frame."""
    if not catalog.gait:
        return np.ones_like(speed)
    gait = [catalog.motions[g] for g in catalog.gait]
    speeds = np.array([g.facts.speed for g in gait])
    strides = np.array([g.facts.stride_length for g in gait])
    return np.interp(speed, speeds, strides)


def _segments(state: np.ndarray):
    """Runs of one state per agent: id per (frame, agent), bounds, previous adjacent run."""
    f, a = state.shape
    s = state.T  # (A, F): runs are contiguous in memory per agent
    change = np.ones_like(s, dtype=bool)
    change[:, 1:] = s[:, 1:] != s[:, :-1]
    run = np.cumsum(change.ravel()) - 1
    starts = np.flatnonzero(change.ravel())
    run_state = s.ravel()[starts]
    run_agent, run_start = np.divmod(starts, f)
    run_end = np.r_[run_start[1:], f]
    run_end = np.where(np.r_[run_agent[1:] != run_agent[:-1], True], f, run_end)
    keep = run_state >= 0
    new_id = np.cumsum(keep) - 1
    segment = np.where(keep[run], new_id[run], -1).reshape(a, f).T
    prev = np.r_[-1, np.arange(len(run_state) - 1)]
    adjacent = (prev >= 0) & (np.r_[-1, run_agent[:-1]] == run_agent) & keep
    adjacent &= np.r_[False, keep[:-1]]
    seg_prev = np.where(adjacent, new_id[np.maximum(prev, 0)], -1)[keep]
    return (segment.astype(np.int32), run_start[keep], run_end[keep], run_state[keep], seg_prev)


# ------------------------------------------------------------------ sampling poses
class _Bank:
    """All catalog motions (and their parts) stacked for vectorised sampling."""

    def __init__(self, catalog: Catalog):
        parts = []
        for m in catalog.motions.values():
            parts += [m] + [p for p in (m.enter, m.exit) if p is not None]
        self.motions = parts
        self.index = {p.name: i for i, p in enumerate(parts)}
        self.start = np.cumsum([0] + [p.frames for p in parts[:-1]])
        self.frames = np.array([p.frames for p in parts])
        self.loop = np.array([p.mode == "loop" for p in parts])
        self.fps = catalog.fps
        self.rotations = quat.unroll(np.concatenate([p.rotations for p in parts]), axis=0)
        self.height = np.concatenate([p.root_height for p in parts])
        self.sway = np.concatenate([p.root_sway for p in parts])

    def sample(self, clip, t, joints=None):
        """Rotations (..., J, 4), root height (...,) and sway (..., 2) of clips at times t
        (only the ``joints`` listed, if given)."""
        n = self.frames[clip]
        u = t * self.fps
        loop = self.loop[clip]
        u = np.where(loop, np.mod(u, n), np.clip(u, 0.0, n - 1))
        i0 = np.floor(u).astype(np.int64)
        frac = u - i0
        i1 = np.where(loop, (i0 + 1) % n, np.minimum(i0 + 1, n - 1))
        i0 = np.minimum(i0, n - 1)
        a, b = self.start[clip] + i0, self.start[clip] + i1
        # Neighbouring frames are a few degrees apart at catalog rates, where normalised
        # lerp differs from slerp by well under 0.01 deg and costs no trigonometry.
        if joints is None:
            qa, qb = self.rotations[a], self.rotations[b]
        else:
            qa, qb = self.rotations[a[..., None], joints], self.rotations[b[..., None], joints]
        sign = np.where(np.einsum("...i,...i->...", qa, qb) < 0, -1.0, 1.0)[..., None]
        f = frac[..., None, None]
        rot = quat.normalize(qa * (1.0 - f) + (sign * f) * qb)
        height = self.height[a] + frac * (self.height[b] - self.height[a])
        sway = self.sway[a] + frac[..., None] * (self.sway[b] - self.sway[a])
        return rot, height, sway


def _state_layers(anim: Animation, seg, frames, agents):
    """(clip, time, weight) arrays (..., LAYERS) for segment ids ``seg`` at frames."""
    cat, opt, bank = anim.catalog, anim.options, anim.bank
    shape = seg.shape + (LAYERS,)
    clip = np.zeros(shape, dtype=np.int64)
    time = np.zeros(shape)
    weight = np.zeros(shape)
    ok = seg >= 0
    segc = np.where(ok, seg, 0)
    state = np.where(ok, anim.seg_state[segc], -1)
    start = anim.seg_start[segc]
    end = anim.seg_end[segc]
    tau = (frames - start) / opt.fps  # seconds since the state began
    length = (end - start) / opt.fps
    clock = (anim.times[frames] + anim.clock_offset[agents]) * anim.rate[agents]
    speed = anim.blend_speed[frames, agents]

    loco = ok & (state == 0)
    if np.any(loco):
        _locomotion(anim, bank, loco, speed, anim.phase[frames, agents], clock, clip, time, weight)
    for code, name in enumerate(anim.states[1:], start=1):
        mask = ok & (state == code)
        if np.any(mask):
            m = cat.motions[name]
            local = clock
            if m.travel and m.facts.speed > 0:
                d0 = anim.distance[start, agents]
                local = (anim.distance[frames, agents] - d0) / m.facts.speed
            elif m.mode == "once":
                local = tau
            # A state that begins or ends with the agent's presence (or the log) has no
            # change to show there: no enter or exit part.
            edges = (anim.seg_previous[segc] >= 0, anim.seg_has_next[segc])
            _parts(bank, m, mask, tau, length, local, edges, clip, time, weight, opt.part_fade)
    return clip, time, weight


def _locomotion(anim, bank, mask, speed, phase, clock, clip, time, weight):
    cat, opt = anim.catalog, anim.options
    idle_w = 1.0 - smoothstep((speed - opt.idle_below) / max(opt.walk_above - opt.idle_below, 1e-9))
    if not cat.gait:
        idle_w = np.ones_like(speed)
    clip[..., 0] = np.where(mask, bank.index[cat.idle], clip[..., 0])
    time[..., 0] = np.where(mask, clock, time[..., 0])
    weight[..., 0] = np.where(mask, idle_w, weight[..., 0])
    if not cat.gait:
        return
    gait = [cat.motions[g] for g in cat.gait]
    speeds = np.array([g.facts.speed for g in gait])
    k = np.clip(np.searchsorted(speeds, speed) - 1, 0, max(len(gait) - 2, 0))
    k1 = np.minimum(k + 1, len(gait) - 1)
    span = np.where(k1 > k, speeds[k1] - speeds[k], 1.0)
    g1 = np.where(k1 > k, np.clip((speed - speeds[k]) / span, 0.0, 1.0), 0.0)
    ids = np.array([bank.index[g.name] for g in gait])
    cycles = np.array([max(1, round(g.duration / g.facts.cycle_time)) for g in gait])
    for layer, which, w in ((1, k, 1.0 - g1), (2, k1, g1)):
        t = np.mod(phase / cycles[which], 1.0) * bank.frames[ids[which]] / bank.fps
        clip[..., layer] = np.where(mask, ids[which], clip[..., layer])
        time[..., layer] = np.where(mask, t, time[..., layer])
        weight[..., layer] = np.where(mask, (1.0 - idle_w) * w, weight[..., layer])


def _parts(bank, m, mask, tau, length, local, edges, clip, time, weight, fade):
    """A motion with optional enter/exit parts: enter, then the body, exit at the end.

    ``edges`` = (has a previous state, has a next state), per item: enter and exit play
    only where there is a change to show, squeezed up to twice their speed when the state
    is short, and not at all when it is shorter still."""
    has_prev, has_next = edges
    d_in = np.where(has_prev, m.enter.duration, 0.0) if m.enter else np.zeros_like(tau)
    d_out = np.where(has_next, m.exit.duration, 0.0) if m.exit else np.zeros_like(tau)
    # Parts play at most twice as fast; a state too short for that just fades to the body.
    too_short = length < 0.5 * (d_in + d_out)
    d_in, d_out = np.where(too_short, 0.0, d_in), np.where(too_short, 0.0, d_out)
    parts = d_in + d_out
    squeeze = np.where(parts > 0, np.minimum(1.0, length / np.maximum(parts, 1e-9)), 1.0)
    t_in, t_out = tau / squeeze, (tau - (length - d_out * squeeze)) / squeeze
    w_in = np.where(d_in > 0, 1.0 - smoothstep((tau - (d_in * squeeze - fade)) / fade), 0.0)
    w_out = np.where((d_out > 0) & (t_out > -fade), smoothstep(t_out / fade), 0.0)
    w_body = np.clip(1.0 - w_in - w_out, 0.0, 1.0)
    for layer, part, t, w in (
        (0, m, local, w_body),
        (1, m.enter, t_in, w_in),
        (2, m.exit, t_out, w_out),
    ):
        if part is None:
            continue
        clip[..., layer] = np.where(mask, bank.index[part.name], clip[..., layer])
        time[..., layer] = np.where(mask, t, time[..., layer])
        weight[..., layer] = np.where(mask, w, weight[..., layer])


def layers(anim: Animation, frames, agents):
    """Weighted clip samples of every (frame, agent): clip ids, times and weights
    (n, a, K), weights summing to 1 where the agent is present.

    The current state fades in over ``transition`` seconds from the previous one, which
    may itself still be fading in from the one before: three states deep, so a state
    shorter than the fade does not pop."""
    opt = anim.options
    fr = np.repeat(np.asarray(frames)[:, None], len(agents), axis=1)
    ag = np.broadcast_to(np.asarray(agents), fr.shape)
    chain, fades = [anim.segment[fr, ag]], []
    for _ in range(2):
        seg = chain[-1]
        segc = np.maximum(seg, 0)
        prev = np.where(seg >= 0, anim.seg_previous[segc], -1)
        tau = (fr - anim.seg_start[segc]) / opt.fps
        length = np.maximum(anim.seg_transition[segc], 1e-9)
        fades.append(np.where(prev >= 0, smoothstep(tau / length), 1.0))
        chain.append(prev)
    share = [fades[0], (1 - fades[0]) * fades[1], (1 - fades[0]) * (1 - fades[1])]
    sampled = [_state_layers(anim, seg, fr, ag) for seg in chain]
    clip = np.concatenate([c for c, _, _ in sampled], axis=-1)
    time = np.concatenate([t for _, t, _ in sampled], axis=-1)
    weight = np.concatenate(
        [w * f[..., None] for (_, _, w), f in zip(sampled, share, strict=True)], -1
    )
    total = weight.sum(axis=-1, keepdims=True)
    weight = np.where(total > 0, weight / np.where(total > 0, total, 1.0), 1.0 / weight.shape[-1])
    return clip, time, weight


def _poses(anim: Animation, frames: np.ndarray, agents: np.ndarray) -> Poses:
    fr = np.repeat(frames[:, None], len(agents), axis=1)
    ag = np.broadcast_to(agents, fr.shape)
    root, blended = _raw_poses(anim, frames, agents)
    sk = anim.catalog.skeleton
    if anim.foot_lock is not None:
        yaw = anim.heading[fr, ag]
        forward = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=-1)
        footlock.apply_offsets(
            blended,
            root,
            sk.offsets,
            footlock.leg_chains(sk, anim.catalog.feet),
            anim.foot_lock[fr, ag].astype(np.float64),
            forward,
        )
    return Poses(frames, root, blended, anim.valid[fr, ag], sk.parents, sk.offsets)


def _raw_poses(anim: Animation, frames: np.ndarray, agents: np.ndarray, joints=None):
    """Root positions (n, a, 3) and local rotations (n, a, J, 4) before foot locking
    (of the ``joints`` listed, if given: the root first)."""
    fr = np.repeat(frames[:, None], len(agents), axis=1)
    ag = np.broadcast_to(agents, fr.shape)
    clip, time, weight = layers(anim, frames, agents)
    blended, h, s = _sample_and_blend(anim.bank, clip, time, weight, joints)
    yaw = anim.heading[fr, ag]
    c, sn = np.cos(yaw), np.sin(yaw)
    plane = anim.plane[fr, ag]
    root = np.stack(
        [
            plane[..., 0] + c * s[..., 0] + sn * s[..., 1],
            anim.height[fr, ag] + h,
            -plane[..., 1] - sn * s[..., 0] + c * s[..., 1],
        ],
        axis=-1,
    )
    blended[..., 0, :] = quat.mul(kinematics.yaw_rotation(yaw), blended[..., 0, :])
    return root, blended


def _sample_and_blend(bank: _Bank, clip, time, weight, joints=None):
    """Sample only the layers that carry weight, then blend per item (frame, agent).

    Most items have one active layer (no blend at all); the rest are packed into a
    (m, K', J, 4) array, K' their largest layer count, for one ``log_blend`` call.
    """
    shape = weight.shape[:-1]
    weight = weight.reshape(-1, weight.shape[-1])
    active = weight > 1e-6
    item, layer = np.nonzero(active)
    rot, height, sway = bank.sample(
        clip.reshape(weight.shape)[item, layer], time.reshape(weight.shape)[item, layer], joints
    )
    w = weight[item, layer]
    n = weight.shape[0]
    h = np.bincount(item, w * height, minlength=n)
    sw = np.stack([np.bincount(item, w * sway[:, k], minlength=n) for k in (0, 1)], axis=-1)
    count = np.bincount(item, minlength=n)
    out = np.empty((n,) + rot.shape[1:])
    first = np.r_[0, np.cumsum(count)[:-1]]
    single = count == 1
    out[single] = rot[first[single]]
    multi = np.flatnonzero(count > 1)
    if multi.size:
        slot = np.arange(len(item)) - first[item]  # position of each sample in its item
        width = int(count.max())
        packed = np.zeros((n, width) + rot.shape[1:])
        packed[..., 0] = 1.0  # unused slots: identity with weight 0
        pw = np.zeros((n, width))
        packed[item, slot] = rot
        pw[item, slot] = w
        q = np.swapaxes(packed[multi], 1, 2)  # (m, J, K', 4)
        out[multi] = quat.log_blend(q, np.broadcast_to(pw[multi][:, None, :], q.shape[:-1]))
    return (out.reshape(shape + rot.shape[1:]), h.reshape(shape), sw.reshape(shape + (2,)))
