"""Clip operations (replay.motion.clips): resampling, trimming, retargeting by joint
name, loop cuts, splitting the root's travel from the pose."""

import numpy as np
import pytest
from clips import JUMP, WALK, chain_skeleton, cmu, leaf_variant, release_2008, walker
from conftest import require_mocap

from replay import limits
from replay.errors import LimitError, MotionError
from replay.motion import joins, kinematics, quat
from replay.motion.bvh import read_bvh
from replay.motion.clips import (
    cut_loop,
    map_joints,
    resample,
    retarget,
    split_root,
    trim,
)
from replay.motion.seams import measure_join
from replay.motion.skeleton import Clip, Skeleton


def test_resample_up_then_down_is_identity():
    clip = walker(40, fps=30.0)
    up = resample(clip, 120.0)
    assert up.frames == 157 and up.fps == 120.0
    back = resample(up, 30.0)
    assert back.frames == clip.frames
    assert np.all(quat.angle_between(back.rotations, clip.rotations) < 1e-9)
    assert np.allclose(back.positions, clip.positions)


def test_resample_of_constant_spin_is_exact():
    f, rate = 11, 0.7  # rad per second about Y
    t = np.arange(f) / 10.0
    skel = chain_skeleton(2)
    rot = np.stack([kinematics.yaw_rotation(rate * t), quat.identity(f)], axis=1)
    pos = np.broadcast_to(skel.offsets, (f, 2, 3)).copy()
    pos[:, 0, 0] = 3.0 * t
    out = resample(Clip(skel, rot, pos, 10.0), 25.0)
    t2 = np.arange(out.frames) / 25.0
    assert out.frames == 26
    assert np.all(
        quat.angle_between(out.rotations[:, 0], kinematics.yaw_rotation(rate * t2)) < 1e-9
    )
    assert np.allclose(out.root_positions[:, 0], 3.0 * t2)


@pytest.mark.parametrize(
    "fps, message",
    [
        (1e9, r"^walk\.bvh: 1,000,000,000 fps \(resampling rate\); the limit is 10,000 fps"),
        (9000.0, r"^walk\.bvh: 1,800,001 frames \(200 s at 9,000 fps\); the limit is 1,000,000"),
    ],
)
def test_resample_checks_rate_and_frame_count_before_allocating(fps, message):
    clip = walker(frames=2, fps=1 / 200)  # two frames 200 s apart
    with pytest.raises(LimitError, match=message):
        resample(clip, fps, source="walk.bvh")
    with limits.using(frames=20_001):
        assert resample(clip, 100.0).frames == 20_001


def test_resample_rejects_bad_fps():
    with pytest.raises(MotionError, match="fps must be a positive number, got -5"):
        resample(walker(5), -5)


def test_trim_keeps_frames_in_range():
    clip = walker(31, fps=10.0)
    out = trim(clip, 0.5, 1.5)
    assert out.frames == 11
    assert np.array_equal(out.positions, clip.positions[5:16])
    assert trim(clip, 2.0).frames == 11
    with pytest.raises(
        MotionError,
        match=r"trim: need 0 <= start <= end <= 3 s .* got "
        r"start 1 s, end 4 s",
    ):
        trim(clip, 1.0, 4.0)


# ---------------------------------------------------------------- heading and height
@pytest.mark.mocap
def test_retarget_scales_root_by_leg_length():
    walk = read_bvh(require_mocap("walk_cmu_02_01.bvh"))[1:10]
    other = read_bvh(require_mocap("walk_straight_cmu_12_01.bvh"))[1:10]
    target = walk.skeleton.with_offsets(walk.skeleton.offsets * 0.05)
    moved = retarget(other, target, units=0.05)
    assert moved.skeleton is target
    assert np.allclose(moved.rotations, other.rotations)

    def leg(skeleton):  # hips above the lowest joint, standing at rest
        rest = kinematics.rest_positions(skeleton)[: len(skeleton)]
        return rest[0, 1] - rest[:, 1].min()

    expected = leg(target) / (leg(other.skeleton) * 0.05)
    assert abs(expected - 1.0) > 0.01  # subjects 02 and 12 have different legs
    assert np.allclose(moved.positions[:, 0], other.positions[:, 0] * 0.05 * expected)
    assert np.allclose(moved.positions[:, 1:], target.offsets[1:])


@pytest.mark.mocap
def test_map_joints_by_name_keeps_or_drops_unmatched_leaves():
    walk = cmu(WALK)
    other = release_2008(cmu(JUMP))
    m = map_joints(other.skeleton, walk.skeleton)
    assert m.matched == 28 and len(m.source_index) == 31
    assert m.at_rest == ("LeftHandIndex1", "RightHandIndex1", "RThumb")
    assert m.dropped == ("LFingers", "RFingers", "LeftToeTip")
    for j, i in enumerate(m.source_index):
        assert (i < 0) == (walk.skeleton.names[j] in m.at_rest)
        assert i < 0 or other.skeleton.names[i] == walk.skeleton.names[j]
    line = m.describe()
    assert line.startswith("28 of 31 joints matched; at rest: LeftHandIndex1, RightHandIndex1")
    assert "dropped: LFingers, RFingers, LeftToeTip" in line and "root scaled x" in line


@pytest.mark.mocap
def test_retarget_copies_rotations_by_name_and_scales_the_root():
    walk = cmu(WALK)
    other = release_2008(cmu("walk_straight_cmu_12_01.bvh"))
    moved = retarget(other, walk.skeleton)
    assert moved.skeleton is walk.skeleton and moved.frames == other.frames
    names = walk.skeleton.names
    for name in ("Hips", "LeftUpLeg", "Head", "LThumb"):
        j, i = names.index(name), other.skeleton.names.index(name)
        assert np.all(quat.angle_between(moved.rotations[:, j], other.rotations[:, i]) < 1e-12)
    rest = [names.index(n) for n in ("LeftHandIndex1", "RThumb")]
    np.testing.assert_array_equal(moved.rotations[:, rest], quat.identity((other.frames, 2)))
    scale = map_joints(other.skeleton, walk.skeleton).root_scale
    assert abs(scale - 1.0) > 0.01  # subjects 02 and 12 have different legs
    np.testing.assert_allclose(moved.positions[:, 0], other.positions[:, 0] * scale)
    np.testing.assert_allclose(
        moved.positions[:, 1:],
        np.broadcast_to(walk.skeleton.offsets[1:], moved.positions[:, 1:].shape),
    )


@pytest.mark.mocap
def test_a_join_across_releases_is_as_continuous_as_one_within_a_release():
    walk, jump = cmu(WALK), cmu(JUMP)
    mapped = retarget(release_2008(jump)[1:], walk.skeleton)
    out, (seam,) = joins.join_seams(walk, mapped)
    m = measure_join(
        out, seam.frame, transition_frames=seam.transition_frames, sources=(walk, mapped)
    )
    assert m.facing_step_seam_deg < 2.0
    assert m.root_step_seam <= m.root_step_inside_max
    assert m.angvel_step_seam <= 1.001 * m.angvel_step_inside_max


@pytest.mark.mocap
@pytest.mark.parametrize(
    ("variant", "message"),
    [
        (
            {"rename": {"LeftForeArm": "LeftElbow"}},
            r"joint 'LeftHand' hangs from 'LeftForeArm' in one skeleton and from 'LeftElbow' "
            r"in the other; only leaf joints may differ",
        ),
        (
            {"rename": {"Hips": "pelvis"}},
            r"root joint 'pelvis' does not match the skeleton's 'Hips'",
        ),
    ],
)
def test_only_leaves_may_differ(variant, message):
    walk = cmu(WALK)
    with pytest.raises(MotionError, match=message):
        map_joints(leaf_variant(walk, **variant).skeleton, walk.skeleton)
    few = Skeleton(("Hips", "a", "b"), [-1, 0, 1], np.zeros((3, 3)), [()] * 3)
    with pytest.raises(MotionError, match=r"only 1 of 31 joints found by name"):
        map_joints(few, walk.skeleton)


@pytest.mark.mocap
def test_cut_loop_closes_a_walk_and_split_root_takes_out_its_travel():
    walk = resample(cmu(WALK)[1:], 60.0)
    loop, advance, (i, j), error = cut_loop(walk, min_seconds=0.8)
    assert j - i == loop.frames >= 48 and error < 10.0
    # closed: the frame after the last is the first again (rotations and height)
    after = np.concatenate([loop.rotations[1:], loop.rotations[:1]])
    step = np.degrees(quat.angle_between(loop.rotations, after)).max(axis=1)
    assert step[-1] <= 1.5 * np.median(step[:-1]) + 0.5
    assert advance[1] == 0.0 and np.hypot(advance[0], advance[2]) > 5.0  # CMU units
    rotations, height, sway, speed = split_root(loop, travel=True, advance=advance)
    assert rotations.shape == loop.rotations.shape and height.shape == (loop.frames,)
    assert speed == pytest.approx(np.hypot(advance[0], advance[2]) * 60.0 / loop.frames)
    np.testing.assert_allclose(sway.mean(axis=0), 0.0, atol=1e-9)
    assert np.abs(sway).max() < 0.1 * speed  # the travel line explains the root's path
    # heading removed: the mean facing of the rotations is +Z
    fwd = quat.apply(rotations[:, 0], kinematics.rest_forward(loop.skeleton))
    h = np.arctan2(fwd[:, 0], fwd[:, 2])
    assert abs(np.arctan2(np.sin(h).mean(), np.cos(h).mean())) < 1e-9
    with pytest.raises(
        MotionError,
        match=r"cut_loop: a loop needs more than 10.0 s of frames, the clip has 2.8\d s",
    ):
        cut_loop(walk, min_seconds=10.0)
    _, _, _, still = split_root(walker(20, speed=1.0), travel=False)
    assert still == 0.0
