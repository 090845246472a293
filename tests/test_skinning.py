from functools import cache
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import require_mocap
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import MotionError
from replay.motion import kinematics, quat
from replay.motion.bvh import read_bvh
from replay.render.avatar import PART_NAMES, default_avatar
from replay.render.skinning import Skinner, skinning_transforms, vertex_major_faces

ROOT = Path(__file__).resolve().parents[1]
WALK = "walk_cmu_02_01.bvh"
METHODS = ("linear", "dual_quaternion")


@cache
def walk():
    clip = read_bvh(require_mocap(WALK))
    return clip, default_avatar(clip.skeleton)


@cache
def skinner(method):
    return Skinner(walk()[1], method=method)


def rest_pose():
    clip, avatar = walk()
    j = len(clip.skeleton)
    offsets = clip.skeleton.offsets * avatar.scale
    return kinematics.forward_kinematics(clip.skeleton.parents, quat.identity((j,)), offsets)


def walk_poses(frames):
    """Global joint rotations and positions (metres) of CMU walk frames."""
    clip, avatar = walk()
    return kinematics.forward_kinematics(
        clip.skeleton.parents, clip.rotations[frames], clip.positions[frames] * avatar.scale
    )


@pytest.mark.mocap
@pytest.mark.parametrize("method", METHODS)
def test_rest_pose_reproduces_the_rest_mesh(method):
    avatar = walk()[1]
    vertices, normals = skinner(method)(*rest_pose())
    assert vertices.shape == normals.shape == (avatar.n_vertices, 3)
    np.testing.assert_allclose(vertices, avatar.vertices, atol=1e-5)
    np.testing.assert_allclose(normals, avatar.normals, atol=1e-5)


unit_quats = (
    st.lists(st.floats(-1, 1), min_size=4, max_size=4)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: np.array(q) / np.linalg.norm(q))
)


@pytest.mark.mocap
@settings(max_examples=15, deadline=None)
@given(
    q=unit_quats,
    shift=st.lists(st.floats(-50, 50), min_size=3, max_size=3),
    frame=st.integers(1, 300),
    method=st.sampled_from(METHODS),
)
def test_moving_the_whole_skeleton_moves_the_mesh_rigidly(q, shift, frame, method):
    rot, pos = walk_poses(frame)
    base_v, base_n = skinner(method)(rot, pos)
    moved_v, moved_n = skinner(method)(quat.mul(q, rot), quat.apply(q, pos) + shift)
    np.testing.assert_allclose(moved_v, quat.apply(q, base_v) + shift, atol=2e-4)
    np.testing.assert_allclose(moved_n, quat.apply(q, base_n), atol=2e-4)


@pytest.mark.mocap
@pytest.mark.parametrize("method", METHODS)
def test_batched_equals_one_agent_at_a_time(method):
    rot, pos = walk_poses(np.arange(1, 200, 13))
    vertices, normals = skinner(method)(rot, pos)
    assert vertices.shape == (len(rot), walk()[1].n_vertices, 3)
    for a in range(len(rot)):
        v, n = skinner(method)(rot[a], pos[a])
        np.testing.assert_allclose(vertices[a], v, atol=1e-5)
        np.testing.assert_allclose(normals[a], n, atol=1e-5)


@pytest.mark.mocap
def test_linear_blend_matches_the_textbook_formula():
    # Sum over joints of w_vj (G_j B_j) v, written out with the 4-influence arrays.
    avatar = walk()[1]
    rot, pos = walk_poses(np.array([40, 120]))
    transforms = skinning_transforms(rot, pos, avatar.bind_matrices)  # (A, J, 3, 4)
    m = transforms[:, avatar.joints]  # (A, V, 4, 3, 4)
    homogeneous = np.concatenate([avatar.vertices, np.ones((avatar.n_vertices, 1))], 1)
    expected = np.einsum("vk,avkij,vj->avi", avatar.joint_weights, m, homogeneous)
    np.testing.assert_allclose(skinner("linear")(rot, pos)[0], expected, atol=1e-4)


@pytest.mark.mocap
def test_both_methods_agree_on_ordinary_poses_and_normals_are_unit():
    rot, pos = walk_poses(np.arange(1, 300, 50))
    lbs_v, lbs_n = skinner("linear")(rot, pos)
    dqs_v, dqs_n = skinner("dual_quaternion")(rot, pos)
    # Away from joints they are the same rigid motion; near joints within a centimetre.
    assert np.median(np.linalg.norm(lbs_v - dqs_v, axis=-1)) < 1e-4
    assert np.abs(lbs_v - dqs_v).max() < 0.01
    for n in (lbs_n, dqs_n):
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)


@pytest.mark.mocap
def test_vertices_follow_the_skeleton():
    clip, avatar = walk()
    rot, pos = walk_poses(150)
    vertices, _ = skinner("linear")(rot, pos)
    for part, joint in (("head", "Head"), ("hand", "LeftHand"), ("foot", "RightFoot")):
        own = (
            (avatar.parts == PART_NAMES.index(part))
            & (avatar.joint_weights[:, 0] == 1)
            & (avatar.joints[:, 0] == clip.skeleton.index(joint))
        )
        assert own.sum() > 100
        rest_d = np.linalg.norm(
            avatar.vertices[own] + avatar.bind_matrices[clip.skeleton.index(joint), :3, 3], axis=1
        )
        posed_d = np.linalg.norm(vertices[own] - pos[clip.skeleton.index(joint)], axis=1)
        np.testing.assert_allclose(posed_d, rest_d, atol=1e-5)  # rigid on its joint


def twisted_wrist(degrees):
    clip, avatar = walk()
    skel = clip.skeleton
    local = quat.identity((len(skel),)).copy()
    local[skel.index("LeftHand")] = quat.from_euler(np.radians([degrees, 0.0, 0.0]), "XYZ")
    return kinematics.forward_kinematics(skel.parents, local, skel.offsets * avatar.scale)


@pytest.mark.mocap
def test_dual_quaternions_keep_a_twisted_wrist_from_collapsing():
    # The CMU forearm points along +X in the rest pose; twist the hand 180 deg about it.
    clip, avatar = walk()
    wrist = kinematics.rest_positions(clip.skeleton)[clip.skeleton.index("LeftHand")] * avatar.scale
    near = (
        (avatar.parts == PART_NAMES.index("forearm"))
        & (avatar.vertices[:, 0] > 0)
        & (np.abs(avatar.vertices[:, 0] - wrist[0]) < 0.03)
    )
    rest_r = np.linalg.norm(avatar.vertices[near, 1:] - wrist[1:], axis=1)
    near[near] = rest_r > 1e-3  # not the capsule's pole on the axis
    rest_r = rest_r[rest_r > 1e-3]
    ratio = {}
    for method in METHODS:
        v, _ = skinner(method)(*twisted_wrist(180.0))
        ratio[method] = (np.linalg.norm(v[near, 1:] - wrist[1:], axis=1) / rest_r).min()
    assert ratio["linear"] < 0.2  # measured 0.02: the candy-wrapper collapse
    assert ratio["dual_quaternion"] > 0.99  # measured 1.000


def tube(rings=60, around=32, length=1.0, radius=0.05):
    """A closed cylinder along +X on two joints (at x=0 and x=length/2), blended smoothly."""
    x = np.linspace(0.0, length, rings)
    theta = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    ring = np.stack([np.zeros(around), radius * np.cos(theta), radius * np.sin(theta)], -1)
    vertices = np.concatenate(
        [(ring[None] + x[:, None, None] * [1, 0, 0]).reshape(-1, 3), [[0, 0, 0], [length, 0, 0]]]
    )
    i, j = np.arange(around), (np.arange(around) + 1) % around
    base = np.arange(rings - 1)[:, None] * around
    faces = np.concatenate(
        [
            np.stack(
                [
                    base + i,
                    base + around + j,
                    base + j,
                    base + i,
                    base + around + i,
                    base + around + j,
                ],
                -1,
            ).reshape(-1, 3),
            np.stack([np.full(around, rings * around), i, j], -1),
            np.stack(
                [
                    np.full(around, rings * around + 1),
                    (rings - 1) * around + j,
                    (rings - 1) * around + i,
                ],
                -1,
            ),
        ]
    )[:, [0, 2, 1]]  # outward
    w1 = np.clip((vertices[:, 0] - 0.3 * length) / (0.4 * length), 0, 1)
    w1 = w1 * w1 * (3 - 2 * w1)
    weights = np.stack([1 - w1, w1], -1)
    order = np.argsort(-weights, axis=1)
    bind = np.tile(np.eye(4), (2, 1, 1))
    bind[1, 0, 3] = -0.5 * length
    normals = vertices * [0, 1, 1] / radius
    return SimpleNamespace(
        vertices=vertices,
        normals=normals,
        faces=faces,
        weights=weights,
        joints=order,
        joint_weights=np.take_along_axis(weights, order, 1),
        bind_matrices=bind,
    )


def volume(vertices, faces):
    t = vertices[faces]
    return np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6


def test_dual_quaternions_preserve_volume_under_a_180_degree_twist():
    body = tube()
    rest = volume(body.vertices, body.faces)
    assert rest > 0
    twist = quat.from_euler(np.array([np.pi, 0, 0]), "XYZ")
    rot = np.stack([quat.identity(), twist])
    pos = np.array([[0.0, 0, 0], [0.5, 0, 0]])
    kept = {
        m: volume(Skinner(body, method=m)(rot, pos)[0].astype(np.float64), body.faces) / rest
        for m in METHODS
    }
    assert kept["linear"] < 0.85  # measured 0.794
    assert kept["dual_quaternion"] > 0.99  # measured 0.997
    assert kept["dual_quaternion"] - kept["linear"] > 0.15


@pytest.mark.mocap
def test_vertex_major_faces_draw_every_agent():
    avatar = walk()[1]
    rot, pos = walk_poses(np.array([5, 60, 90]))
    vertices, _ = skinner("linear")(rot, pos)
    buffer = vertices.swapaxes(0, 1).reshape(-1, 3)  # no copy: the skinner's own layout
    assert np.shares_memory(buffer, vertices)
    faces = vertex_major_faces(avatar.faces, 3)
    tris = buffer[faces].reshape(3, -1, 3, 3)
    for a in range(3):
        np.testing.assert_array_equal(tris[a], vertices[a][avatar.faces])


@pytest.mark.mocap
def test_wrong_poses_and_methods_are_reported():
    with pytest.raises(
        MotionError,
        match=r"skinning expects rotations \(A, 31, 4\) and "
        r"positions \(A, 31, 3\) for this avatar's 31 "
        r"joints, got \(2, 30, 4\) and \(2, 30, 3\)",
    ):
        skinner("linear")(np.zeros((2, 30, 4)), np.zeros((2, 30, 3)))
    with pytest.raises(
        MotionError, match="skinning method must be one of linear, dual_quaternion, got 'dqs'"
    ):
        Skinner(walk()[1], method="dqs")


@pytest.mark.mocap
@pytest.mark.parametrize("method", METHODS)
def test_the_sign_of_a_joint_quaternion_does_not_matter(method):
    # q and -q are one rotation; forward kinematics may hand either to the skinner.
    rot, pos = walk_poses(np.array([30, 170]))
    flipped = rot.copy()
    flipped[:, ::2] *= -1
    np.testing.assert_allclose(
        skinner(method)(flipped, pos)[0], skinner(method)(rot, pos)[0], atol=1e-5
    )


@pytest.mark.mocap
@pytest.mark.parametrize("method", METHODS)
def test_global_matrices_skin_like_rotations_and_positions(method):
    rot, pos = walk_poses(np.array([12, 99]))
    matrices = np.tile(np.eye(4), rot.shape[:2] + (1, 1))
    matrices[..., :3, :3] = quat.to_matrix(rot)
    matrices[..., :3, 3] = pos
    expected_v, expected_n = skinner(method)(rot, pos)
    v, n = skinner(method).from_matrices(matrices)
    np.testing.assert_allclose(v, expected_v, atol=1e-5)
    np.testing.assert_allclose(n, expected_n, atol=1e-5)
    one_v, _ = skinner(method).from_matrices(matrices[1])
    np.testing.assert_allclose(one_v, expected_v[1], atol=1e-5)
    with pytest.raises(
        MotionError,
        match=r"expects global joint matrices \(A, 31, 4, 4\), "
        r"got \(2, 31, 3, 4\)",
    ):
        skinner(method).from_matrices(matrices[..., :3, :])
