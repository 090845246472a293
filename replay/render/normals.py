"""Vertex normals of triangle meshes, vectorised for meshes that deform every frame.

Area-weighted: each face adds its (unnormalised) cross product to its three corners,
through a sparse (V, F) incidence matrix built once per topology, so a frame costs one
gather, one cross product and one sparse product. float32, as the renderer uploads them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from numpy.typing import ArrayLike


def vertex_normals_operator(faces: ArrayLike, n_vertices: int) -> scipy.sparse.csr_matrix:
    """Sparse (V, F) incidence matrix: ``op @ face_cross`` sums area-weighted normals."""
    faces = np.asarray(faces, dtype=np.int64)
    rows = faces.ravel()
    cols = np.repeat(np.arange(len(faces)), 3)
    data = np.ones(len(rows), dtype=np.float32)
    return scipy.sparse.csr_matrix((data, (rows, cols)), shape=(n_vertices, len(faces)))


def vertex_normals(
    vertices: ArrayLike, faces: ArrayLike, *, operator: scipy.sparse.csr_matrix | None = None
) -> np.ndarray:
    """Area-weighted unit vertex normals, vectorised.

    Parameters
    ----------
    vertices : array_like, shape (V, 3)
    faces : array_like, shape (F, 3) int, counter-clockwise seen from outside
    operator : sparse matrix, optional
        From :func:`vertex_normals_operator`, to reuse across frames.

    Returns
    -------
    ndarray, shape (V, 3) float32 (zero for a vertex in no face)
    """
    v = np.asarray(vertices, dtype=np.float32)
    corners = np.ascontiguousarray(np.asarray(faces).T, dtype=np.intp)
    if operator is None:
        operator = vertex_normals_operator(faces, len(v))
    return prepared_vertex_normals(v, corners, operator)


def prepared_vertex_normals(
    v: np.ndarray, corners: np.ndarray, operator: scipy.sparse.csr_matrix, /
) -> np.ndarray:
    """:func:`vertex_normals` with its per-topology inputs made once: ``v`` (V, 3)
    float32 vertices, ``corners`` (3, F) contiguous intp face corners (``faces.T``) and
    ``operator`` from :func:`vertex_normals_operator`. The renderer's per-frame path."""
    # Component arrays (3, F) and a hand-written cross product: about twice as fast as
    # np.cross on (F, 3) rows for a million faces.
    vt = v.T
    a = np.take(vt, corners[0], axis=1)
    e1 = np.take(vt, corners[1], axis=1) - a
    e2 = np.take(vt, corners[2], axis=1) - a
    cross = np.empty((corners.shape[1], 3), dtype=np.float32)
    cross[:, 0] = e1[1] * e2[2] - e1[2] * e2[1]
    cross[:, 1] = e1[2] * e2[0] - e1[0] * e2[2]
    cross[:, 2] = e1[0] * e2[1] - e1[1] * e2[0]
    n = np.asarray(operator @ cross, dtype=np.float32)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)
