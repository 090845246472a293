import itertools
from functools import cache

import numpy as np
import pytest
from clips import JUMP, RUN, WALK, WALK2, chain_skeleton, cmu, walker
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import MotionError
from replay.motion import joins, kinematics, quat
from replay.motion.bvh import has_tpose_frame
from replay.motion.clips import resample
from replay.motion.seams import measure_join
from replay.motion.skeleton import Clip


def test_loop_keeps_travelling_and_trims_to_duration():
    clip = walker(40, fps=20.0, speed=2.0, wobble=0.0)  # 1.95 s, 3.9 units each pass
    out = joins.loop(clip, 3, transition=0.25)
    assert out.frames == 3 * 40 - 2 * 5
    step = np.linalg.norm(np.diff(out.root_positions, axis=0), axis=1)
    assert np.allclose(step, 0.1)  # a steady walker stays steady through the seams
    assert out.root_positions[-1, 2] == pytest.approx((out.frames - 1) * 0.1)
    timed = joins.loop(clip, duration=5.0, transition=0.25)
    assert timed.duration == pytest.approx(5.0)
    with pytest.raises(MotionError, match="exactly one of n"):
        joins.loop(clip)
    with pytest.raises(MotionError, match=r"n must be a whole number >= 1, got 1.5"):
        joins.loop(clip, 1.5)


# ------------------------------------------------------------------------------- join
def test_hard_cut_carries_root_on_with_b_first_delta_and_heading():
    a = walker(30, speed=1.5, yaw=0.4, wobble=0.0)
    b = walker(20, speed=3.0, yaw=-1.2, wobble=0.0)
    out, (seam,) = joins.join_seams(a, b, transition=0.0)
    assert out.frames == 50 and seam == joins.Seam(30, 0)
    steps = np.diff(out.root_positions, axis=0)
    assert np.allclose(np.linalg.norm(steps[29:], axis=1), 0.1)  # b's own first delta
    assert np.allclose(np.linalg.norm(steps[:29], axis=1), 0.05)
    assert np.allclose(kinematics.heading(out), 0.4)  # b turned onto a's heading
    assert np.allclose(np.arctan2(steps[:, 0], steps[:, 2]), 0.4)  # and travels that way
    assert np.allclose(out.root_positions[:, 1], 10.0)


def turned(clip, yaw, shift):
    """The clip turned about +Y through the origin and moved on the ground plane."""
    rot = clip.rotations.copy()
    rot[:, 0] = quat.mul(kinematics.yaw_rotation(yaw), rot[:, 0])
    pos = clip.positions.copy()
    pos[:, 0] = quat.apply(kinematics.yaw_rotation(yaw), pos[:, 0]) + [shift[0], 0.0, shift[1]]
    return Clip(clip.skeleton, rot, pos, clip.fps)


@settings(max_examples=20, deadline=None)
@given(
    yaw=st.floats(-np.pi, np.pi),
    x=st.floats(-50, 50),
    z=st.floats(-50, 50),
    transition=st.sampled_from([0.0, 0.1, 0.4]),
)
def test_join_ignores_where_b_starts_and_faces(yaw, x, z, transition):
    a, b = walker(30, speed=1.5, yaw=0.4), walker(25, speed=2.0, yaw=-1.0, wobble=0.5)
    ref = joins.join(a, b, transition=transition)
    out = joins.join(a, turned(b, yaw, (x, z)), transition=transition)
    assert np.all(quat.angle_between(out.rotations, ref.rotations) < 1e-9)
    assert np.allclose(out.positions, ref.positions, atol=1e-9)


def test_join_three_clips_left_fold_and_other_fps():
    a, b = walker(40, fps=30.0), walker(30, fps=60.0, yaw=2.0)
    c = walker(25, fps=30.0, speed=2.0)
    out, seams = joins.join_seams(a, b, c, transition=0.2)
    assert out.fps == 30.0
    b_frames = resample(b, 30.0).frames  # 15
    assert [s.frame for s in seams] == [34, 34 + b_frames - 6]
    assert out.frames == 40 + b_frames + 25 - 12
    for seam in seams:
        m = measure_join(out, seam.frame, transition_frames=seam.transition_frames)
        assert m.facing_step_seam_deg < 1e-6 and m.root_step_seam < 0.07


def test_join_rejects_other_topology_naming_joints():
    a = walker(10)
    other = chain_skeleton(4, names=["j0", "j1", "arm", "hand"])
    b = walker(10, skeleton=other)
    with pytest.raises(
        MotionError,
        match=r"run.bvh has a different skeleton from "
        r"walk.bvh: joints differ: 'j2' vs 'arm', 'j3' vs 'hand'",
    ):
        joins.join(a, b, labels=["walk.bvh", "run.bvh"])
    with pytest.raises(MotionError, match="4 vs 3 joints"):
        joins.join(a, walker(10, j=3))


def test_join_uses_first_clip_bone_lengths():
    a = walker(10)
    long_bones = chain_skeleton(4, offsets=np.tile([0.0, 2.0, 0.0], (4, 1)))
    out = joins.join(a, walker(10, skeleton=long_bones), transition=0.0)
    assert np.allclose(out.positions[:, 1:], [0.0, 1.0, 0.0])


def test_join_shortens_fades_that_would_overlap():
    a, b, c = walker(40), walker(10), walker(40)
    out, seams = joins.join_seams(a, b, c, transition=1.0)  # 30 frames asked
    assert seams == (joins.Seam(35, 5), joins.Seam(41, 4))
    assert out.frames == 40 + 10 + 40 - 9
    _, (seam,) = joins.join_seams(walker(5), walker(40), transition=1.0)
    assert seam == joins.Seam(1, 4)


@pytest.mark.mocap
def test_join_drops_cmu_tpose_frames():
    walk, jump = cmu(WALK), cmu(JUMP)
    assert has_tpose_frame(walk) and has_tpose_frame(jump)
    out, (seam,) = joins.join_seams(walk, jump, transition=0.0)
    assert out.frames == (walk.frames - 1) + (jump.frames - 1)
    assert np.all(quat.angle_between(out.rotations[seam.frame], jump.rotations[1])[1:] < 1e-9)
    assert np.allclose(out.rotations[0], walk.rotations[1])
    assert not has_tpose_frame(out)


# -------------------------------------------------------------- join on real capture
@cache
def walk_jump(transition=joins.DEFAULT_TRANSITION):
    out, (seam,) = joins.join_seams(cmu(WALK), cmu(JUMP), transition=transition)
    return (
        out,
        seam,
        measure_join(
            out,
            seam.frame,
            sources=(cmu(WALK), cmu(JUMP)),
            transition_frames=seam.transition_frames,
        ),
    )


@pytest.mark.mocap
def test_walk_jump_root_continuous():
    _, _, m = walk_jump()
    assert m.root_step_seam <= m.root_step_inside_max


@pytest.mark.mocap
def test_walk_jump_ground_speed_change_within_5_percent_of_walk_speed():
    _out, _seam, m = walk_jump()
    walk = cmu(WALK)[1:]
    walk_speed = (
        np.linalg.norm(np.diff(walk.root_positions[:, [0, 2]], axis=0), axis=1).mean() * walk.fps
    )
    assert m.mean_speed_before_seam == pytest.approx(walk_speed, rel=0.02)
    assert m.speed_change_seam <= 0.05 * walk_speed
    # windows straddling the fade's edges see the capture's own stride ripple: no
    # larger there than anywhere inside the two clips
    assert m.speed_change_seam <= m.speed_change_straddling <= m.speed_change_inside_max


@pytest.mark.mocap
def test_walk_jump_facing_and_joint_velocity_continuous():
    _, _, m = walk_jump()
    assert m.facing_step_seam_deg < 2.0
    assert m.angvel_step_seam <= m.angvel_step_inside_max


@pytest.mark.mocap
@pytest.mark.parametrize("names", [(WALK, RUN), (RUN, WALK2), (WALK, RUN, WALK2), (JUMP, WALK)])
def test_other_real_joins_are_continuous(names):
    out, seams = joins.join_seams(*[cmu(n) for n in names])
    for seam, pair in zip(seams, itertools.pairwise(names), strict=True):
        m = measure_join(
            out,
            seam.frame,
            transition_frames=seam.transition_frames,
            sources=[cmu(n) for n in pair],
        )
        assert m.root_step_seam <= m.root_step_inside_max
        assert m.speed_change_seam <= m.speed_change_inside_max
        assert m.facing_step_seam_deg < 2.0
        # 0.1 %: a fade's first frames carry a source's own spike with a weight ~1e-4 off
        assert m.angvel_step_seam <= 1.001 * m.angvel_step_inside_max


@pytest.mark.mocap
def test_join_of_clip_at_other_fps_real():
    jump60 = resample(cmu(JUMP)[1:], 60.0)
    walk = cmu(WALK)
    out, (seam,) = joins.join_seams(walk, jump60)
    assert out.fps == walk.fps
    up = resample(jump60, walk.fps)
    assert out.frames == walk.frames - 1 + up.frames - seam.transition_frames
    m = measure_join(out, seam.frame, transition_frames=seam.transition_frames, sources=[walk, up])
    assert m.facing_step_seam_deg < 2.0 and m.root_step_seam <= m.root_step_inside_max


# ------------------------------------------------------------------------------ blend
def test_blend_weight_one_gives_that_clip():
    a, b = walker(20, yaw=0.3), walker(20, yaw=-1.0, wobble=0.6)
    out = joins.blend([a, b], [1.0, 0.0])
    assert np.all(quat.angle_between(out.rotations, a.rotations) < 1e-9)
    assert np.allclose(out.positions, a.positions)


@settings(max_examples=20, deadline=None)
@given(w=st.floats(0.05, 0.95))
def test_blend_is_symmetric_in_its_inputs(w):
    a, b = walker(15, yaw=0.3), walker(15, yaw=-1.0, wobble=0.6)
    ab = joins.blend([a, b], [w, 1 - w])
    ba = joins.blend([b, a], [1 - w, w])
    assert np.all(quat.angle_between(ab.rotations, ba.rotations) < 1e-9)
    assert np.allclose(ab.positions, ba.positions)


@pytest.mark.mocap
def test_blend_of_identical_clips_is_identity():
    a = cmu(WALK)[1:50]
    out = joins.blend([a, a], [0.5, 0.5])
    assert np.all(quat.angle_between(out.rotations, a.rotations) < 1e-9)
    assert np.allclose(out.positions, a.positions)


def test_blend_halfway_between_two_yaws_and_cut_to_shortest():
    a, b = walker(20, yaw=0.0, wobble=0.0), walker(12, yaw=1.0, wobble=0.0)
    out = joins.blend([a, b], [1.0, 1.0])
    assert out.frames == 12
    assert np.allclose(kinematics.heading(out), 0.5)


def test_blend_per_frame_weights():
    a, b = walker(10, yaw=0.0, wobble=0.0), walker(10, yaw=1.0, wobble=0.0)
    w = np.stack([np.linspace(1, 0, 10), np.linspace(0, 1, 10)], axis=1)
    assert np.allclose(kinematics.heading(joins.blend([a, b], w)), np.linspace(0, 1, 10))


@pytest.mark.parametrize(
    "weights, message",
    [
        ([0.5], r"expected 2 weights \(one per clip\) or an array \(10, 2\), got shape \(1,\)"),
        ([0.5, -0.1], "weights must be >= 0, got -0.1"),
        ([0.0, 0.0], "weights must not all be zero"),
        ([np.nan, 1.0], "weights must be finite"),
        ("ab", "weights must be numbers"),
    ],
)
def test_blend_rejects_bad_weights(weights, message):
    with pytest.raises(MotionError, match=message):
        joins.blend([walker(10), walker(10)], weights)


@pytest.mark.mocap
def test_blend_real_walk_and_run_stays_unit_and_between():
    walk, run = cmu(WALK)[1:], cmu(RUN)[1:]
    out = joins.blend([walk, run], [0.3, 0.7])
    assert out.frames == run.frames
    assert np.allclose(np.linalg.norm(out.rotations, axis=-1), 1.0)
    to_walk = quat.angle_between(out.rotations, walk.rotations[: run.frames])
    to_run = quat.angle_between(out.rotations, run.rotations)
    total = quat.angle_between(walk.rotations[: run.frames], run.rotations)
    assert np.all(to_walk + to_run <= total + 1e-6)  # on (or near) the geodesic
