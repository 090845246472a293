import numpy as np
import pytest
from clips import JUMP, WALK, chain_skeleton, cmu, random_tree, walker
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from replay.errors import MotionError
from replay.motion import kinematics, quat
from replay.motion.skeleton import Skeleton


# ------------------------------------------------------------------ forward kinematics
def reference_fk(parents, rot, pos):
    """Plain per-frame, per-joint loop with scipy rotations."""
    f, j = rot.shape[:2]
    grot, gpos = np.zeros((f, j, 4)), np.zeros((f, j, 3))
    for i in range(f):
        mats = [None] * j
        for k in range(j):
            local = Rotation.from_quat(rot[i, k], scalar_first=True)
            if parents[k] < 0:
                mats[k], gpos[i, k] = local, pos[i, k]
            else:
                mats[k] = mats[parents[k]] * local
                gpos[i, k] = gpos[i, parents[k]] + mats[parents[k]].apply(pos[i, k])
            grot[i, k] = mats[k].as_quat(scalar_first=True)
    return grot, gpos


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), j=st.integers(1, 12), f=st.integers(1, 4))
def test_fk_matches_per_joint_scipy_loop(seed, j, f):
    rng = np.random.default_rng(seed)
    parents = random_tree(rng, j)
    rot = quat.normalize(rng.normal(size=(f, j, 4)))
    pos = rng.normal(size=(f, j, 3))
    grot, gpos = kinematics.forward_kinematics(parents, rot, pos)
    ref_rot, ref_pos = reference_fk(parents, rot, pos)
    assert np.allclose(gpos, ref_pos, atol=1e-10)
    assert np.all(quat.angle_between(grot, ref_rot) < 1e-7)


def test_fk_of_a_long_chain_matches_the_loop():
    # Depth levels are found with one sort: a 300-deep chain has 299 levels of one joint.
    rng = np.random.default_rng(7)
    parents = np.arange(-1, 299)
    rot = quat.normalize(rng.normal(size=(1, 300, 4)))
    pos = rng.normal(size=(1, 300, 3))
    grot, gpos = kinematics.forward_kinematics(parents, rot, pos)
    ref_rot, ref_pos = reference_fk(parents, rot, pos)
    assert np.allclose(gpos, ref_pos, atol=1e-8)
    assert np.all(quat.angle_between(grot, ref_rot) < 1e-6)


def test_fk_batched_equals_per_item_and_broadcasts():
    rng = np.random.default_rng(1)
    parents = random_tree(rng, 9)
    rot = quat.normalize(rng.normal(size=(3, 5, 9, 4)))
    pos = rng.normal(size=(9, 3))  # shared offsets broadcast over (agents, frames)
    grot, gpos = kinematics.forward_kinematics(parents, rot, pos)
    assert grot.shape == (3, 5, 9, 4) and gpos.shape == (3, 5, 9, 3)
    for a in range(3):
        r, p = kinematics.forward_kinematics(parents, rot[a], np.broadcast_to(pos, (5, 9, 3)))
        assert np.array_equal(r, grot[a]) and np.array_equal(p, gpos[a])


@pytest.mark.mocap
def test_fk_real_clip_matches_reference_loop():
    clip = cmu(WALK)[1:6]
    grot, gpos = kinematics.forward_kinematics(
        clip.skeleton.parents, clip.rotations, clip.positions
    )
    ref_rot, ref_pos = reference_fk(clip.skeleton.parents, clip.rotations, clip.positions)
    assert np.allclose(gpos, ref_pos, atol=1e-9)
    assert np.all(quat.angle_between(grot, ref_rot) < 1e-7)


def test_fk_rejects_mismatched_shapes():
    with pytest.raises(
        MotionError,
        match=r"expected rotations \(\.\.\., 3, 4\) and "
        r"positions \(\.\.\., 3, 3\), got \(2, 4, 4\)",
    ):
        kinematics.forward_kinematics([-1, 0, 1], np.zeros((2, 4, 4)), np.zeros((2, 3, 3)))


# ---------------------------------------------------------------- heading and height
@pytest.mark.parametrize("yaw", [-2.5, -0.3, 0.0, 1.0, 3.0])
def test_heading_is_root_yaw(yaw):
    clip = walker(5, yaw=yaw)
    assert np.allclose(kinematics.heading(clip), yaw)


@pytest.mark.mocap
def test_rest_forward_from_left_right_names():
    names = ["Hips", "LeftUpLeg", "RightUpLeg"]
    offsets = np.array([[0.0, 0, 0], [0, 0, 1], [0, 0, -1]])  # left is +Z: faces -X
    skel = Skeleton(names, [-1, 0, 0], offsets, [("Zrotation",)] * 3)
    assert np.allclose(kinematics.rest_forward(skel), [-1.0, 0.0, 0.0])
    assert np.allclose(kinematics.rest_forward(chain_skeleton(3)), [0.0, 0.0, 1.0])  # no pairs
    assert np.allclose(kinematics.rest_forward(cmu(WALK).skeleton), [0, 0, 1], atol=0.01)


@pytest.mark.mocap
def test_height_and_units_of_cmu_and_scaled_skeletons():
    skel = cmu(WALK).skeleton
    height = kinematics.rest_height(skel)
    name, scale = kinematics.detect_units(height)
    assert name == "cmu" and 1.3 < height * scale < 1.9
    # the rest-pose height is the standing height of the first real frame, near enough
    standing = kinematics.global_positions(cmu(JUMP)[1:2])[0]
    assert np.ptp(standing[:, 1]) == pytest.approx(
        kinematics.rest_height(cmu(JUMP).skeleton), rel=0.15
    )
    for unit, s in [("m", 1.0), ("cm", 0.01), ("mm", 0.001)]:
        assert kinematics.detect_units(1.75 / s) == (unit, s)
    assert kinematics.detect_units(0.2) is None and kinematics.detect_units(0.0) is None


def test_angular_velocity_of_a_steady_spin_over_any_batch():
    # 90 deg/s about each joint's own x axis, sign-flipped every other frame
    t = np.arange(10) / 30.0
    q = quat.from_euler(np.stack([0.5 * np.pi * t, 0 * t, 0 * t], -1), "XYZ")
    q[1::2] *= -1
    batch = np.broadcast_to(q[:, None, None], (10, 2, 3, 4))
    omega = kinematics.angular_velocity(batch, fps=30.0)
    assert omega.shape == (9, 2, 3, 3)
    np.testing.assert_allclose(omega, np.broadcast_to([0.5 * np.pi, 0, 0], omega.shape))


@pytest.mark.parametrize(
    ("names", "sides"),
    [
        (["LeftArm", "RightArm", "left_hand", "Right Hand"], ["l", "r", "l", "r"]),
        (["LHipJoint", "RHipJoint", "lFoot", "rFoot"], ["l", "r", "l", "r"]),
        (["L_Foot", "R_Foot", "l.hand", "r-hand"], ["l", "r", "l", "r"]),
        (["foot_l", "foot_r", "Hand.L", "Hand.R", "HandLeft", "HandRight"], list("lrlrlr")),
        (["lhand", "rhand", "lowerback", "root", "rfoot"], ["l", "r", None, None, None]),
        (["mixamorig:LeftFoot", "mixamorig:RightFoot", "Hips", "Spine1"], ["l", "r", None, None]),
        (
            ["Cleft", "Leftover_", "Left", "R", "LowerBack", "Head"],
            [None, "l", None, None, None, None],
        ),
    ],
)
def test_joint_sides_of_common_conventions(names, sides):
    found = kinematics.joint_sides(names)
    assert [s and s[0] for s in found] == sides
    # the two sides of one joint share their key
    keys = {s[1] for s in found if s}
    assert all(s is None or s[1] in keys for s in found)
