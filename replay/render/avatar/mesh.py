"""Mesh primitives of the default avatar: closed lofted tubes and tapered capsules.

Metres; faces counter-clockwise seen from outside.
"""

from __future__ import annotations

import numpy as np

TUBE_AROUND = 16


def frame(axis: np.ndarray, hint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit (u, v) perpendicular to ``axis`` with u as close to ``hint`` as possible."""
    u = hint - axis * (hint @ axis)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def loft(
    centres: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    half_u: np.ndarray,
    half_v: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
    *,
    around: int,
    power: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed tube through rings (superellipse cross-sections) capped by two poles.

    ``centres`` (K, 3), ``u``/``v`` (3,) or (K, 3) with (u, v, start->end) right-handed,
    ``half_u``/``half_v`` (K,). Returns vertices (K * around + 2, 3) and faces.
    """
    theta = np.linspace(0.0, 2.0 * np.pi, around, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    cu = np.sign(c) * np.abs(c) ** (2.0 / power)
    sv = np.sign(s) * np.abs(s) ** (2.0 / power)
    u, v = np.broadcast_to(u, centres.shape), np.broadcast_to(v, centres.shape)
    rings = (
        centres[:, None]
        + (half_u[:, None] * cu)[..., None] * u[:, None]
        + (half_v[:, None] * sv)[..., None] * v[:, None]
    )
    verts = np.concatenate([rings.reshape(-1, 3), [start, end]])
    k = len(centres)
    i = np.arange(around)
    j = (i + 1) % around
    ring = np.arange(k - 1)[:, None] * around
    a, b = ring + i, ring + j  # this ring
    quads = np.stack([a, b, b + around, a, b + around, a + around], axis=-1).reshape(-1, 3)
    pole0, pole1 = k * around, k * around + 1
    cap0 = np.stack([np.full(around, pole0), j, i], axis=-1)
    cap1 = np.stack([np.full(around, pole1), (k - 1) * around + i, (k - 1) * around + j], -1)
    return verts, np.concatenate([quads, cap0, cap1]).astype(np.int32)


def capsule(
    a: np.ndarray,
    b: np.ndarray,
    radii: np.ndarray,
    hint: np.ndarray,
    *,
    around: int = TUBE_AROUND,
    cap_rings: int = 3,
    body_rings: int = 5,
) -> tuple[np.ndarray, np.ndarray]:
    """Tapered capsule from ``a`` to ``b``; ``radii`` (start, middle, end) in metres."""
    axis = (b - a) / np.linalg.norm(b - a)
    u, v = frame(axis, hint)
    phi = np.linspace(0.0, 0.5 * np.pi, cap_rings + 1)[1:]  # from the pole to the equator
    t = np.linspace(0.0, 1.0, body_rings)
    r_body = np.interp(t, [0.0, 0.35, 1.0], radii)
    length = np.linalg.norm(b - a)
    along = np.concatenate(
        [-radii[0] * np.cos(phi), t * length, length + radii[2] * np.cos(phi[::-1])]
    )
    r = np.concatenate([radii[0] * np.sin(phi), r_body, radii[2] * np.sin(phi[::-1])])
    centres = a + along[:, None] * axis
    return loft(centres, u, v, r, r, a - radii[0] * axis, b + radii[2] * axis, around=around)


def rounded(length_t: np.ndarray, power: float) -> np.ndarray:
    """1 across the middle of [0, 1], falling to 0 at both ends (rounded closures)."""
    return (1.0 - np.abs(2.0 * length_t - 1.0) ** power) ** (1.0 / power)
