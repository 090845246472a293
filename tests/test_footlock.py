"""Foot locking (replay.animation.footlock): contacts held with two-bone leg IK."""

import numpy as np
import pytest

from replay.animation import footlock
from replay.animation.catalog import CONTACT_HEIGHT_M
from replay.animation.metrics import measure_motion
from replay.animation.schedule import AnimationOptions, animate
from replay.errors import SceneError
from replay.motion import kinematics, quat
from replay.motion.skeleton import Skeleton
from replay.simlog.tracks import Tracks

# Hips > UpLeg > Leg > Foot > Toe, one leg, metres
LEG = Skeleton(
    ("Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"),
    [-1, 0, 1, 2, 3],
    [[0, 0, 0], [0.1, -0.05, 0], [0, -0.45, 0], [0, -0.42, 0.02], [0, -0.05, 0.12]],
    [("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")]
    + [("Zrotation", "Yrotation", "Xrotation")] * 4,
)


def test_leg_chains_run_from_the_root_to_each_toe():
    assert footlock.leg_chains(LEG, (4,)) == [[0, 1, 2, 3, 4]]
    with pytest.raises(SceneError, match=r"foot LeftLeg has no hip-knee-ankle chain above it"):
        footlock.leg_chains(LEG, (2,))


def test_chain_fk_equals_forward_kinematics_also_on_a_joint_subset():
    rng = np.random.default_rng(2)
    rot = quat.normalize(rng.normal(size=(7, 5, 4)))
    root = rng.normal(size=(7, 3))
    pos = np.broadcast_to(LEG.offsets, (7, 5, 3)).copy()
    pos[:, 0] = root
    grot, gpos = kinematics.forward_kinematics(LEG.parents, rot, pos)
    chain = [0, 1, 2, 3, 4]
    crot, cpos = footlock.chain_fk(rot, root, LEG.offsets, chain)
    np.testing.assert_allclose(cpos, gpos, atol=1e-12)
    np.testing.assert_allclose(crot, grot, atol=1e-12)
    # rotations held for a subset of joints, found through `slot`
    subset = rot[:, [0, 2, 4, 1, 3]]
    slot = {0: 0, 2: 1, 4: 2, 1: 3, 3: 4}
    _, spos = footlock.chain_fk(subset, root, LEG.offsets, chain, slot)
    np.testing.assert_allclose(spos, gpos, atol=1e-12)


def toe_track(x, *, fps=30.0, height=0.0):
    """(F, 1 agent, 1 foot, 3) toe positions along world x at floor height."""
    x = np.asarray(x, dtype=float)
    return np.stack([x, np.full_like(x, height), np.zeros_like(x)], -1)[:, None, None, :]


def test_a_slow_toe_on_the_floor_is_held_where_it_landed_and_released_smoothly():
    fps = 30.0
    # planted, but shown sliding 0.3 m/s (the turn swinging it), then lifted
    x = np.r_[np.arange(20) * 0.3 / fps, np.full(15, 19 * 0.3 / fps)]
    toes = toe_track(x)
    toes[20:, ..., 1] = 0.3  # lifted: no contact
    offsets, held = footlock.lock_offsets(toes, np.zeros((35, 1)), np.ones((35, 1), bool), fps)
    assert offsets.shape == (35, 1, 1, 2) and held.shape == (35, 1, 1)
    assert held[:20, 0, 0].all() and not held[21:, 0, 0].any()
    shown = x[:20] + offsets[:20, 0, 0, 0]
    # held within the creep allowed (SLIP_M_S once the correction passes SLIP_FROM_M)
    assert np.ptp(shown) < footlock.SLIP_FROM_M + footlock.SLIP_M_S * 20 / fps
    assert np.all(np.abs(offsets[..., 0]) <= footlock.MAX_OFFSET_M + 1e-6)
    # the correction never jumps faster than RATE_M_S, and fades out after release
    step = np.abs(np.diff(offsets[:, 0, 0, 0]))
    assert step.max() <= footlock.RATE_M_S / fps + 1e-6
    assert abs(offsets[-1, 0, 0, 0]) < 1e-6


def test_a_fast_or_high_toe_is_never_held():
    fps = 30.0
    x = np.arange(30) * 2.0 / fps  # 2 m/s: swinging
    for toes in (toe_track(x), toe_track(x * 0.05, height=CONTACT_HEIGHT_M + 0.01)):
        offsets, held = footlock.lock_offsets(toes, np.zeros((30, 1)), np.ones((30, 1), bool), fps)
        assert not held.any() and not offsets.any()


def test_apply_offsets_moves_the_ankle_and_keeps_the_foot_rotation():
    rng = np.random.default_rng(4)
    n = 6
    rot = quat.from_euler(rng.uniform(-0.3, 0.3, (n, 1, 5, 3)), "ZYX")
    rot[..., 2, :] = quat.from_euler([1.0, 0.0, 0.0], "XYZ")  # a bent knee (not damped)
    root = np.zeros((n, 1, 3))
    shift = np.tile([0.04, -0.03], (n, 1, 1, 1))
    before_rot, before = footlock.chain_fk(rot, root, LEG.offsets, [0, 1, 2, 3, 4])
    forward = np.tile([0.0, 0.0, 1.0], (n, 1, 1))
    moved = rot.copy()
    footlock.apply_offsets(moved, root, LEG.offsets, [[0, 1, 2, 3, 4]], shift, forward)
    after_rot, after = footlock.chain_fk(moved, root, LEG.offsets, [0, 1, 2, 3, 4])
    np.testing.assert_allclose(
        after[..., 3, [0, 2]] - before[..., 3, [0, 2]], shift[:, :, 0], atol=2e-3
    )
    assert np.all(quat.angle_between(after_rot[..., 3, :], before_rot[..., 3, :]) < 1e-9)
    np.testing.assert_array_equal(moved[..., 0, :], rot[..., 0, :])  # the root is untouched


def test_foot_lock_holds_a_planted_toe_while_the_body_turns(catalog):
    # Walk a circle of radius 1.5 m at 1.2 m/s: the body turns about the hips at 0.8 rad/s,
    # which without locking swings the planted foot.
    dt, n = 0.1, 60
    t = np.arange(n) * dt
    angle = 1.2 * t / 1.5
    x, y = 1.5 * np.sin(angle), 1.5 * (1.0 - np.cos(angle))
    tracks = Tracks.from_dense(
        np.array([1]),
        t,
        np.stack([x, y], -1)[:, None],
        np.ones((n, 1), bool),
        np.ones((n, 1), np.int16),
        ("idle", "walk"),
        source="corner",
    )
    anim = animate(tracks, catalog)
    win = anim.window()
    assert win.foot_lock is not None
    fr = np.arange(anim.n_frames)
    _, locked = anim.poses(fr).global_joints()
    free = animate(tracks, catalog, AnimationOptions(foot_lock=False))
    assert free.window().foot_lock is None
    free_poses = free.poses(fr)
    _, loose = free_poses.global_joints()
    feet = list(catalog.feet)
    # The root is the simulator's: foot locking leaves it alone.
    assert np.array_equal(anim.poses(fr).root_positions, free_poses.root_positions)
    turning = np.abs(np.gradient(win.heading[:, 0])) * anim.fps > 0.5  # rad/s
    assert turning.sum() >= 30
    # Contact runs of the locked feet: until the correction grows past SLIP_FROM_M (then
    # the toe may creep, slower than counts as skating), the toe stays within 1 cm of
    # where it was planted; over whole runs it moves far less than it would unlocked.
    off = np.linalg.norm(win.foot_lock[:, 0], axis=-1)  # (F, feet)
    held_drift, run_drift, free_drift, runs = 0.0, 0.0, 0.0, 0
    for k, toe in enumerate(feet):
        for start, end in _runs(win.foot_planted[:, 0, k] & turning):
            if end - start < 6:
                continue
            runs += 1
            p = locked[start:end, 0, toe][:, [0, 2]]
            q = loose[start:end, 0, toe][:, [0, 2]]
            drift = np.linalg.norm(p - p[0], axis=-1)
            firm = np.cumsum(off[start:end, k] > footlock.SLIP_FROM_M) == 0
            held_drift = max(held_drift, drift[firm].max())
            run_drift = max(run_drift, drift.max())
            free_drift = max(free_drift, np.linalg.norm(q - q[0], axis=-1).max())
    assert runs >= 3
    assert free_drift > 0.05  # the turn would have swung the foot
    assert held_drift < 0.01
    assert run_drift < 0.5 * free_drift
    # No knee snaps: angular-velocity steps stay within the source motions' own, and the
    # corner no longer skates beyond the clips.
    m = measure_motion(anim)
    assert m.inside_step_max <= m.clip_step_max
    assert m.foot_skating <= m.source_foot_skating


def _runs(mask):
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return zip(edges[::2], edges[1::2], strict=True)
