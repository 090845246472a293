from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import require_mocap
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import MotionError, SceneError
from replay.motion import kinematics
from replay.motion.bvh import read_bvh
from replay.motion.skeleton import Skeleton
from replay.render.avatar import PART_NAMES, default_avatar, default_colors
from replay.render.normals import vertex_normals

ROOT = Path(__file__).resolve().parents[1]
WALK, MAX3DS, SQUAT = (
    "walk_cmu_02_01.bvh",
    "walk_start_stop_cmu3dsmax_131_01.bvh",
    "squat_bend_jumpingjacks_cmu_13_29.bvh",
)
HUMAN = {
    "torso",
    "neck",
    "head",
    "upper_arm",
    "forearm",
    "hand",
    "thigh",
    "shin",
    "foot",
    "hair",
    "pelvis",
}


@cache
def cmu_skeleton(name: str) -> Skeleton:
    return read_bvh(require_mocap(name)).skeleton


@cache
def cmu_avatar(name: str):
    return default_avatar(cmu_skeleton(name))


def skeleton(names, parents, offsets, end_sites=()):
    channels = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")] + [
        ("Zrotation", "Xrotation", "Yrotation")
    ] * (len(names) - 1)
    return Skeleton(
        names,
        parents,
        np.asarray(offsets, float),
        channels,
        tuple((p, np.asarray(o, float)) for p, o in end_sites),
    )


# The eye capsules' inner ends fade into the bone before the Head joint's (the neck).
EYES = {"mixamorig:Neck", "mixamorig:Head", "mixamorig:LeftEye", "mixamorig:RightEye"}


def mixamo_like():
    """A Mixamo-style rig in centimetres: no clavicle-free shortcuts, five-finger hands."""
    names, parents, offsets = [], [], []

    def add(name, parent, offset):
        names.append("mixamorig:" + name)
        parents.append(-1 if parent is None else names.index("mixamorig:" + parent))
        offsets.append(offset)

    add("Hips", None, [0, 100, 0])
    add("Spine", "Hips", [0, 10, 0])
    add("Spine1", "Spine", [0, 12, 0])
    add("Spine2", "Spine1", [0, 13, 0])
    add("Neck", "Spine2", [0, 15, 1])
    add("Head", "Neck", [0, 10, 2])
    add("HeadTop_End", "Head", [0, 19, 1])
    add("LeftEye", "Head", [3, 7, 8])  # short branches of the upper spine: not arms
    add("RightEye", "Head", [-3, 7, 8])
    for side, x in (("Left", 1), ("Right", -1)):
        add(f"{side}Shoulder", "Spine2", [6 * x, 10, 0])
        add(f"{side}Arm", f"{side}Shoulder", [12 * x, 0, 0])
        add(f"{side}ForeArm", f"{side}Arm", [28 * x, 0, 0])
        add(f"{side}Hand", f"{side}ForeArm", [25 * x, 0, 0])
        for finger, z in (("Thumb", 3), ("Index", 2), ("Middle", 0), ("Ring", -2)):
            add(f"{side}Hand{finger}1", f"{side}Hand", [(3 if finger == "Thumb" else 9) * x, 0, z])
            add(f"{side}Hand{finger}2", f"{side}Hand{finger}1", [3.5 * x, 0, 0])
            add(f"{side}Hand{finger}3", f"{side}Hand{finger}2", [3 * x, 0, 0])
        add(f"{side}UpLeg", "Hips", [9 * x, -6, 0])
        add(f"{side}Leg", f"{side}UpLeg", [0, -43, 0])
        add(f"{side}Foot", f"{side}Leg", [0, -42, -2])
        add(f"{side}ToeBase", f"{side}Foot", [0, -8, 12])
        add(f"{side}Toe_End", f"{side}ToeBase", [0, 0, 7])
    return skeleton(names, parents, offsets)


# -------------------------------------------------------------------- invariants
def check_invariants(avatar):
    v, j = avatar.weights.shape
    assert avatar.vertices.shape == (v, 3) and avatar.normals.shape == (v, 3)
    assert np.all(avatar.weights >= 0)
    np.testing.assert_allclose(avatar.weights.sum(axis=1), 1.0, atol=1e-5)
    assert (avatar.weights > 0).sum(axis=1).max() <= 4
    dense = np.zeros((v, j), np.float32)
    np.put_along_axis(dense, avatar.joints, avatar.joint_weights, axis=1)
    np.testing.assert_allclose(dense, avatar.weights, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(avatar.normals, axis=1), 1.0, atol=1e-6)
    assert avatar.faces.min() >= 0 and avatar.faces.max() < v
    # Every part is a closed surface with outward normals: each edge used twice, once
    # in each direction, and positive enclosed volume.
    edges = avatar.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    forward = {tuple(e) for e in edges}
    assert len(forward) == len(edges)
    assert all((b, a) in forward for a, b in edges)
    tri = avatar.vertices[avatar.faces]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert volume > 0


def part_vertices(avatar, name):
    return avatar.vertices[avatar.parts == PART_NAMES.index(name)]


def dominant_names(avatar, name):
    """Heaviest joint's name for each vertex of a part."""
    joints = avatar.joints[avatar.parts == PART_NAMES.index(name), 0]
    return {avatar.skeleton.names[i] for i in joints}


def share(avatar, names, joints):
    """Fraction of the vertices of parts ``names`` whose heaviest joint is in ``joints``."""
    heaviest = avatar.joints[np.isin(avatar.parts, [PART_NAMES.index(n) for n in names]), 0]
    return np.isin(heaviest, [avatar.skeleton.index(j) for j in joints]).mean()


ALL_CMU = (
    WALK,
    MAX3DS,
    SQUAT,
    "walk_cmu_02_02.bvh",
    "run_jog_cmu_02_03.bvh",
    "walk_straight_cmu_12_01.bvh",
    "jump_cmu_16_01.bvh",
    "idle_weight_shift_cmu_140_07.bvh",
    "stand_still_cmu_113_21.bvh",
)


@pytest.mark.mocap
@pytest.mark.parametrize("name", ALL_CMU)
def test_cmu_avatars_are_whole_people(name):
    avatar = cmu_avatar(name)
    check_invariants(avatar)
    assert 2000 <= avatar.n_vertices <= 4000
    assert {PART_NAMES[p] for p in np.unique(avatar.parts)} == HUMAN
    assert avatar.scale == pytest.approx(2.54 / 45)
    height = kinematics.rest_height(avatar.skeleton) * avatar.scale
    extent = np.ptp(avatar.vertices[:, 1])
    assert 0.95 * height < extent < 1.1 * height
    # Head on top, feet at the bottom, hands at the sides.
    assert part_vertices(avatar, "hair")[:, 1].max() == avatar.vertices[:, 1].max()
    assert part_vertices(avatar, "foot")[:, 1].min() == avatar.vertices[:, 1].min()
    hands = part_vertices(avatar, "hand")
    assert hands[:, 0].min() < -0.15 and hands[:, 0].max() > 0.15


@pytest.mark.mocap
def test_bind_matrices_invert_the_rest_pose():
    avatar = cmu_avatar(WALK)
    rest = kinematics.rest_positions(avatar.skeleton)[: len(avatar.skeleton)] * avatar.scale
    moved = avatar.bind_matrices[:, :3, :3] @ rest[..., None] + avatar.bind_matrices[:, :3, 3:]
    np.testing.assert_allclose(moved[..., 0], 0.0, atol=1e-12)
    np.testing.assert_array_equal(avatar.bind_matrices[:, 3], np.tile([0, 0, 0, 1], (31, 1)))


@pytest.mark.mocap
def test_parts_follow_their_own_joints_on_cmu():
    avatar = cmu_avatar(WALK)
    # The head is rigid on Head but for the jaw's underside, which fades into the neck.
    assert dominant_names(avatar, "head") == {"Head", "Neck1", "Neck"}
    assert share(avatar, ("head", "hair"), {"Head"}) > 0.75
    # The wrist end of the hand fades into the forearm; the rest is the hand's own.
    assert dominant_names(avatar, "hand") == {
        "LeftHand",
        "RightHand",
        "LeftForeArm",
        "RightForeArm",
    }
    assert share(avatar, ("hand",), {"LeftHand", "RightHand"}) > 0.85
    assert dominant_names(avatar, "forearm") <= {
        "LeftForeArm",
        "RightForeArm",
        "LeftArm",
        "RightArm",
        "LeftHand",
        "RightHand",
    }
    assert dominant_names(avatar, "thigh") <= {
        "LeftUpLeg",
        "RightUpLeg",
        "LHipJoint",
        "RHipJoint",
        "LeftLeg",
        "RightLeg",
    }
    assert dominant_names(avatar, "foot") <= {
        "LeftFoot",
        "RightFoot",
        "LeftToeBase",
        "RightToeBase",
    }
    assert "Hips" in dominant_names(avatar, "pelvis")
    assert dominant_names(avatar, "torso") <= {"LowerBack", "Spine", "Hips"}
    # Left is +X in the CMU rest pose: left-hand vertices are on that side.
    left = avatar.joints[:, 0] == avatar.skeleton.index("LeftHand")
    assert np.all(avatar.vertices[left, 0] > 0.4)


@pytest.mark.mocap
def test_weights_are_smooth_across_the_elbow():
    avatar = cmu_avatar(WALK)
    skel = avatar.skeleton
    upper, fore = skel.index("LeftArm"), skel.index("LeftForeArm")
    elbow = kinematics.rest_positions(skel)[fore] * avatar.scale
    near = np.linalg.norm(avatar.vertices - elbow, axis=1) < 0.06
    w = avatar.weights[near]
    # Around the joint both bones share the vertices, with intermediate values.
    blended = (w[:, upper] > 0.1) & (w[:, fore] > 0.1)
    assert blended.sum() >= 16
    np.testing.assert_allclose(w[blended][:, [upper, fore]].sum(axis=1), 1.0, atol=1e-5)


@pytest.mark.mocap
def test_arms_down_rig_keeps_hands_below_shoulders():
    avatar = cmu_avatar(MAX3DS)
    hands, upper = part_vertices(avatar, "hand"), part_vertices(avatar, "upper_arm")
    assert hands[:, 1].max() < upper[:, 1].min()
    assert share(avatar, ("hand",), {"LeftWrist", "RightWrist"}) > 0.85


def test_mixamo_like_rig_in_centimetres_gets_hands_covering_fingers():
    avatar = default_avatar(mixamo_like())
    check_invariants(avatar)
    assert avatar.scale == 0.01
    # No stray finger bones; the eyes are small capsules of their own.
    assert {PART_NAMES[p] for p in np.unique(avatar.parts)} == HUMAN | {"bone"}
    bones = avatar.parts == PART_NAMES.index("bone")
    assert {avatar.skeleton.names[j] for j in avatar.joints[bones, 0]} <= EYES
    hand = part_vertices(avatar, "hand")
    assert hand[:, 0].max() == pytest.approx(avatar.vertices[:, 0].max())
    assert share(avatar, ("head", "hair"), {"mixamorig:Head"}) > 0.75
    assert dominant_names(avatar, "head") == {"mixamorig:Head", "mixamorig:Neck"}


def test_extra_bones_of_a_humanoid_get_capsules():
    base = mixamo_like()
    names = list(base.names) + ["Tail1", "Tail2"]
    parents = list(base.parents) + [0, len(base.names)]
    offsets = np.concatenate([base.offsets, [[0, -5, -10], [0, -5, -20]]])
    avatar = default_avatar(skeleton(names, parents, offsets), scale=0.01)
    check_invariants(avatar)
    bones = avatar.parts == PART_NAMES.index("bone")
    assert bones.any()
    assert {avatar.skeleton.names[j] for j in avatar.joints[bones, 0]} <= EYES | {
        "mixamorig:Hips",
        "Tail1",
        "Tail2",
    }


def test_non_humanoid_gets_a_capsule_along_every_bone():
    # A four-legged table-like rig: nothing like two legs and two arms.
    names = ["root", "a", "b", "c", "d", "top"]
    offsets = [
        [0, 0.5, 0],
        [0.4, -0.5, 0.3],
        [-0.4, -0.5, 0.3],
        [0.4, -0.5, -0.3],
        [-0.4, -0.5, -0.3],
        [0, 0.6, 0],
    ]
    avatar = default_avatar(
        skeleton(names, [-1, 0, 0, 0, 0, 0], offsets, [(5, [0, 0.2, 0])]), scale=1.0
    )
    check_invariants(avatar)
    assert set(np.unique(avatar.parts)) == {PART_NAMES.index("bone")}
    rest = kinematics.rest_positions(avatar.skeleton)
    for node in range(1, len(rest)):  # each bone's midpoint lies inside its capsule
        parent = avatar.skeleton.parents[node] if node < 6 else 5
        mid = 0.5 * (rest[node] + rest[parent])
        assert np.linalg.norm(avatar.vertices - mid, axis=1).min() < 0.1


@pytest.mark.mocap
def test_explicit_scale_sizes_the_figure():
    skel = cmu_skeleton(WALK)
    small, large = default_avatar(skel, scale=0.05), default_avatar(skel, scale=0.1)
    np.testing.assert_allclose(large.vertices, 2 * small.vertices, rtol=1e-9, atol=1e-12)


@pytest.mark.mocap
def test_bad_scales_and_skeletons_are_reported():
    skel = cmu_skeleton(WALK)
    with pytest.raises(SceneError, match=r"avatar scale must be a positive number.*got -1"):
        default_avatar(skel, scale=-1)
    tiny = replace(
        skel, offsets=skel.offsets * 1e-6, end_sites=tuple((p, o * 1e-6) for p, o in skel.end_sites)
    )
    with pytest.raises(
        SceneError,
        match=r"cannot tell the skeleton's units from its rest "
        r"height 2\.\d+e-05; give the avatar a scale",
    ):
        default_avatar(tiny)
    flat = skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [0, 0, 0]])
    with pytest.raises(MotionError, match="every joint of the rest pose is at the same"):
        default_avatar(flat, scale=1.0)


@pytest.mark.mocap
def test_colours_and_normals():
    avatar = cmu_avatar(WALK)
    colours = default_colors(avatar, shirt=(1, 2, 3))
    assert colours.shape == (avatar.n_vertices, 4) and colours.dtype == np.uint8
    assert np.all(colours[avatar.parts == PART_NAMES.index("torso")] == [1, 2, 3, 255])
    # Normals point away from the head's centre over the hair (convex there).
    head = avatar.parts == PART_NAMES.index("hair")
    centre = avatar.vertices[head].mean(axis=0)
    outward = np.einsum("ij,ij->i", avatar.normals[head], avatar.vertices[head] - centre)
    assert np.all(outward > 0)
    np.testing.assert_allclose(vertex_normals(avatar.vertices, avatar.faces), avatar.normals)


@pytest.mark.mocap
def test_z_up_rest_pose_falls_back_to_capsules():
    # The humanoid rules assume a Y-up rest pose; a Z-up one still gets a body.
    skel = cmu_skeleton(WALK)
    turn = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    z_up = replace(
        skel,
        offsets=skel.offsets @ turn.T,
        end_sites=tuple((p, o @ turn.T) for p, o in skel.end_sites),
    )
    avatar = default_avatar(z_up)
    check_invariants(avatar)
    assert set(np.unique(avatar.parts)) == {PART_NAMES.index("bone")}
    np.testing.assert_allclose(np.ptp(avatar.vertices[:, 2]), 1.44, atol=0.1)


@st.composite
def random_rigs(draw):
    """Any tree of 2-14 joints, some bones of zero length, with or without End Sites."""
    j = draw(st.integers(2, 14))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, j)]
    coords = st.floats(-1.0, 1.0, allow_nan=False).map(lambda x: round(x, 2))
    offsets = [[0.0, 0.0, 0.0]] + [
        [0.0, 0.0, 0.0] if draw(st.booleans()) and i > 1 else [draw(coords) for _ in range(3)]
        for i in range(1, j)
    ]
    leaves = [i for i in range(j) if i not in parents]
    ends = [(i, [draw(coords) for _ in range(3)]) for i in leaves if draw(st.booleans())]
    return skeleton([f"j{i}" for i in range(j)], parents, offsets, ends)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(rig=random_rigs())
def test_any_rig_gets_a_valid_skinned_body(rig):
    try:
        avatar = default_avatar(rig, scale=1.0)
    except MotionError as err:  # only a rig with no bone at all may be refused
        assert "same point" in str(err) or "no bone longer than zero" in str(err)
        assert np.ptp(kinematics.rest_positions(rig), axis=0).max() < 1e-3
        return
    check_invariants(avatar)


@pytest.mark.slow
@pytest.mark.mocap
@settings(max_examples=25, deadline=None)
@given(
    stretch=st.lists(st.floats(0.7, 1.4), min_size=31, max_size=31),
    name=st.sampled_from([WALK, MAX3DS]),
)
def test_other_body_proportions_still_make_a_person(stretch, name):
    # Every bone of a real rig lengthened or shortened on its own, as other subjects are.
    skel = cmu_skeleton(name)
    rig = replace(skel, offsets=skel.offsets * np.array(stretch)[:, None])
    avatar = default_avatar(rig, scale=2.54 / 45)
    check_invariants(avatar)
    assert {PART_NAMES[p] for p in np.unique(avatar.parts)} == HUMAN
