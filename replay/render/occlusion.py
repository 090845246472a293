"""Lines of sight through a building: how far along a segment it is clear of walls.

A camera that rides with an agent must see it: the segment from the agent to the eye
may not pass through a wall or an obstacle. :class:`Occluders` holds a building's
triangles (a trimesh's, without its floor when the parts are known) and answers, for a
batch of segments at once, the share of each that is clear before its first hit.

Why not trimesh's ray queries: they need rtree (or embree) for their triangle index,
which the project does not otherwise depend on; a vectorised Moller-Trumbore test over
the triangles whose boxes meet the batch's box costs microseconds a segment for the
buildings replay builds (hundreds to a few thousand triangles), so it is done here in
numpy. World frame Y up, metres.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    import trimesh

# Segments tested against triangles per block, so memory stays a few MB.
_BLOCK = 4096 * 64


class Occluders:
    """The triangles ``(T, 3, 3)`` that block a line of sight."""

    def __init__(self, triangles: ArrayLike):
        tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        self.triangles = tri
        self.lo = tri.min(axis=1)
        self.hi = tri.max(axis=1)

    @classmethod
    def of_building(cls, mesh: trimesh.Trimesh | None) -> Occluders:
        """The walls and obstacles of a building mesh (its floor too, when its parts are
        not named: a mesh file's); an empty set for None."""
        if mesh is None:
            return cls(np.zeros((0, 3, 3)))
        tri = np.asarray(mesh.triangles)
        parts = mesh.metadata.get("parts") if hasattr(mesh, "metadata") else None
        if parts and "floor" in parts:
            keep = np.ones(len(tri), bool)
            start, stop = parts["floor"]
            keep[start:stop] = False
            tri = tri[keep]
        return cls(tri)

    def __len__(self) -> int:
        return self.triangles.shape[0]

    def clear(self, starts: ArrayLike, ends: ArrayLike) -> np.ndarray:
        """Share (N,) of each segment ``starts`` -> ``ends`` (N, 3) before its first
        hit: 1.0 where nothing is in the way."""
        p = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
        q = np.asarray(ends, dtype=np.float64).reshape(-1, 3)
        out = np.ones(p.shape[0])
        if len(self) == 0 or p.shape[0] == 0:
            return out
        box_lo, box_hi = np.minimum(p, q).min(axis=0), np.maximum(p, q).max(axis=0)
        near = np.all((self.hi >= box_lo) & (self.lo <= box_hi), axis=1)
        tri = self.triangles[near]
        if tri.shape[0] == 0:
            return out
        per = max(1, _BLOCK // tri.shape[0])
        for s in range(0, p.shape[0], per):
            out[s : s + per] = _first_hit(p[s : s + per], q[s : s + per], tri)
        return out


def _first_hit(p, q, tri) -> np.ndarray:
    """Moller-Trumbore for segments (n, 3) against triangles (t, 3, 3): the smallest
    segment parameter in [0, 1] of a hit, 1.0 without one."""
    d = (q - p)[:, None, :]  # (n, 1, 3)
    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ntk,ntk->nt", e1, h)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p[:, None, :] - a
    u = inv * np.einsum("ntk,ntk->nt", s, h)
    qv = np.cross(s, e1)
    v = inv * np.einsum("ntk,ntk->nt", d, qv)
    t = inv * np.einsum("ntk,ntk->nt", e2, qv)
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
    return np.where(hit, t, 1.0).min(axis=1)
