"""Foot locking: keep a planted toe where it touched down while the body turns over it.

The animator puts the hips on the simulated path and turns the body with the heading, so
a turn at speed swings the planted foot about the hips. :func:`lock_offsets` runs once per
log (in :func:`replay.animation.schedule.animate`): it evaluates the uncorrected toe positions of
every agent, finds contacts (toe within ``CONTACT_HEIGHT_M`` of the catalog's foot level
and slow) and, for each contact run, the horizontal offset that brings the toe back to
where the run began, capped at ``MAX_OFFSET_M``; after a run the offset fades out over
``RELEASE_S``. :func:`apply_offsets` moves the foot by that offset with two-bone IK on
hip (UpLeg), knee (Leg) and ankle (Foot) in world space, keeping the knee's bend plane
and the foot's world rotation (so the toe moves with the ankle;
:func:`replay.motion.ik.two_bone_ik`). The root is untouched.

The held toe may creep after the clip's own foot (at most ``SLIP_M_S``, slower than
counts as skating) once the correction exceeds ``SLIP_FROM_M``, the correction changes at
most ``RATE_M_S``, and near a straight knee the leg swings about the hip rather than
snapping the knee: locking never adds more than the clips' own angular-velocity steps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from replay.animation.catalog import CONTACT_HEIGHT_M
from replay.errors import SceneError
from replay.motion import quat
from replay.motion.curves import smoothstep
from replay.motion.ik import two_bone_ik
from replay.motion.skeleton import Skeleton

SLIP_M_S = 0.3  # a held toe follows the clip's own foot up to this fast (not skating) ...
SLIP_FROM_M = 0.05  # ... once the correction exceeds this (ramping up to MAX_OFFSET_M)
LOCK_SPEED_M_S = 0.8  # a low toe slower than this plants (the turn adds speed to it)
SWING_SPEED_M_S = 1.5  # ... and one faster than this is lifting or swinging, even if low
RATE_M_S = 1.0  # the correction changes at most this fast (the knee does not snap)
KNEE_SIN = 0.5  # below this sine of the knee's bend, reach changes are damped
REACH = 0.985  # of the straight leg: near it the knee angle is ill-conditioned
MAX_OFFSET_M = 0.15  # largest correction: more would snap the knee
RELEASE_S = 0.15  # the correction fades out over this after a contact ends


def leg_chains(skeleton: Skeleton, feet: Sequence[int]) -> list[list[int]]:
    """Joint indices from the root to each toe (root, ..., UpLeg, Leg, Foot, Toe)."""
    chains = []
    for toe in feet:
        chain, j = [], int(toe)
        while j >= 0:
            chain.append(j)
            j = int(skeleton.parents[j])
        if len(chain) < 4:
            raise SceneError(
                f"catalog skeleton: foot {skeleton.names[toe]} has no "
                f"hip-knee-ankle chain above it to lock (set foot_lock = false)"
            )
        chains.append(chain[::-1])
    return chains


def chain_fk(
    rotations: np.ndarray,
    root: np.ndarray,
    offsets: np.ndarray,
    chain: Sequence[int],
    slot: Mapping[int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (..., L, 4) and positions (..., L, 3) along one joint chain.

    ``slot`` maps joint index -> index into ``rotations`` when they hold a subset."""
    at = (lambda j: j) if slot is None else slot.__getitem__
    grot = [rotations[..., at(chain[0]), :]]
    gpos = [root]
    for j in chain[1:]:
        gpos.append(gpos[-1] + quat.apply(grot[-1], np.broadcast_to(offsets[j], gpos[-1].shape)))
        grot.append(quat.mul(grot[-1], rotations[..., at(j), :]))
    return np.stack(grot, axis=-2), np.stack(gpos, axis=-2)


def lock_offsets(
    toes: np.ndarray, floor: np.ndarray, valid: np.ndarray, fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal toe offsets (F, A, feet, 2) (world x, z) that hold planted toes, and
    where a toe is held (F, A, feet).

    ``toes``: uncorrected toe positions (F, A, feet, 3); ``floor``: contact level
    (F, A); ``valid``: (F, A). One pass over frames, vectorised over agents and feet.
    """
    f, a, k, _ = toes.shape
    flat = toes[..., [0, 2]]
    speed = np.zeros((f, a, k))
    speed[1:] = np.linalg.norm(np.diff(flat, axis=0), axis=-1) * fps
    speed[0] = speed[min(1, f - 1)]
    ok = valid[..., None]
    low = ok & (toes[..., 1] - floor[..., None] < CONTACT_HEIGHT_M)
    slow = low & (speed < LOCK_SPEED_M_S)
    hold = low & (speed < SWING_SPEED_M_S)
    out = np.zeros((f, a, k, 2), np.float32)
    planted = np.zeros((f, a, k), bool)
    locked = np.zeros((a, k), bool)
    target = np.zeros((a, k, 2))
    release = np.zeros((a, k, 2))  # offset when the last contact ended
    age = np.full((a, k), 1e9)  # seconds since then
    d = np.zeros((a, k, 2))
    for t in range(f):
        start = ~locked & slow[t]
        # A new contact holds the toe where it is shown now (a release may be fading).
        target = np.where(start[..., None], flat[t] + d, target)
        stop = locked & ~hold[t]
        release = np.where(stop[..., None], d, release)
        age = np.where(stop, 0.0, age + 1.0 / fps)
        locked = (locked & hold[t]) | start
        # The held toe creeps after the clip's own foot, slower than counts as skating,
        # so a foot that shuffles in the clip (idle, crawl) is not held ever further off.
        gap = flat[t] - target
        size = np.linalg.norm(gap, axis=-1, keepdims=True)
        slip = (
            SLIP_M_S / fps * np.clip((size - SLIP_FROM_M) / (MAX_OFFSET_M - SLIP_FROM_M), 0.0, 1.0)
        )
        target = target + gap * np.minimum(1.0, slip / np.maximum(size, 1e-12))
        want = target - flat[t]
        size = np.linalg.norm(want, axis=-1, keepdims=True)
        want = want * np.minimum(1.0, MAX_OFFSET_M / np.maximum(size, 1e-12))
        fade = (1.0 - smoothstep(age / RELEASE_S))[..., None] * release
        step = np.where(locked[..., None], want, fade) - d
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        d = d + step * np.minimum(1.0, RATE_M_S / fps / np.maximum(size, 1e-12))
        d = np.where(ok[t][..., None], d, 0.0)
        release = np.where(ok[t][..., None], release, 0.0)
        out[t] = d
        planted[t] = locked
    return out, planted


def _unit(v, eps=1e-9):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), eps)


def apply_offsets(
    rotations: np.ndarray,
    root: np.ndarray,
    offsets: np.ndarray,
    chains: Sequence[Sequence[int]],
    shift: np.ndarray,
    forward: np.ndarray,
) -> None:
    """Move each foot by ``shift`` (n, A, feet, 2) with two-bone IK, in place on local
    ``rotations`` (n, A, J, 4). ``forward``: (n, A, 3) body forward, for a straight leg."""
    for k, chain in enumerate(chains):
        mask = np.any(np.abs(shift[..., k, :]) > 1e-6, axis=-1)
        if not mask.any():
            continue
        rot = rotations[mask]  # (m, J, 4)
        sub = chain[-4:]  # UpLeg, Leg, Foot, Toe
        grot, gpos = chain_fk(rot, root[mask], offsets, chain)
        hip, knee, ankle = gpos[:, -4], gpos[:, -3], gpos[:, -2]
        s = shift[mask][:, k]
        goal = ankle + np.stack([s[:, 0], np.zeros(len(s)), s[:, 1]], axis=-1)
        thigh, shin = knee - hip, ankle - knee
        l1 = np.linalg.norm(thigh, axis=-1)
        l2 = np.linalg.norm(shin, axis=-1)
        axis = np.cross(thigh, shin)
        straight = np.linalg.norm(axis, axis=-1) < 1e-6 * l1 * l2
        side = np.cross(forward[mask], ankle - hip)
        axis = _unit(np.where(straight[:, None], side, axis))
        now = np.linalg.norm(ankle - hip, axis=-1)
        reach = np.clip(
            np.linalg.norm(goal - hip, axis=-1),
            np.abs(l1 - l2) + 1e-4,
            np.maximum((l1 + l2) * REACH, now),
        )
        cos_now = np.clip(np.einsum("...i,...i->...", thigh, shin) / (l1 * l2), -1, 1)
        # Near a straight knee, a small change of reach takes a large change of the knee
        # angle: there the leg mostly swings about the hip instead (the foot moves on a
        # sphere, slightly up or down, rather than the knee snapping).
        sin_now = np.sqrt(1.0 - cos_now**2)
        reach = now + (reach - now) * np.clip(sin_now / KNEE_SIN, 0.0, 1.0)
        local = rot.copy()
        local[:, sub[:3]] = two_bone_ik(
            gpos[:, -4:-1], grot[:, -5:-1], goal, axis=axis, reach=reach
        )
        rotations[mask] = local
