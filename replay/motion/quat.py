"""Quaternion maths over batched arrays.

Every function takes ``(..., 4)`` float64 arrays in **w, x, y, z** order and broadcasts
over all leading dimensions ("the last dimension is the quaternion, all others are
batch"). Rotations are active and compose left to right as matrices do:
``mul(a, b)`` applies ``b`` first, then ``a``. Angles are radians unless ``degrees=True``.

Euler orders are the six intrinsic Tait-Bryan orders as BVH uses them: ``"ZXY"`` means
``R = Rz(a0) @ Rx(a1) @ Ry(a2)`` with ``angles[..., i]`` about axis ``order[i]`` — the
same as scipy's ``Rotation.from_euler("ZXY", angles)`` (uppercase = intrinsic).

Written here rather than taken from scipy's ``Rotation`` because the motion code needs
w-x-y-z arrays with arbitrary batch shapes, log/exp and weighted log-space blending, and
runs 5-10x faster this way on the sizes we use (see docs/benchmarks.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import MotionError

_AXIS = {"X": 0, "Y": 1, "Z": 2}
# Below this |sin| we switch to series expansions (log, exp, slerp).
_SMALL = 1e-9


def identity(shape: int | tuple[int, ...] = ()) -> np.ndarray:
    """Identity rotations of the given batch shape.

    >>> identity(2)
    array([[1., 0., 0., 0.],
           [1., 0., 0., 0.]])
    """
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    q = np.zeros(shape + (4,))
    q[..., 0] = 1.0
    return q


def normalize(q: ArrayLike) -> np.ndarray:
    """Scale to unit length.

    >>> normalize([2.0, 0.0, 0.0, 0.0])
    array([1., 0., 0., 0.])
    """
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def mul(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b``, then ``a``).

    >>> mul([0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0])  # 180 deg about z, twice
    array([-1.,  0.,  0.,  0.])
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def inv(q: ArrayLike) -> np.ndarray:
    """Inverse of a unit quaternion (its conjugate).

    >>> inv([0.6, 0.8, 0.0, 0.0])
    array([ 0.6, -0.8, -0. , -0. ])
    """
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def apply(q: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by ``q`` (..., 4).

    >>> np.round(apply([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], [1.0, 0.0, 0.0]), 12) + 0.0
    array([0., 1., 0.])
    """
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    # v + w t + u x t with t = 2 u x v, written out: np.cross costs ~60 us a call, which
    # dominated forward kinematics on its small per-level arrays.
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    out = np.empty(np.broadcast_shapes(q.shape[:-1], v.shape[:-1]) + (3,))
    out[..., 0] = vx + w * tx + y * tz - z * ty
    out[..., 1] = vy + w * ty + z * tx - x * tz
    out[..., 2] = vz + w * tz + x * ty - y * tx
    return out


def _order_axes(order: str) -> tuple[int, int, int, float]:
    """Axis indices of an intrinsic Tait-Bryan order and its parity (+1 even, -1 odd)."""
    if not (
        isinstance(order, str)
        and len(order) == 3
        and set(order) <= set(_AXIS)
        and len(set(order)) == 3
    ):
        raise MotionError(
            f"Euler order must be 3 distinct letters of X, Y, Z (intrinsic, "
            f"e.g. 'ZXY'), got {order!r}"
        )
    i, j, k = (_AXIS[c] for c in order)
    parity = 1.0 if (j - i) % 3 == 1 else -1.0
    return i, j, k, parity


def from_euler(angles: ArrayLike, order: str, *, degrees: bool = False) -> np.ndarray:
    """Quaternions from intrinsic Euler angles ``(..., 3)`` in ``order``.

    >>> np.round(from_euler([90.0, 0.0, 0.0], "ZXY", degrees=True), 6)
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    i, j, k, parity = _order_axes(order)
    half = np.asarray(angles, dtype=np.float64) * (np.pi / 360.0 if degrees else 0.5)
    c = np.cos(half)
    s = np.sin(half)
    c0, c1, c2 = c[..., 0], c[..., 1], c[..., 2]
    s0, s1, s2 = s[..., 0], s[..., 1], s[..., 2]
    # Closed form of (c0 + s0 e_i)(c1 + s1 e_j)(c2 + s2 e_k) with e_i e_j = parity * e_k.
    cc, ss, sc, cs = c0 * c1, s0 * s1, s0 * c1, c0 * s1
    out = np.empty(half.shape[:-1] + (4,))
    out[..., 0] = cc * c2 - parity * ss * s2
    out[..., 1 + i] = sc * c2 + parity * cs * s2
    out[..., 1 + j] = cs * c2 - parity * sc * s2
    out[..., 1 + k] = cc * s2 + parity * ss * c2
    return out


def to_euler(q: ArrayLike, order: str, *, degrees: bool = False) -> np.ndarray:
    """Intrinsic Euler angles ``(..., 3)`` in ``order``; the middle angle is in [-90°, 90°].

    At gimbal lock (middle angle ±90°) the last angle is set to 0.

    >>> to_euler(from_euler([10.0, 20.0, 30.0], "YXZ", degrees=True), "YXZ", degrees=True)
    array([10., 20., 30.])
    """
    i, j, k, parity = _order_axes(order)
    m = to_matrix(q)
    sin_mid = parity * m[..., i, k]
    # atan2 with the cosine from the same row stays accurate near +-90 deg (arcsin does not).
    cos_mid = np.hypot(m[..., i, i], m[..., i, j])
    mid = np.arctan2(sin_mid, cos_mid)
    first = np.arctan2(-parity * m[..., j, k], m[..., k, k])
    last = np.arctan2(-parity * m[..., i, j], m[..., i, i])
    locked = cos_mid < 1e-9
    if np.any(locked):
        first = np.where(locked, np.arctan2(m[..., j, i] * np.sign(sin_mid), m[..., j, j]), first)
        last = np.where(locked, 0.0, last)
    out = np.stack([first, mid, last], axis=-1)
    return np.degrees(out) if degrees else out


def to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)``.

    >>> to_matrix([1.0, 0.0, 0.0, 0.0])
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def from_matrix(m: ArrayLike) -> np.ndarray:
    """Unit quaternions (w >= 0) from rotation matrices ``(..., 3, 3)``.

    Shepperd's method: each item takes the branch with the largest pivot, which keeps
    the division well conditioned for every rotation.

    >>> from_matrix(np.eye(3))
    array([1., 0., 0., 0.])
    """
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    pivots = np.stack([m00 + m11 + m22, m00, m11, m22], axis=-1)
    branch = np.argmax(pivots, axis=-1)
    # Candidate quaternions (unnormalised) for each of the four branches.
    d10, d02, d21 = (
        m[..., 1, 0] - m[..., 0, 1],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 2, 1] - m[..., 1, 2],
    )
    s10, s02, s21 = (
        m[..., 1, 0] + m[..., 0, 1],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 2, 1] + m[..., 1, 2],
    )
    cands = np.stack(
        [
            np.stack([1 + m00 + m11 + m22, d21, d02, d10], axis=-1),
            np.stack([d21, 1 + m00 - m11 - m22, s10, s02], axis=-1),
            np.stack([d02, s10, 1 - m00 + m11 - m22, s21], axis=-1),
            np.stack([d10, s02, s21, 1 - m00 - m11 + m22], axis=-1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(cands, branch[..., None, None], axis=-2)[..., 0, :]
    q = normalize(q)
    return np.where(q[..., :1] < 0, -q, q)


def log(q: ArrayLike) -> np.ndarray:
    """Quaternion logarithm ``(..., 3)``: half the rotation angle times the axis.

    >>> np.round(log([np.cos(0.25), np.sin(0.25), 0.0, 0.0]), 12)
    array([0.25, 0.  , 0.  ])
    """
    q = np.asarray(q, dtype=np.float64)
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    half = np.arctan2(n, q[..., :1])
    # half / n -> 1 / w as n -> 0 (w is then +-1 for a unit quaternion).
    small = n < _SMALL
    scale = np.where(small, 1.0 / np.where(small, q[..., :1], 1.0), half / np.where(small, 1.0, n))
    return v * scale


def exp(v: ArrayLike) -> np.ndarray:
    """Inverse of :func:`log`: the unit quaternion ``(cos|v|, sin|v| v/|v|)``.

    >>> exp([0.0, 0.0, 0.0])
    array([1., 0., 0., 0.])
    """
    v = np.asarray(v, dtype=np.float64)
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    out = np.empty(v.shape[:-1] + (4,))
    out[..., :1] = np.cos(theta)
    out[..., 1:] = v * np.sinc(theta / np.pi)  # sinc(x) = sin(pi x) / (pi x), safe at 0
    return out


def angle(q: ArrayLike) -> np.ndarray:
    """Rotation angle in [0, pi] of each quaternion.

    >>> round(float(angle([0.0, 1.0, 0.0, 0.0])), 6)
    3.141593
    """
    q = np.asarray(q, dtype=np.float64)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def angle_between(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Angle in [0, pi] of the rotation taking ``a`` to ``b``.

    >>> float(angle_between([1.0, 0, 0, 0], [-1.0, 0, 0, 0]))  # same rotation
    0.0
    """
    return angle(mul(inv(a), b))


def between(u: ArrayLike, v: ArrayLike, /) -> np.ndarray:
    """Shortest-arc rotation taking direction ``u`` to direction ``v`` (..., 3).

    The inputs need not be unit length. Opposite directions get a half turn about an axis
    perpendicular to ``u`` (any such axis is a shortest arc).

    >>> np.round(between([1.0, 0.0, 0.0], [0.0, 2.0, 0.0]), 6)
    array([0.707107, 0.      , 0.      , 0.707107])
    >>> np.round(apply(between([0.0, 0.0, 1.0], [1.0, 1.0, 0.0]), [0.0, 0.0, 1.0]), 6)
    array([0.707107, 0.707107, 0.      ])
    """
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    lengths = np.sqrt(np.sum(u * u, axis=-1) * np.sum(v * v, axis=-1))
    q = np.concatenate([(lengths + np.sum(u * v, axis=-1))[..., None], np.cross(u, v)], axis=-1)
    opposite = q[..., 0] <= 1e-12 * lengths
    if np.any(opposite):
        # Cross with the coordinate axis u is least aligned with: never parallel to u.
        uo = u[opposite]
        other = np.eye(3)[np.argmin(np.abs(uo), axis=-1)]
        q[opposite] = np.concatenate([np.zeros(uo.shape[:-1] + (1,)), np.cross(uo, other)], -1)
    return normalize(q)


def slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> np.ndarray:
    """Spherical linear interpolation along the shorter arc; ``t`` broadcasts over batch.

    >>> np.round(slerp([1.0, 0, 0, 0], [0.0, 0, 0, 1.0], 0.5), 6)
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    dot = np.einsum("...i,...i->...", q0, q1)
    sign = np.where(dot < 0.0, -1.0, 1.0)  # q1 and -q1 are one rotation: take the short arc
    theta = np.arccos(np.minimum(np.abs(dot), 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    if np.any(near):  # nearly equal inputs: linear weights, renormalised below
        safe = np.where(near, 1.0, sin_theta)
        w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
        w1 = np.where(near, t, np.sin(t * theta) / safe)
    else:
        inv_sin = 1.0 / sin_theta
        w0 = np.sin((1.0 - t) * theta) * inv_sin
        w1 = np.sin(t * theta) * inv_sin
    out = w0[..., None] * q0 + (w1 * sign)[..., None] * q1
    return normalize(out) if np.any(near) else out


def unroll(q: ArrayLike, axis: int = 0) -> np.ndarray:
    """Flip signs so consecutive quaternions along ``axis`` have a non-negative dot.

    Needed before differencing or interpolating a time series: q and -q are the same
    rotation but far apart as 4-vectors.

    >>> unroll(np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [1.0, 0, 0, 0]]))[:, 0]
    array([1., 1., 1.])
    """
    q = np.moveaxis(np.asarray(q, dtype=np.float64), axis, 0)
    if q.shape[0] < 2:
        return np.moveaxis(q.copy(), 0, axis)
    flips = np.sum(q[1:] * q[:-1], axis=-1) < 0.0
    parity = (
        np.concatenate([np.zeros((1,) + flips.shape[1:], dtype=np.int64), np.cumsum(flips, axis=0)])
        % 2
    )
    out = np.where(parity[..., None] == 1, -q, q)
    return np.moveaxis(out, 0, axis)


def _check_weights(weights, n: int) -> np.ndarray:
    w = np.asarray(weights, dtype=np.float64)
    if w.shape[-1:] != (n,):
        raise MotionError(
            f"weights must end in a dimension of {n} (one per input), got shape {w.shape}"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise MotionError("weights must be finite and >= 0")
    total = w.sum(axis=-1, keepdims=True)
    if np.any(total <= 0):
        raise MotionError("weights must not all be zero")
    return w / total


def _nlerp_reference(quats, w) -> np.ndarray:
    # Align every input with the heaviest one before summing, so q and -q agree.
    heaviest = np.take_along_axis(quats, np.argmax(w, axis=-1)[..., None, None], axis=-2)
    signs = np.where(np.sum(quats * heaviest, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    total = np.sum(w[..., None] * signs * quats, axis=-2)
    norm = np.linalg.norm(total, axis=-1, keepdims=True)
    return np.where(norm > _SMALL, total / np.where(norm > _SMALL, norm, 1.0), heaviest[..., 0, :])


def _markley_reference(quats, w) -> np.ndarray:
    # Dominant eigenvector of the weighted outer-product sum (Markley et al. 2007).
    m = np.einsum("...n,...ni,...nj->...ij", w, quats, quats)
    _, vectors = np.linalg.eigh(m)
    return vectors[..., :, -1]


def log_blend(
    quats: ArrayLike, weights: ArrayLike, *, reference: str | ArrayLike = "nlerp"
) -> np.ndarray:
    """Weighted blend in log space about a reference ``s``.

    ``s · exp(Σ wᵢ ln(s⁻¹ qᵢ))`` with each ``s⁻¹ qᵢ`` flipped to w >= 0 and the weights
    normalised to sum 1. With two inputs and ``s`` equal to one of them this is slerp.

    Parameters
    ----------
    quats : array_like, shape (..., N, 4)
    weights : array_like, shape (..., N)
        Non-negative; normalised per group.
    reference : {"nlerp", "markley"} or array_like, shape (..., 4)
        ``"nlerp"``: the sign-aligned, normalised weighted sum (near the mean, cheap);
        ``"markley"``: the dominant eigenvector of Σ wᵢ qᵢ qᵢᵀ; or explicit quaternions.

    Returns
    -------
    ndarray, shape (..., 4)

    >>> q = from_euler([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]], "XYZ")
    >>> np.round(to_euler(log_blend(q, [0.5, 0.5]), "XYZ"), 12) + 0.0
    array([0. , 0. , 0.5])
    """
    quats = np.asarray(quats, dtype=np.float64)
    w = _check_weights(weights, quats.shape[-2])
    if isinstance(reference, str):
        if reference == "nlerp":
            s = _nlerp_reference(quats, w)
        elif reference == "markley":
            s = _markley_reference(quats, w)
        else:
            raise MotionError(
                f"reference must be 'nlerp', 'markley' or quaternions, got {reference!r}"
            )
    else:
        s = normalize(reference)
    rel = mul(inv(s)[..., None, :], quats)
    rel = np.where(rel[..., :1] < 0, -rel, rel)
    return mul(s, exp(np.sum(w[..., None] * log(rel), axis=-2)))
