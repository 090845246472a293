import numpy as np
import pytest
import shapely
import trimesh
from jupedsim_runs import run_scenario

from replay import limits
from replay.errors import LimitError, SceneError
from replay.render.building import (
    FLOOR_COLOR,
    FLOOR_THICKNESS,
    WALL_COLOR,
    building_from_geometry,
    load_building,
)
from replay.simlog import jupedsim
from replay.simlog.tracks import Geometry, Grid, Network


def part(mesh, name):
    start, end = mesh.metadata["parts"][name]
    return mesh.submesh([np.arange(start, end)], append=True)


def footprint(mesh):
    """Plan view of a mesh: the union of its upward-facing triangles, in plane (x, y)."""
    up = mesh.face_normals[:, 1] > 0.5
    tris = mesh.vertices[mesh.faces[up]][:, :, [0, 2]] * [1, -1]
    return shapely.union_all(shapely.polygons(tris))


def plane(mesh):
    """World (x, h, -y) back to plane (x, y) and height h, per vertex."""
    v = mesh.vertices
    return v[:, 0], -v[:, 2], v[:, 1]


# ------------------------------------------------------------------ mesh files
def two_boxes_scene():
    a = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    b = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    b.apply_translation([5.0, 0.0, 0.0])
    scene = trimesh.Scene()
    scene.add_geometry(a, node_name="a")
    scene.add_geometry(
        b, node_name="b", transform=trimesh.transformations.translation_matrix([0.0, 10.0, 0.0])
    )
    return scene


@pytest.mark.parametrize("kind", ["obj", "glb", "gltf", "stl", "ply"])
def test_every_format_loads_as_one_merged_mesh(tmp_path, kind):
    path = tmp_path / f"building.{kind}"
    scene = two_boxes_scene()
    if kind in ("stl", "ply"):  # single-mesh formats
        scene.to_geometry().export(path)
    else:
        scene.export(path)
    mesh = load_building(path)
    assert isinstance(mesh, trimesh.Trimesh)
    assert len(mesh.faces) == 24
    # The node transform of box b is applied (its centre is at y = 10).
    np.testing.assert_allclose(mesh.bounds, [[-0.5, -1.0, -1.5], [5.5, 10.5, 1.5]], atol=1e-6)
    assert mesh.metadata["source"] == str(path)


def test_units_and_z_up_are_applied(tmp_path):
    path = tmp_path / "tall.stl"
    box = trimesh.creation.box(extents=(100.0, 200.0, 300.0))  # centimetres, z up
    box.apply_translation([50.0, 100.0, 150.0])
    box.export(path)
    mesh = load_building(path, units=0.01, up="z")
    # File (x, y, z) lands at world (x, z, -y): 3 m tall, y in front becomes -z.
    np.testing.assert_allclose(mesh.bounds, [[0.0, 0.0, -2.0], [1.0, 3.0, 0.0]], atol=1e-9)
    assert mesh.volume > 0  # turning kept the faces outward


def test_user_file_is_not_modified(tmp_path):
    path = tmp_path / "room.obj"
    trimesh.creation.box().export(path)
    before = path.read_bytes()
    load_building(path, units=2.0, up="z")
    assert path.read_bytes() == before


def test_missing_broken_and_unknown_files_are_reported(tmp_path):
    with pytest.raises(SceneError, match=r"nowhere\.glb: building mesh not found"):
        load_building(tmp_path / "nowhere.glb")
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SceneError, match=r"broken\.glb: cannot read the GLB file: "):
        load_building(bad)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing here\n")
    with pytest.raises(
        SceneError,
        match=r"empty\.obj: expected a triangle mesh, found no "
        r"triangles",
    ):
        load_building(empty)
    other = tmp_path / "plan.dxf"
    other.write_text("0\nEOF\n")
    with pytest.raises(
        SceneError,
        match=r"plan\.dxf: building mesh must be one of obj, gltf, "
        r"glb, stl, ply, got '\.dxf'",
    ):
        load_building(other)
    with pytest.raises(SceneError, match=r"up axis must be 'y' or 'z', got 'x'"):
        load_building(empty, up="x")
    with pytest.raises(SceneError, match=r"units must be a positive number of metres, got 0"):
        load_building(empty, units=0)


# ------------------------------------------------------------- walkable areas
ROOM = shapely.box(0, 0, 8, 6)
PILLAR = shapely.box(3, 2, 4, 3)


def test_walkable_area_gets_floor_walls_outside_and_solid_pillars():
    mesh = building_from_geometry(Geometry(walkable=ROOM.difference(PILLAR)), wall_height=3.0)
    assert set(mesh.metadata["parts"]) == {"floor", "walls", "obstacles"}
    floor, walls, pillars = part(mesh, "floor"), part(mesh, "walls"), part(mesh, "obstacles")
    for p in (floor, walls, pillars):
        assert p.is_watertight and p.volume > 0
    # The floor's top is at h = 0 and reaches under the walls.
    np.testing.assert_allclose(floor.bounds, [[-0.2, -FLOOR_THICKNESS, -6.2], [8.2, 0.0, 0.2]])
    # Walls: a 0.2 m band just outside the room, 3 m tall, never over walkable ground.
    np.testing.assert_allclose(walls.volume, (8.4 * 6.4 - 48.0) * 3.0)
    x, y, h = plane(walls)
    assert h.min() == 0.0 and h.max() == 3.0
    inside = (x > 1e-9) & (x < 8 - 1e-9) & (y > 1e-9) & (y < 6 - 1e-9)
    assert not inside.any()
    # The pillar (a hole in the walkable area) is a solid block at its place.
    np.testing.assert_allclose(pillars.volume, 3.0)
    np.testing.assert_allclose(pillars.bounds, [[3, 0, -3], [4, 3, -2]])
    # Colours mark the parts.
    start, end = mesh.metadata["parts"]["walls"]
    assert np.all(mesh.visual.face_colors[start:end] == WALL_COLOR)
    assert np.all(mesh.visual.face_colors[: mesh.metadata["parts"]["floor"][1]] == FLOOR_COLOR)


def test_openings_leave_a_door_as_wide_as_the_exit():
    exit_area = shapely.box(7.5, 2.5, 8.0, 3.7)  # JuPedSim style: inside, at the edge
    mesh = building_from_geometry(Geometry(walkable=ROOM), openings=[exit_area])
    walls = part(mesh, "walls")
    assert walls.is_watertight
    # 1.2 m of wall is missing, give or take the 1 mm touching tolerance at each end.
    np.testing.assert_allclose(
        walls.volume, (8.4 * 6.4 - 48.0 - 1.2 * 0.2) * 2.5, atol=2 * 1e-3 * 0.2 * 2.5
    )
    # In the wall's line, the door's stretch is open and beside it is wall.
    probes = [shapely.Point(8.1, y) for y in (2.51, 3.1, 3.69, 2.45, 3.75)]
    assert [footprint(walls).contains(p) for p in probes] == [False] * 3 + [True] * 2


def test_multi_room_walkable_and_line_obstacles():
    rooms = shapely.MultiPolygon([shapely.box(0, 0, 4, 4), shapely.box(6, 0, 10, 4)])
    wall = shapely.LineString([(1, 1), (3, 1)])
    mesh = building_from_geometry(Geometry(walkable=rooms, obstacles=(wall,)), wall_thickness=0.1)
    np.testing.assert_allclose(part(mesh, "obstacles").volume, 2.0 * 0.1 * 2.5)
    assert part(mesh, "walls").body_count == 2


def test_obstacles_only_get_a_floor_under_them():
    # Vadere style: walls are obstacles, the gap between them is the door.
    left = shapely.box(0, 0, 0.3, 5)
    top = shapely.box(0, 5, 6, 5.3)
    mesh = building_from_geometry(Geometry(obstacles=(left, top)))
    assert "walls" not in mesh.metadata["parts"]
    x, y, _ = plane(part(mesh, "floor"))
    assert x.min() == pytest.approx(-0.2) and y.max() == pytest.approx(5.5)


def test_invalid_walkable_area_is_repaired():
    bowtie = shapely.Polygon([(0, 0), (2, 2), (2, 0), (0, 2)])  # self-intersecting
    assert not bowtie.is_valid
    mesh = building_from_geometry(Geometry(walkable=bowtie))
    # make_valid splits it into the two triangles, each walled round.
    valid = shapely.make_valid(bowtie)
    assert footprint(part(mesh, "walls")).intersection(valid).area == pytest.approx(0, abs=1e-9)
    assert part(mesh, "walls").volume > 0


# ------------------------------------------------------------------ grids
def grid_room():
    """An 8 x 5 grid of 0.5 m cells with a border wall, an exit in it and an inner wall."""
    blocked = np.zeros((5, 8), bool)
    blocked[[0, -1], :] = True
    blocked[:, [0, -1]] = True
    blocked[2, 3:6] = True
    return Grid(cell_size=0.5, origin=(10.0, 20.0), shape=(8, 5), blocked=blocked, exits=((7, 2),))


def test_grid_blocked_cells_merge_into_few_solids_with_exits_open():
    mesh = building_from_geometry(Geometry(grid=grid_room()), wall_height=2.0)
    walls = part(mesh, "walls")
    assert walls.is_watertight
    blocked = grid_room().blocked.sum() - 1  # the exit cell is opened
    np.testing.assert_allclose(walls.volume, blocked * 0.25 * 2.0)
    # Two solids (the border ring broken by the exit, the inner wall), and far fewer
    # faces than one box per cell (12 triangles each).
    assert walls.body_count == 2
    assert len(walls.faces) < 12 * blocked / 2
    # Nothing stands in the exit cell (its centre is at plane (13.75, 21.25)).
    plan = footprint(walls)
    assert not plan.contains(shapely.Point(13.75, 21.25))
    assert plan.contains(shapely.Point(13.75, 20.75))
    np.testing.assert_allclose(
        part(mesh, "floor").bounds, [[10, -FLOOR_THICKNESS, -22.5], [14, 0, -20]]
    )


def test_grid_without_blocked_cells_is_a_floor_and_network_gets_one_too():
    grid = Grid(cell_size=1.0, origin=(0.0, 0.0), shape=(3, 2))
    mesh = building_from_geometry(Geometry(grid=grid))
    assert set(mesh.metadata["parts"]) == {"floor"}
    net = Network(
        node_ids=("a", "b"),
        coordinates=np.array([[0.0, 0.0], [4.0, 2.0]]),
        levels=np.zeros(2, int),
        edges=np.array([[0, 1]]),
    )
    floor = building_from_geometry(Geometry(network=net))
    np.testing.assert_allclose(floor.bounds, [[-1, -FLOOR_THICKNESS, -3], [5, 0, 1]])


def test_bad_geometry_is_reported():
    with pytest.raises(
        SceneError,
        match=r"run\.sqlite: the log has no walkable area, "
        r"obstacles, grid or network",
    ):
        building_from_geometry(Geometry(), source="/data/run.sqlite")
    with pytest.raises(
        SceneError,
        match=r"geometry: walkable area: expected a polygon with "
        r"area, got LineString",
    ):
        building_from_geometry(Geometry(walkable=shapely.LineString([(0, 0), (1, 1)])))
    with pytest.raises(
        SceneError, match=r"wall_height must be a number of metres >= 0\.001, got -1"
    ):
        building_from_geometry(Geometry(walkable=ROOM), wall_height=-1)
    with pytest.raises(SceneError, match=r"opening 0 must be a shapely geometry, got tuple"):
        building_from_geometry(Geometry(walkable=ROOM), openings=[(1, 2)])
    bad = Grid(cell_size=0.5, origin=(0, 0), shape=(4, 3), blocked=np.zeros((4, 3), bool))
    with pytest.raises(
        SceneError,
        match=r"grid blocked mask must have shape \(rows, columns\) "
        r"= \(3, 4\), got \(4, 3\)",
    ):
        building_from_geometry(Geometry(grid=bad))


@pytest.mark.jupedsim
def test_real_jupedsim_bottleneck_builds_a_closed_corridor_with_its_exit_open(tmp_path):
    # A real run written by jupedsim, read by the project's reader: the walkable area's
    # boundary is all wall, and the exit stage (inside, at the right edge) becomes a door.
    run = run_scenario("bottleneck", tmp_path)
    tracks = jupedsim.read(run.path)
    exit_stage = shapely.box(8.6, 0.2, 9.0, 3.8)
    mesh = building_from_geometry(tracks.geometry, openings=[exit_stage], source=str(run.path))
    walls = part(mesh, "walls")
    assert walls.is_watertight
    plan = footprint(walls)
    assert plan.intersection(tracks.geometry.walkable).area == pytest.approx(0, abs=1e-9)
    assert not plan.contains(shapely.Point(9.1, 2.0))  # the door
    assert plan.contains(shapely.Point(9.1, 3.9)) and plan.contains(shapely.Point(6.2, 3.0))
    np.testing.assert_allclose(part(mesh, "floor").bounds[:, 0], [-0.2, 9.2])


def test_missing_triangulator_is_named(monkeypatch):
    # trimesh picks the first installed engine; with none it cannot fill a polygon.
    monkeypatch.setattr(trimesh.creation, "_engines", [("earcut", False)])
    with pytest.raises(SceneError, match="needs a polygon triangulator: pip install mapbox-earcut"):
        building_from_geometry(Geometry(walkable=ROOM))


# ---------------------------------------------------- sizes past the limits
def test_random_grid_walls_cover_exactly_the_blocked_cells():
    # Row runs instead of one box per cell: the same footprint, for any pattern.
    rng = np.random.default_rng(3)
    blocked = rng.random((9, 13)) < 0.4
    grid = Grid(cell_size=0.5, origin=(1.0, 2.0), shape=(13, 9), blocked=blocked, exits=((0, 0),))
    walls = part(building_from_geometry(Geometry(grid=grid), wall_height=1.0), "walls")
    open_cells = blocked.copy()
    open_cells[0, 0] = False
    np.testing.assert_allclose(walls.volume, open_cells.sum() * 0.25)


def test_geometry_with_more_vertices_than_the_limit_is_refused_before_building():
    circle = shapely.Point(0, 0).buffer(10, quad_segs=600)  # 2,401 vertices
    with limits.using(vertices=2000):
        with pytest.raises(
            LimitError,
            match=r"^run\.rlog: 2,401 vertices \(of the geometry to build\); the limit is 2,000 "
            r"vertices \(raise it with --limit vertices=N\)$",
        ):
            building_from_geometry(Geometry(walkable=circle), source="run.rlog")
        blocked = np.zeros((40, 40), bool)
        blocked[::2] = True  # 20 wall runs: 80 vertices, however long the rows
        building_from_geometry(Geometry(grid=Grid(0.5, (0.0, 0.0), (40, 40), blocked)))
        blocked[:, ::2] = True  # and now a comb: 20 + 20 * 20 runs
        with pytest.raises(LimitError, match=r"1,680 vertices"):
            with limits.using(vertices=1000):
                building_from_geometry(Geometry(grid=Grid(0.5, (0.0, 0.0), (40, 40), blocked)))


def test_far_and_thin_geometry_is_refused():
    far = shapely.box(0, 0, 1e9, 1e9)
    with pytest.raises(LimitError, match=r"geometry: 1,000,000,000 m from the origin"):
        building_from_geometry(Geometry(walkable=far))
    with pytest.raises(SceneError, match=r"obstacle_height must be a number of metres >= 0\.001"):
        building_from_geometry(Geometry(walkable=ROOM), obstacle_height=1e-300)


@pytest.mark.parametrize(
    ("vertices", "units", "message"),
    [
        ("v 0 0 0\nv 1e300 0 0\nv 0 0 -1e300", 1.0, r"huge\.obj: 1e\+300 m from the origin"),
        ("v 0 0 0\nv 10 0 0\nv 0 0 -10", 1e300, r"huge\.obj: 1e\+301 m from the origin"),
        ("v 0 0 0\nv 1e300 0 0\nv 0 0 -10", 1e300, r"times units = 1e\+300 are not all finite"),
    ],
)
def test_mesh_coordinates_past_the_extent(tmp_path, vertices, units, message):
    path = tmp_path / "huge.obj"
    path.write_text(f"{vertices}\nf 1 2 3\n")
    with pytest.raises((LimitError, SceneError), match=message):
        load_building(path, units=units)


def test_walls_facing_the_camera_are_cut_down():
    # A camera to the south (plane -y): the south wall is lowered, the others stay whole,
    # and the east and west walls (side-on) too.
    mesh = building_from_geometry(
        Geometry(walkable=ROOM), lowered_toward=(0.1, -1.0), lowered_height=0.4
    )
    low, high = part(mesh, "lowered_walls"), part(mesh, "walls")
    assert low.bounds[1][1] == pytest.approx(0.4) and high.bounds[1][1] == pytest.approx(2.5)
    _, y, _ = plane(low)
    assert y.max() <= 0.0 + 1e-9 and y.min() == pytest.approx(-0.2)  # the south band only
    assert footprint(high).contains(shapely.Point(4.0, 6.1))  # the north wall is whole
    assert footprint(high).contains(shapely.Point(8.1, 3.0))
    # The whole band is still there, at one height or the other.
    both = footprint(low).union(footprint(high))
    band = ROOM.buffer(0.2, join_style="mitre").difference(ROOM)
    assert both.symmetric_difference(band).area < 1e-6
    # Without a direction nothing is lowered.
    assert "lowered_walls" not in building_from_geometry(Geometry(walkable=ROOM)).metadata["parts"]
