"""Contact shadows: a dark, soft disc on the floor under every avatar.

The usual crowd-rendering trick for depth: without it a figure's feet float on the
floor and a crawler behind a desk reads as lying on it. Each agent gets an ellipse
fitted to where its joints are over the floor (long under a crawler, round under a
walker), dark in the middle and clear at its rim (per-vertex alpha, blended).
Directional shadow maps (``--shadows``) cost far more (docs/benchmarks.md); these are
``RIM`` triangles an agent.

Layout: the discs are drawn in the same merged mesh as the avatars, *vertex-major* like
the skinned vertices (:mod:`replay.render.skinning`): disc vertex k (0 the centre, 1..RIM
the rim) of slot c is row ``first + k * capacity + c``. World frame Y up, metres.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

RIM = 16  # vertices on a disc's rim
OPACITY = 0.55  # at the centre of a disc under a body on the floor
LIFT_M = 0.015  # above the floor, clear of depth fighting
MARGIN_M = (0.14, 0.11)  # beyond the joints, ahead/behind and to the sides
SMALLEST_M = (0.26, 0.2)  # half axes at least (a standing person)
VERTICES = RIM + 1
_ANGLES = np.linspace(0.0, 2.0 * np.pi, RIM, endpoint=False)


def disc_faces(capacity: int, *, first: int) -> np.ndarray:
    """Triangles (capacity * RIM, 3) int32 of every slot's disc, facing up."""
    c = np.arange(capacity)[:, None]
    k = np.arange(RIM)[None, :]
    centre = first + c
    a = first + (1 + k) * capacity + c
    b = first + (1 + (k + 1) % RIM) * capacity + c
    # Counter-clockwise seen from above (+Y): the rim's angle grows from forward to left.
    return np.stack([centre.repeat(RIM, 1), a, b], axis=-1).reshape(-1, 3).astype(np.int32)


def disc_positions(
    joints: ArrayLike, heading: ArrayLike, floor: ArrayLike, shown: ArrayLike
) -> np.ndarray:
    """Vertex-major disc vertices (VERTICES * C, 3) float32 for C slots.

    ``joints`` (C, J, 3) world joint positions, ``heading`` (C,) radians (0 faces +Z),
    ``floor`` (C,) floor heights, ``shown`` (C,) bool (others collapse to the centre of
    their slot, drawing nothing).
    """
    joints = np.asarray(joints, dtype=np.float64)
    c = joints.shape[0]
    h = np.asarray(heading, dtype=np.float64)
    forward = np.stack([np.sin(h), np.cos(h)], axis=-1)  # world (x, z)
    left = np.stack([np.cos(h), -np.sin(h)], axis=-1)
    xz = joints[..., [0, 2]]
    along = np.einsum("cjk,ck->cj", xz, forward)
    across = np.einsum("cjk,ck->cj", xz, left)
    mid_f = 0.5 * (along.min(axis=1) + along.max(axis=1))
    mid_l = 0.5 * (across.min(axis=1) + across.max(axis=1))
    half_f = np.maximum(0.5 * np.ptp(along, axis=1) + MARGIN_M[0], SMALLEST_M[0])
    half_l = np.maximum(0.5 * np.ptp(across, axis=1) + MARGIN_M[1], SMALLEST_M[1])
    centre = mid_f[:, None] * forward + mid_l[:, None] * left  # (C, 2)
    ring = (
        centre[None]
        + (np.cos(_ANGLES)[:, None, None] * half_f[None, :, None]) * forward[None]
        + (np.sin(_ANGLES)[:, None, None] * half_l[None, :, None]) * left[None]
    )  # (RIM, C, 2)
    xz_all = np.concatenate([centre[None], ring], axis=0)  # (VERTICES, C, 2)
    xz_all = np.where(np.asarray(shown)[None, :, None], xz_all, centre[None])
    out = np.empty((VERTICES, c, 3), dtype=np.float32)
    out[..., 0] = xz_all[..., 0]
    out[..., 1] = (np.asarray(floor, dtype=np.float64) + LIFT_M)[None, :]
    out[..., 2] = xz_all[..., 1]
    return out.reshape(-1, 3)


def disc_colors(opacity: ArrayLike) -> np.ndarray:
    """Vertex-major RGBA (VERTICES * C, 4): black, ``opacity`` (C,) at the centre, clear
    at the rim."""
    opacity = np.asarray(opacity, dtype=np.float32)
    out = np.zeros((VERTICES, opacity.shape[0], 4), dtype=np.float32)
    out[0, :, 3] = opacity
    return out.reshape(-1, 4)


def disc_normals(capacity: int) -> np.ndarray:
    """Vertex-major normals (VERTICES * capacity, 3): straight up."""
    out = np.zeros((VERTICES * capacity, 3), dtype=np.float32)
    out[:, 1] = 1.0
    return out
