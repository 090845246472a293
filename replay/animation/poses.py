"""Joint rotations of a window of the schedule: weighted clip samples, blended.

Each present agent at each frame plays up to three weighted clip samples (``LAYERS``)
for its current state and three for each of the two states it may still be fading out
of; they are blended per joint with ``quat.log_blend``, the root put on the simulated
path and turned to the heading, and planted feet held by foot locking.

Conventions: quaternions w-x-y-z; world frame Y up, metres; a plane point (x, y) is at
world (x, height, -y).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from replay.animation import footlock, ground
from replay.animation.catalog import Catalog
from replay.motion import kinematics, quat
from replay.motion.curves import smoothstep

if TYPE_CHECKING:  # the schedule imports this module
    from replay.animation.schedule import Animation, Window

LAYERS = 3  # clip samples per state


@dataclass(frozen=True, eq=False)
class Poses:
    """Poses of ``n`` frames for ``a`` agents, ``J`` joints.

    ``frames`` (n,) and ``agents`` (a,) are indices (frames of the animation, agents of
    its log); ``root_positions`` (n, a, 3) world metres; ``rotations`` (n, a, J, 4)
    local, the root's in the world frame; ``valid`` (n, a). ``world``: the world joint
    rotations and positions when they were computed already (ground contact needs them).
    """

    frames: np.ndarray
    agents: np.ndarray
    root_positions: np.ndarray
    rotations: np.ndarray
    valid: np.ndarray
    parents: np.ndarray
    offsets: np.ndarray
    world: tuple | None = None

    def local_positions(self) -> np.ndarray:
        """Local joint translations (n, a, J, 3): offsets, with the root's world position."""
        pos = np.broadcast_to(self.offsets, self.rotations.shape[:-1] + (3,)).copy()
        pos[..., 0, :] = self.root_positions
        return pos

    def global_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint rotations (n, a, J, 4) and positions (n, a, J, 3) by FK."""
        if self.world is not None:
            return self.world
        return kinematics.forward_kinematics(self.parents, self.rotations, self.local_positions())


class ClipBank:
    """Every catalog motion (and its enter/exit parts) stacked for vectorised sampling.

    ``motions`` lists them; ``index`` maps a name to its position; ``frames``, ``loop``
    are per motion; ``rotations`` (sum of frames, J, 4), ``height`` and ``sway`` the
    stacked frames at the catalog's ``fps``.
    """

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

    def sample(
        self, clip: np.ndarray, t: np.ndarray, joints: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


# ------------------------------------------------------------------ layers
def layers(anim: Animation, win: Window) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted clip samples of every (frame, agent) of ``win``: clip ids, times (s) and
    weights, each (n, a, 3 * LAYERS), weights summing to 1 where the agent is present.

    The current state fades in over its transition from the previous one, which may
    itself still be fading in from the one before: three states deep, so a state
    shorter than the fade does not pop."""
    tl = anim.timeline
    chain, fades = [win.run], []
    for _ in range(2):
        run = chain[-1]
        ok = run >= 0
        rc = np.maximum(run, 0)
        prev = np.where(ok, tl.run_previous[rc], -1)
        tau = win.times[:, None] - tl.run_begin[rc]
        length = np.maximum(_transition(anim, rc, prev), 1e-9)
        fades.append(np.where(prev >= 0, smoothstep(tau / length), 1.0))
        chain.append(prev)
    share = [fades[0], (1 - fades[0]) * fades[1], (1 - fades[0]) * (1 - fades[1])]
    sampled = [_state_layers(anim, win, run) for run in chain]
    clip = np.concatenate([c for c, _, _ in sampled], axis=-1)
    time = np.concatenate([t for _, t, _ in sampled], axis=-1)
    weight = np.concatenate(
        [w * f[..., None] for (_, _, w), f in zip(sampled, share, strict=True)], axis=-1
    )
    total = weight.sum(axis=-1, keepdims=True)
    weight = np.where(total > 0, weight / np.where(total > 0, total, 1.0), 1.0 / weight.shape[-1])
    return clip, time, weight


def _transition(anim: Animation, run, prev) -> np.ndarray:
    """Seconds ``run`` fades in from ``prev`` (where there is one)."""
    tl = anim.timeline
    state = tl.run_state[run]
    before = np.where(prev >= 0, tl.run_state[np.maximum(prev, 0)], 0)
    return anim.transitions[before, state]


def _state_layers(anim: Animation, win: Window, run):
    """(clip, time, weight) arrays (n, a, LAYERS) for the state runs ``run`` (-1: none)."""
    tl, cat, opt, bank = anim.timeline, anim.catalog, anim.options, anim.bank
    shape = run.shape + (LAYERS,)
    clip = np.zeros(shape, dtype=np.int64)
    time = np.zeros(shape)
    weight = np.zeros(shape)
    ok = run >= 0
    rc = np.maximum(run, 0)
    state = np.where(ok, tl.run_state[rc], -1)
    tau = win.times[:, None] - tl.run_begin[rc]  # seconds since the state began
    length = tl.run_end[rc] - tl.run_begin[rc]
    agents = win.agents[None, :]
    clock = (win.times[:, None] + anim.clock_offset[agents]) * anim.rate[agents]

    def put(mask, values):
        for out, value in zip((clip, time, weight), values, strict=True):
            out[mask] = value[mask]

    loco = ok & (state == 0)
    if np.any(loco):
        put(loco, _locomotion(anim, win.blend_speed, win.phase, clock))
    for code, name in enumerate(anim.states[1:], start=1):
        mask = ok & (state == code)
        if not np.any(mask):
            continue
        m = cat.motions[name]
        local = clock
        if m.travel and m.facts.speed > 0:
            local = (win.distance - tl.run_begin_distance[rc]) / m.facts.speed
        elif m.mode == "once":
            local = tau
        # A state that begins or ends with the agent's presence (or the log) has no
        # change to show there: no enter or exit part.
        edges = (tl.run_previous[rc] >= 0, tl.run_has_next[rc])
        put(mask, _parts(bank, m, tau, length, local, edges, opt.part_fade_s))
    return clip, time, weight


def _locomotion(anim: Animation, speed, phase, clock):
    """Idle and the gait motions blended by speed: (clip, time, weight) (n, a, LAYERS)."""
    cat, opt, bank = anim.catalog, anim.options, anim.bank
    shape = speed.shape + (LAYERS,)
    clip = np.zeros(shape, dtype=np.int64)
    time = np.zeros(shape)
    weight = np.zeros(shape)
    span = max(opt.walk_above_m_s - opt.idle_below_m_s, 1e-9)
    idle_w = 1.0 - smoothstep((speed - opt.idle_below_m_s) / span)
    if not cat.gait:
        idle_w = np.ones_like(speed)
    clip[..., 0] = bank.index[cat.idle]
    time[..., 0] = clock
    weight[..., 0] = idle_w
    if not cat.gait:
        return clip, time, weight
    gait = [cat.motions[g] for g in cat.gait]
    speeds = np.array([g.facts.speed for g in gait])
    k = np.clip(np.searchsorted(speeds, speed) - 1, 0, max(len(gait) - 2, 0))
    k1 = np.minimum(k + 1, len(gait) - 1)
    gap = np.where(k1 > k, speeds[k1] - speeds[k], 1.0)
    g1 = np.where(k1 > k, np.clip((speed - speeds[k]) / gap, 0.0, 1.0), 0.0)
    ids = np.array([bank.index[g.name] for g in gait])
    # Gait motions have a measured cycle (the catalog checks it).
    cycles = np.array([max(1, round(g.duration / float(g.facts.cycle_time or 1.0))) for g in gait])
    for layer, which, w in ((1, k, 1.0 - g1), (2, k1, g1)):
        clip[..., layer] = ids[which]
        time[..., layer] = np.mod(phase / cycles[which], 1.0) * bank.frames[ids[which]] / bank.fps
        weight[..., layer] = (1.0 - idle_w) * w
    return clip, time, weight


def _parts(bank: ClipBank, m, tau, length, local, edges, fade):
    """A motion with optional enter/exit parts: enter, then the body, exit at the end.

    ``edges`` = (has a previous state, has a next state), per item: enter and exit play
    only where there is a change to show, squeezed up to twice their speed when the state
    is short, and not at all when it is shorter still. Returns (clip, time, weight)."""
    has_prev, has_next = edges
    d_in = np.where(has_prev, m.enter.duration, 0.0) if m.enter else np.zeros_like(tau)
    d_out = np.where(has_next, m.exit.duration, 0.0) if m.exit else np.zeros_like(tau)
    # Parts play at most twice as fast; a state too short for that just fades to the body.
    too_short = length < 0.5 * (d_in + d_out)
    d_in, d_out = np.where(too_short, 0.0, d_in), np.where(too_short, 0.0, d_out)
    total = d_in + d_out
    squeeze = np.where(total > 0, np.minimum(1.0, length / np.maximum(total, 1e-9)), 1.0)
    t_in, t_out = tau / squeeze, (tau - (length - d_out * squeeze)) / squeeze
    w_in = np.where(d_in > 0, 1.0 - smoothstep((tau - (d_in * squeeze - fade)) / fade), 0.0)
    w_out = np.where((d_out > 0) & (t_out > -fade), smoothstep(t_out / fade), 0.0)
    w_body = np.clip(1.0 - w_in - w_out, 0.0, 1.0)
    shape = tau.shape + (LAYERS,)
    clip = np.zeros(shape, dtype=np.int64)
    time = np.zeros(shape)
    weight = np.zeros(shape)
    for layer, part, t, w in (
        (0, m, local, w_body),
        (1, m.enter, t_in, w_in),
        (2, m.exit, t_out, w_out),
    ):
        if part is None:
            continue
        clip[..., layer] = bank.index[part.name]
        time[..., layer] = t
        weight[..., layer] = w
    return clip, time, weight


# ------------------------------------------------------------------ poses
def pose_window(anim: Animation, win: Window) -> Poses:
    """The poses of ``win``, foot locking applied where the window has it, raised where
    the animation's body would go below the floor (:mod:`.ground`)."""
    root, blended = raw_poses(anim, win)
    sk = anim.catalog.skeleton
    if win.foot_lock is not None:
        yaw = win.heading
        forward = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=-1)
        footlock.apply_offsets(
            blended,
            root,
            sk.offsets,
            footlock.leg_chains(sk, anim.catalog.feet),
            win.foot_lock.astype(np.float64),
            forward,
        )
    poses = Poses(win.frames, win.agents, root, blended, win.valid, sk.parents, sk.offsets)
    if anim.body is None or not anim.options.ground_contact:
        return poses
    grot, gpos = poses.global_joints()
    up = np.where(win.valid, ground.lift(anim.body, grot, gpos, win.height), 0.0)
    root[..., 1] += up
    gpos[..., 1] += up[..., None]  # the root carries every joint
    return Poses(
        win.frames, win.agents, root, blended, win.valid, sk.parents, sk.offsets, (grot, gpos)
    )


def leg_poses(anim: Animation, win: Window) -> np.ndarray:
    """Uncorrected toe positions (n, a, feet, 3) of ``win`` (only the legs are sampled)."""
    sk = anim.catalog.skeleton
    chains = footlock.leg_chains(sk, anim.catalog.feet)
    joints = np.unique(np.concatenate(chains))  # the legs' joints: the root first
    slot = {int(j): i for i, j in enumerate(joints)}
    root, rot = raw_poses(anim, win, joints)
    toes = np.zeros(win.valid.shape + (len(chains), 3))
    for k, chain in enumerate(chains):
        _, gpos = footlock.chain_fk(rot, root, sk.offsets, chain, slot)
        toes[:, :, k] = gpos[..., -1, :]
    return toes


def raw_poses(
    anim: Animation, win: Window, joints: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Root positions (n, a, 3) and local rotations (n, a, J, 4) before foot locking
    (of the ``joints`` listed, if given: the root first). Items where an agent is absent
    get the identity rotation at its plane position: nothing is sampled for them."""
    clip, time, weight = layers(anim, win)
    n_joints = anim.catalog.skeleton.offsets.shape[0] if joints is None else len(joints)
    blended = np.zeros(win.valid.shape + (n_joints, 4))
    blended[..., 0] = 1.0
    h = np.zeros(win.valid.shape)
    s = np.zeros(win.valid.shape + (2,))
    ok = win.valid
    if ok.any():
        blended[ok], h[ok], s[ok] = _sample_and_blend(
            anim.bank, clip[ok], time[ok], weight[ok], joints
        )
    yaw = win.heading
    c, sn = np.cos(yaw), np.sin(yaw)
    plane = win.plane
    root = np.stack(
        [
            plane[..., 0] + c * s[..., 0] + sn * s[..., 1],
            win.height + h,
            -plane[..., 1] - sn * s[..., 0] + c * s[..., 1],
        ],
        axis=-1,
    )
    blended[..., 0, :] = quat.mul(kinematics.yaw_rotation(yaw), blended[..., 0, :])
    return root, blended


def _sample_and_blend(bank: ClipBank, clip, time, weight, joints=None):
    """Sample only the layers that carry weight, then blend per item.

    ``clip``, ``time``, ``weight`` are (m, K). Most items have one active layer (no blend
    at all); the rest are packed into a (m', K', J, 4) array, K' their largest layer
    count, for one ``log_blend`` call. Returns rotations (m, J, 4), root heights (m,)
    and sways (m, 2).
    """
    active = weight > 1e-6
    item, layer = np.nonzero(active)
    rot, height, sway = bank.sample(clip[item, layer], time[item, layer], joints)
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
        row = np.full(n, -1)
        row[multi] = np.arange(multi.size)
        blend = row[item] >= 0
        width = int(count.max())
        packed = np.zeros((multi.size, width) + rot.shape[1:])
        packed[..., 0] = 1.0  # unused slots: identity with weight 0
        pw = np.zeros((multi.size, width))
        packed[row[item[blend]], slot[blend]] = rot[blend]
        pw[row[item[blend]], slot[blend]] = w[blend]
        q = np.swapaxes(packed, 1, 2)  # (m', J, K', 4)
        out[multi] = quat.log_blend(q, np.broadcast_to(pw[:, None, :], q.shape[:-1]))
    return out, h, sw
