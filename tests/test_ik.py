"""Two-bone inverse kinematics (replay.motion.ik)."""

import doctest

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.motion import ik, quat
from replay.motion.kinematics import forward_kinematics

# parent - hip - knee - ankle: a leg hanging from a pelvis joint at the origin
PARENTS = np.array([-1, 0, 1, 2])
OFFSETS = np.array([[0.0, 1.0, 0.0], [0.1, -0.05, 0.0], [0.0, -0.45, 0.0], [0.0, -0.4, 0.0]])


def pose(rng, n):
    """Random, moderately bent leg poses (n, 4, 4) and their world joints."""
    local = quat.from_euler(rng.uniform(-0.6, 0.6, (n, 4, 3)), "XYZ")
    local[:, 2] = quat.from_euler(np.c_[rng.uniform(0.2, 1.5, n), np.zeros((n, 2))], "XYZ")
    grot, gpos = forward_kinematics(PARENTS, local, OFFSETS)
    return local, grot, gpos


def solve(local, grot, gpos, goal):
    axis = quat.apply(grot[:, 2], [1.0, 0.0, 0.0])
    new = local.copy()
    new[:, 1:] = ik.two_bone_ik(gpos[:, 1:], grot, goal, axis=axis)
    return forward_kinematics(PARENTS, new, OFFSETS)


def test_doctests():
    result = doctest.testmod(ik)
    assert result.attempted >= 1 and result.failed == 0


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_reachable_goals_are_reached_and_the_foot_keeps_its_world_rotation(seed):
    rng = np.random.default_rng(seed)
    local, grot, gpos = pose(rng, 16)
    # goals the leg can reach: the ankle moved a little (as foot locking does)
    goal = gpos[:, 3] + rng.uniform(-0.1, 0.1, (16, 3))
    reachable = np.linalg.norm(goal - gpos[:, 1], axis=-1) < 0.9999 * 0.85
    local, grot, gpos, goal = local[reachable], grot[reachable], gpos[reachable], goal[reachable]
    new_rot, new_pos = solve(local, grot, gpos, goal)
    np.testing.assert_allclose(new_pos[:, 3], goal, atol=1e-9)
    assert np.all(quat.angle_between(new_rot[:, 3], grot[:, 3]) < 1e-9)
    np.testing.assert_allclose(new_pos[:, 1], gpos[:, 1])  # the hip does not move
    # bone lengths are kept
    for a, b in ((1, 2), (2, 3)):
        np.testing.assert_allclose(
            np.linalg.norm(new_pos[:, b] - new_pos[:, a], axis=-1),
            np.linalg.norm(gpos[:, b] - gpos[:, a], axis=-1),
        )


def test_an_unreachable_goal_is_aimed_at_with_a_nearly_straight_leg():
    rng = np.random.default_rng(3)
    local, grot, gpos = pose(rng, 8)
    hip = gpos[:, 1]
    direction = rng.normal(size=(8, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    _, new_pos = solve(local, grot, gpos, hip + 5.0 * direction)
    reach = new_pos[:, 3] - hip
    np.testing.assert_allclose(np.linalg.norm(reach, axis=-1), 0.9999 * 0.85, rtol=1e-9)
    np.testing.assert_allclose(reach / np.linalg.norm(reach, axis=-1, keepdims=True), direction)


def test_batched_equals_one_at_a_time_and_a_given_reach_is_used():
    rng = np.random.default_rng(5)
    local, grot, gpos = pose(rng, 6)
    goal = gpos[:, 3] + [0.05, 0.02, -0.04]
    axis = quat.apply(grot[:, 2], [1.0, 0.0, 0.0])
    batch = ik.two_bone_ik(gpos[:, 1:], grot, goal, axis=axis)
    one = np.stack([ik.two_bone_ik(gpos[i, 1:], grot[i], goal[i], axis=axis[i]) for i in range(6)])
    np.testing.assert_allclose(batch, one, atol=1e-12)
    now = np.linalg.norm(gpos[:, 3] - gpos[:, 1], axis=-1)
    new = local.copy()
    new[:, 1:] = ik.two_bone_ik(gpos[:, 1:], grot, goal, axis=axis, reach=now)
    _, pos = forward_kinematics(PARENTS, new, OFFSETS)
    np.testing.assert_allclose(np.linalg.norm(pos[:, 3] - pos[:, 1], axis=-1), now)
