import doctest

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from replay.errors import MotionError
from replay.motion import quat

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
angle_arrays = arrays(np.float64, st.tuples(st.integers(1, 8), st.just(3)), elements=finite)
quat_arrays = (
    arrays(np.float64, st.tuples(st.integers(1, 8), st.just(4)), elements=st.floats(-1.0, 1.0))
    .filter(lambda q: np.all(np.linalg.norm(q, axis=-1) > 0.1))
    .map(quat.normalize)
)


def same_rotation(a, b, tol=1e-9):
    return np.all(quat.angle_between(a, b) < tol)


def to_scipy(q):
    return Rotation.from_quat(np.asarray(q), scalar_first=True)


def random_quats(rng, n):
    return quat.normalize(rng.normal(size=(n, 4)))


def test_doctests():
    result = doctest.testmod(quat)
    assert result.attempted > 10 and result.failed == 0


@pytest.mark.parametrize("order", ORDERS)
@given(angles=angle_arrays)
def test_from_euler_matches_scipy_intrinsic(order, angles):
    ours = quat.from_euler(angles, order)
    theirs = Rotation.from_euler(order, angles).as_quat(scalar_first=True)
    assert np.allclose(np.abs(np.sum(ours * theirs, axis=-1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_from_euler_degrees(order):
    angles = np.array([[10.0, -35.0, 170.0]])
    assert np.allclose(
        quat.from_euler(angles, order, degrees=True), quat.from_euler(np.radians(angles), order)
    )


@pytest.mark.parametrize("order", ORDERS)
def test_to_euler_round_trip(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-np.pi, np.pi, (500, 3))
    angles[:, 1] /= 2.0
    back = quat.to_euler(quat.from_euler(angles, order), order)
    assert np.allclose(back, angles, atol=1e-10)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("mid", [np.pi / 2, -np.pi / 2])
def test_to_euler_gimbal_lock_gives_same_rotation(order, mid):
    q = quat.from_euler([0.7, mid, -0.4], order)
    back = quat.to_euler(q, order)
    assert np.all(np.isfinite(back))
    assert same_rotation(quat.from_euler(back, order), q, tol=1e-7)


def test_bad_order_message():
    with pytest.raises(MotionError, match=r"3 distinct letters.*got 'XXY'"):
        quat.from_euler([0.0, 0.0, 0.0], "XXY")


@given(q=quat_arrays)
def test_matrix_round_trip_and_scipy(q):
    m = quat.to_matrix(q)
    assert np.allclose(m, to_scipy(q).as_matrix(), atol=1e-12)
    assert same_rotation(quat.from_matrix(m), q, tol=1e-7)


@given(q=quat_arrays, v=arrays(np.float64, 3, elements=finite))
def test_apply_matches_scipy(q, v):
    assert np.allclose(quat.apply(q, v), to_scipy(q).apply(v), atol=1e-9)


@given(a=quat_arrays)
def test_mul_matches_scipy_and_inverse(a):
    b = a[::-1]
    ours = quat.mul(a, b)
    theirs = (to_scipy(a) * to_scipy(b)).as_quat(scalar_first=True)
    assert np.allclose(np.abs(np.sum(ours * theirs, axis=-1)), 1.0, atol=1e-12)
    assert same_rotation(quat.mul(a, quat.inv(a)), quat.identity(len(a)), tol=1e-7)


@given(q=quat_arrays)
def test_exp_log_is_identity_up_to_sign(q):
    back = quat.exp(quat.log(q))
    assert np.allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)


def test_log_exp_small_angles_are_safe():
    v = np.array([[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0], [0.0, -3e-10, 2e-10]])
    q = quat.exp(v)
    assert np.all(np.isfinite(q))
    assert np.allclose(quat.log(q), v, atol=1e-20, rtol=1e-9)
    assert np.allclose(quat.log(-quat.identity()), 0.0)


def test_slerp_hits_both_ends_and_midpoint():
    rng = np.random.default_rng(2)
    a, b = random_quats(rng, 100), random_quats(rng, 100)
    assert np.allclose(quat.slerp(a, b, 0.0), a)
    assert same_rotation(quat.slerp(a, b, 1.0), b, tol=1e-7)
    mid = quat.slerp(a, b, 0.5)
    assert np.allclose(quat.angle_between(a, mid), quat.angle_between(a, b) / 2, atol=1e-9)
    assert np.allclose(np.linalg.norm(mid, axis=-1), 1.0)


def test_slerp_nearly_equal_inputs_and_broadcast_t():
    a = quat.from_euler([0.1, 0.2, 0.3], "XYZ")
    b = quat.from_euler([0.1, 0.2, 0.3 + 1e-9], "XYZ")
    t = np.linspace(0.0, 1.0, 5)
    out = quat.slerp(a, b, t)
    assert out.shape == (5, 4)
    assert np.allclose(np.linalg.norm(out, axis=-1), 1.0)


def test_unroll_makes_series_continuous():
    rng = np.random.default_rng(3)
    q = quat.slerp(random_quats(rng, 1), random_quats(rng, 1), np.linspace(0, 1, 50))
    flipped = q * np.where(rng.random((50, 1)) < 0.5, -1.0, 1.0)
    out = quat.unroll(flipped)
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) >= 0)
    assert np.allclose(np.abs(out), np.abs(q))
    # Along another axis, batched over the first.
    out2 = quat.unroll(np.stack([flipped, flipped]), axis=1)
    assert np.allclose(out2[1], out)


@given(a=quat_arrays, t=st.floats(0.0, 1.0))
def test_two_input_log_blend_with_reference_at_input_is_slerp(a, t):
    b = a[::-1]
    quats = np.stack([a, b], axis=-2)
    blended = quat.log_blend(quats, [1.0 - t, t], reference=a)
    assert np.all(quat.angle_between(blended, quat.slerp(a, b, t)) < 1e-9)


def karcher_mean(quats, weights, iterations=100):
    """Weighted geodesic mean on SO(3), iterated with scipy (independent of quat)."""
    rots = Rotation.from_quat(quats, scalar_first=True)
    mean = rots[int(np.argmax(weights))]
    for _ in range(iterations):
        step = np.sum(weights[:, None] * (mean.inv() * rots).as_rotvec(), axis=0)
        mean = mean * Rotation.from_rotvec(step)
        if np.linalg.norm(step) < 1e-15:
            break
    return mean.as_quat(scalar_first=True)


# The bound is for "nlerp"; "markley" measured 0.012 deg worst on these draws.
@pytest.mark.parametrize(("reference", "bound_degrees"), [("nlerp", 0.01), ("markley", 0.02)])
def test_log_blend_near_karcher_mean_up_to_90_degrees_spread(reference, bound_degrees):
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        centre = random_quats(rng, 1)[0]
        axes = quat.normalize(np.c_[np.zeros(4), rng.normal(size=(4, 3))])[:, 1:]
        # Each input within 45 deg of the centre: pairwise spread up to 90 deg.
        offsets = quat.exp(axes * rng.uniform(0, np.radians(45) / 2, (4, 1)))
        quats = quat.mul(centre, offsets) * rng.choice([-1.0, 1.0], (4, 1))
        weights = rng.dirichlet(np.ones(4))
        blended = quat.log_blend(quats, weights, reference=reference)
        worst = max(worst, float(quat.angle_between(blended, karcher_mean(quats, weights))))
    assert np.degrees(worst) < bound_degrees


@given(q=quat_arrays)
@settings(max_examples=50)
def test_log_blend_is_left_equivariant(q):
    # Inputs 180 deg apart have no unique mean; equivariance holds away from that.
    assume(np.max(quat.angle_between(q[:, None], q[None, :])) < np.radians(150))
    rng = np.random.default_rng(len(q))
    weights = rng.random(len(q)) + 0.01
    g = random_quats(rng, 1)[0]
    left = quat.log_blend(quat.mul(g, q), weights)
    right = quat.mul(g, quat.log_blend(q, weights))
    assert quat.angle_between(left, right) < 1e-9


def test_log_blend_batched_equals_per_item():
    rng = np.random.default_rng(5)
    quats = random_quats(rng, 6 * 5 * 3).reshape(6, 5, 3, 4)
    weights = rng.random((6, 5, 3))
    batched = quat.log_blend(quats, weights)
    for i in range(6):
        for j in range(5):
            assert np.allclose(batched[i, j], quat.log_blend(quats[i, j], weights[i, j]))


def test_log_blend_weights_are_normalised_and_validated():
    rng = np.random.default_rng(6)
    quats = random_quats(rng, 3)
    assert np.allclose(
        quat.log_blend(quats, [2.0, 2.0, 4.0]), quat.log_blend(quats, [0.25, 0.25, 0.5])
    )
    assert same_rotation(quat.log_blend(quats, [0.0, 1.0, 0.0]), quats[1])
    with pytest.raises(MotionError, match=r"one per input.*shape \(2,\)"):
        quat.log_blend(quats, [0.5, 0.5])
    with pytest.raises(MotionError, match=">= 0"):
        quat.log_blend(quats, [0.5, -0.5, 1.0])
    with pytest.raises(MotionError, match="all be zero"):
        quat.log_blend(quats, [0.0, 0.0, 0.0])
    with pytest.raises(MotionError, match="reference must be"):
        quat.log_blend(quats, [1.0, 1.0, 1.0], reference="mean")


vectors = arrays(np.float64, st.tuples(st.integers(1, 6), st.just(3)), elements=finite).filter(
    lambda v: np.all(np.linalg.norm(v, axis=-1) > 0.1)
)


@settings(max_examples=80, deadline=None)
@given(u=vectors, v=vectors)
def test_between_takes_u_onto_v_by_the_shortest_arc(u, v):
    v = v[: len(u)] if len(v) >= len(u) else np.resize(v, u.shape)
    q = quat.between(u, v)
    unit_u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    unit_v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat.apply(q, unit_u), unit_v, atol=1e-9)
    # the shortest arc turns by exactly the angle between the directions
    sin = np.linalg.norm(np.cross(unit_u, unit_v), axis=-1)
    angle = np.arctan2(sin, np.sum(unit_u * unit_v, axis=-1))
    np.testing.assert_allclose(quat.angle(q), angle, atol=1e-7)


def test_between_opposite_and_equal_directions():
    u = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0], [0.3, -0.4, 0.5]])
    half = quat.between(u, -u)
    np.testing.assert_allclose(quat.apply(half, u), -u, atol=1e-12)
    np.testing.assert_allclose(quat.angle(half), np.pi)
    np.testing.assert_allclose(quat.between(u, 3 * u), quat.identity(3), atol=1e-12)
