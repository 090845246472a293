"""Ground contact in the animation stage: body probes and the raise that keeps them up."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from replay.animation.ground import body_from_mesh, lift, lowest


def cube_body():
    """A 0.2 m cube on joint 1 (rest position (0, 1, 0)) and its centre point, and a
    point on joint 0 at the origin."""
    corners = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (0.9, 1.1) for z in (-0.1, 0.1)])
    vertices = np.concatenate([corners, [[0.0, 1.0, 0.0]], [[0.0, 0.0, 0.0]]])
    heaviest = np.array([1] * 9 + [0])
    return body_from_mesh(vertices, heaviest, np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))


def test_probes_are_the_hull_of_each_joints_points():
    body = cube_body()
    assert len(body) == 9  # the cube's centre is inside its hull
    assert body.groups.tolist() == [0, 1]
    np.testing.assert_allclose(np.abs(body.offsets[body.joints == 1]), 0.1)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-1.0, 1.0))
def test_lowest_probe_matches_rotating_every_point(seed, height):
    body = cube_body()
    rot = Rotation.random(2, random_state=seed)
    q = rot.as_quat(scalar_first=True)
    pos = np.array([[0.0, height, 0.0], [0.3, height + 0.8, -0.2]])
    world = [rot[j].apply(body.offsets[body.joints == j]) + pos[j] for j in (0, 1)]
    expected = min(w[:, 1].min() for w in world)
    assert lowest(body, q, pos) == pytest.approx(expected, abs=1e-12)
    assert lift(body, q, pos, 0.0) == pytest.approx(max(0.0, -expected), abs=1e-12)


def test_lowest_broadcasts_over_frames_and_agents():
    body = cube_body()
    q = Rotation.random(12, random_state=1).as_quat(scalar_first=True).reshape(3, 2, 2, 4)
    pos = np.random.default_rng(2).normal(size=(3, 2, 2, 3))
    batched = lowest(body, q, pos)
    assert batched.shape == (3, 2)
    assert batched[1, 0] == pytest.approx(lowest(body, q[1, 0], pos[1, 0]))
