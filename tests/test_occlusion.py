"""Lines of sight through a building's triangles."""

import numpy as np
import pytest
import shapely
import trimesh

from replay.render.building import building_from_geometry
from replay.render.occlusion import Occluders
from replay.simlog.tracks import Geometry


def test_segments_through_a_box_stop_at_its_first_face():
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))  # -1..1 on every axis
    occ = Occluders(box.triangles)
    starts = np.array([[-5.0, 0.0, 0.0], [-5.0, 3.0, 0.0], [0.0, 0.0, 0.0], [-5.0, 0.2, 0.3]])
    ends = np.array([[5.0, 0.0, 0.0], [5.0, 3.0, 0.0], [0.0, 0.0, 0.5], [-1.5, 0.2, 0.3]])
    clear = occ.clear(starts, ends)
    assert clear[0] == pytest.approx(0.4)  # enters at x = -1: 4 of 10 m
    assert clear[1] == 1.0  # passes above
    assert clear[2] == 1.0  # inside, short of the faces
    assert clear[3] == 1.0  # stops before the box


def test_many_segments_agree_with_one_at_a_time():
    rng = np.random.default_rng(3)
    occ = Occluders(trimesh.creation.icosphere(subdivisions=2).triangles)
    a, b = rng.normal(size=(300, 3)) * 2, rng.normal(size=(300, 3)) * 2
    batch = occ.clear(a, b)
    one = np.array([occ.clear(a[i : i + 1], b[i : i + 1])[0] for i in range(0, 300, 17)])
    np.testing.assert_array_equal(batch[::17], one)
    assert 0 < np.mean(batch < 1) < 1


def test_a_built_buildings_floor_does_not_block_and_its_walls_do():
    mesh = building_from_geometry(Geometry(walkable=shapely.box(0, 0, 4, 4)))
    occ = Occluders.of_building(mesh)
    inside, outside = [2.0, 1.0, -2.0], [7.0, 1.0, -2.0]
    assert occ.clear([inside], [[2.0, 1.0, -3.0]])[0] == 1.0  # over the floor
    assert occ.clear([inside], [outside])[0] < 0.5  # through the east wall
    assert len(Occluders.of_building(None)) == 0
