"""Vertex normals of deforming meshes (replay.render.normals)."""

import numpy as np
import trimesh

from replay.render.normals import (
    prepared_vertex_normals,
    vertex_normals,
    vertex_normals_operator,
)


def test_vertex_normals_of_a_sphere_point_outwards():
    ball = trimesh.creation.icosphere(subdivisions=3)
    normals = vertex_normals(ball.vertices, ball.faces)
    radial = ball.vertices / np.linalg.norm(ball.vertices, axis=1, keepdims=True)
    assert (np.einsum("ij,ij->i", normals, radial) > 0.999).all()


def test_area_weighted_like_trimesh_and_zero_for_a_lone_vertex():
    mesh = trimesh.creation.capsule(height=1.0, radius=0.3, count=[10, 10])
    mesh.apply_scale([1.0, 2.0, 0.5])  # uneven faces, so the weighting matters
    vertices = np.vstack([mesh.vertices, [[9.0, 9.0, 9.0]]])  # in no face
    ours = vertex_normals(vertices, mesh.faces)
    assert ours.dtype == np.float32 and ours.shape == (len(vertices), 3)
    np.testing.assert_array_equal(ours[-1], 0.0)
    tri = mesh.vertices[mesh.faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    expected = np.zeros_like(mesh.vertices)
    for k in range(3):  # the plain per-corner sum, written out
        np.add.at(expected, mesh.faces[:, k], cross)
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(ours[:-1], expected, atol=1e-5)


def test_prepared_path_equals_the_one_call_path():
    ball = trimesh.creation.icosphere(subdivisions=2)
    operator = vertex_normals_operator(ball.faces, len(ball.vertices))
    corners = np.ascontiguousarray(ball.faces.T, dtype=np.intp)
    moved = (ball.vertices * [1.0, 1.5, 0.7]).astype(np.float32)
    np.testing.assert_array_equal(
        prepared_vertex_normals(moved, corners, operator), vertex_normals(moved, ball.faces)
    )
