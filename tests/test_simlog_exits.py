"""Openings: the exits logs record, and the doors inferred where they record none."""

import numpy as np
import pytest
import shapely
from conftest import ROOT

from replay.errors import LimitError, LogError
from replay.simlog import read_log
from replay.simlog.exits import (
    DOOR_BAND_M,
    EXIT_REACH_M,
    MIN_DOOR_M,
    infer_exits,
    leaving_points,
    log_exits,
    openings,
    region,
    walkable,
)
from replay.simlog.tracks import Geometry, Grid, Network, Tracks

DATA = ROOT / "tests" / "data" / "logs"
ROOM = shapely.box(0, 0, 8, 6)


def leaving(ends, *, starts=None, walkable=ROOM, extra_ticks=5):
    """Agents walking 1 m to the given end points (then gone before the log ends), or
    from the given start points (arriving after it begins)."""
    ends = np.asarray(ends, dtype=float).reshape(-1, 2)
    n, t = len(ends), 10 + extra_ticks
    positions = np.zeros((t, n + 1, 2))
    valid = np.zeros((t, n + 1), bool)
    for i, end in enumerate(ends):
        path = end + np.linspace(-1.0, 0.0, 10)[:, None] * np.array([1.0, 0.0])
        if starts is not None:
            path = path[::-1]
            positions[extra_ticks:, i] = path
            valid[extra_ticks:, i] = True
        else:
            positions[:10, i] = path
            valid[:10, i] = True
    positions[:, n] = (4.0, 3.0)  # someone stays all along: the log runs on
    valid[:, n] = True
    return Tracks.from_dense(
        np.arange(n + 1),
        np.arange(t) * 0.1,
        positions,
        valid,
        geometry=Geometry(walkable=walkable),
        source="room",
    )


def test_agents_leaving_at_a_wall_make_one_door_there():
    tracks = leaving([(7.8, 2.8), (7.7, 3.2), (7.9, 3.0)])
    (door,) = infer_exits(tracks)
    assert door.geom_type == "LineString"
    xy = shapely.get_coordinates(door)
    assert np.allclose(xy[:, 0], 8.0)  # on the east wall
    lo, hi = xy[:, 1].min(), xy[:, 1].max()
    assert lo <= 2.8 - 0.39 and hi >= 3.2 + 0.39 and hi - lo < 1.3
    o = openings(tracks)
    assert o.origin == ("inferred",) and np.allclose(o.outward[0], [1.0, 0.0])


def test_doors_far_apart_stay_apart_and_points_far_inside_make_none():
    tracks = leaving([(7.9, 1.0), (7.9, 5.0), (4.0, 3.0)])
    doors = infer_exits(tracks)
    assert len(doors) == 2
    assert sorted(round(float(d.centroid.y)) for d in doors) == [1, 5]


def test_a_door_across_the_rings_start_is_one_door():
    # The box's ring starts at (8, 0): a door round that corner is one stretch.
    tracks = leaving([(7.9, 0.2), (7.6, 0.1)])
    (door,) = infer_exits(tracks)
    assert door.length >= MIN_DOOR_M
    assert door.distance(shapely.Point(8, 0)) < 1e-9


def test_arrivals_make_doors_too_and_agents_present_at_the_ends_make_none():
    came = leaving([(0.1, 3.0)], starts=True)
    (door,) = infer_exits(came)
    assert np.allclose(shapely.get_coordinates(door)[:, 0], 0.0)
    assert np.allclose(openings(came).outward[0], [-1.0, 0.0])
    # An agent there from the log's first tick to its last left nowhere.
    left, arrived = leaving_points(leaving([]))
    assert left.shape == (0, 2) and arrived.shape == (0, 2)


def test_log_exits_win_over_inference_unless_asked():
    door = shapely.LineString([(8, 2), (8, 3)])
    tracks = leaving([(7.9, 5.0)])
    declared = Tracks(**{**tracks.__dict__, "geometry": Geometry(walkable=ROOM, exits=(door,))})
    assert openings(declared).origin == ("log",)
    assert openings(declared, source="infer").origin == ("inferred",)
    assert openings(declared, source="none").shapes == ()
    both = openings(declared, source="log", extra=[shapely.LineString([(0, 1), (0, 2)])])
    assert both.origin == ("log", "scene")
    assert np.allclose(both.outward, [[1.0, 0.0], [-1.0, 0.0]])
    with pytest.raises(LogError, match="source must be one of auto, log, infer, none"):
        openings(tracks, source="guess")


@pytest.mark.parametrize(
    ("far", "error", "message"),
    [
        (np.inf, LogError, r"^room: geometry coordinates are not all finite$"),
        (np.nan, LogError, r"^room: geometry coordinates are not all finite$"),
        # Finite, but a ring through it is infinitely long: shapely's substring fails.
        (1e308, LimitError, r"^room: .* m from the origin \(the geometry\); the limit is"),
    ],
)
def test_geometry_out_of_range_is_refused_before_any_shape_is_computed(far, error, message):
    with np.errstate(invalid="ignore"):  # shapely warns of the NaN it is handed
        spike = shapely.Polygon([(0, 0), (8, 0), (8, 2), (far, 2.5), (8, 3), (8, 6), (0, 6)])
        door = shapely.LineString([(0, 1), (far, 2)])  # a scene's own opening, likewise
    with pytest.raises(error, match=message):
        openings(leaving([(7.9, 5.0)], walkable=spike))
    with pytest.raises(error, match=message):
        openings(leaving([(7.9, 5.0)]), extra=[door])


def test_an_exit_area_near_a_wall_opens_the_wall_under_it():
    target = shapely.box(7.0, 2.0, 7.5, 4.0)  # 0.5 m inside the east wall
    tracks = leaving([(7.2, 3.0)])
    o = openings(
        Tracks(**{**tracks.__dict__, "geometry": Geometry(walkable=ROOM, exits=(target,))})
    )
    xy = shapely.get_coordinates(o.doors[0])
    assert np.allclose(xy[:, 0], 8.0) and np.isclose(xy[:, 1].min(), 2.0)
    assert np.isclose(xy[:, 1].max(), 4.0)
    # One in the middle of the room is an exit, but opens no wall.
    inside = shapely.box(3.5, 2.5, 4.5, 3.5)
    o = openings(
        Tracks(**{**tracks.__dict__, "geometry": Geometry(walkable=ROOM, exits=(inside,))})
    )
    assert o.doors == (None,) and np.isnan(o.outward).all()


def test_nearest_opening():
    o = openings(leaving([(7.9, 3.0)]))
    which, dist, point = o.nearest([[7.0, 3.0], [0.0, 0.0]])
    assert which.tolist() == [0, 0]
    assert np.isclose(dist[0], 1.0) and np.allclose(point[0], [8.0, 3.0])
    none = openings(leaving([(4.0, 3.0)]))
    assert len(none) == 0 and np.isinf(none.nearest([[1.0, 1.0]])[1]).all()


def test_regions_of_each_kind_of_geometry():
    grid = Grid(1.0, (0.0, 0.0), (3, 2), np.array([[True, False, False], [True, True, True]]))
    assert region(Geometry(grid=grid)).area == pytest.approx(2.0)
    net = Network(
        ("a", "b"), np.array([[0.0, 0.0], [4.0, 2.0]]), np.zeros(2, int), np.zeros((0, 2))
    )
    assert region(Geometry(network=net)).bounds == (-1.0, -1.0, 5.0, 3.0)
    holed = shapely.Polygon(ROOM.exterior, [shapely.box(3, 3, 4, 4).exterior])
    assert region(Geometry(walkable=holed)).area == pytest.approx(48.0)  # holes: obstacles
    assert region(Geometry(obstacles=(shapely.box(0, 0, 1, 1), shapely.box(3, 2, 4, 3)))).area == 12
    assert region(None) is None


def test_the_walkable_area_keeps_its_holes_and_falls_back_to_the_agents_box():
    """One definition of where agents walk (density, the viewer's plan): the log's
    polygon with its obstacle holes (the region fills them), else the region of a grid or
    network, else the box 1 m around the log's points."""
    holed = shapely.Polygon(ROOM.exterior, [shapely.box(3, 3, 4, 4).exterior])
    assert walkable(Geometry(walkable=holed)).area == pytest.approx(47.0)
    grid = Grid(1.0, (0.0, 0.0), (3, 2), np.array([[True, False, False], [True, True, True]]))
    assert walkable(Geometry(grid=grid)).equals(region(Geometry(grid=grid)))
    box = walkable(None, np.array([[0.0, 0.0], [4.0, 2.0]]))
    assert box.bounds == (-1.0, -1.0, 5.0, 3.0)
    assert walkable(None) is None and walkable(None, np.zeros((0, 2))) is None


def test_network_exit_nodes_are_exits():
    net = Network(
        ("hall", "out"),
        np.array([[0.0, 0.0], [6.0, 0.0]]),
        np.zeros(2, int),
        np.zeros((0, 2)),
        ("room", "exit"),
    )
    (exit_,) = log_exits(Geometry(network=net))
    assert exit_.equals(shapely.box(5.5, -0.5, 6.5, 0.5))


def test_openings_as_polygons_for_drawing():
    """An exit area is drawn as it is; a door along a wall as a band centred on it."""
    tracks = leaving([(7.8, 3.0)])
    area = shapely.box(2, 2, 3, 3)
    o = openings(tracks, extra=[area])
    door, square = o.areas()
    assert shapely.Polygon(square).equals(area)
    band = shapely.Polygon(door)
    assert band.area == pytest.approx(o.shapes[0].length * DOOR_BAND_M)
    assert band.contains(o.shapes[0].interpolate(0.5, normalized=True))


def test_the_shipped_logs_and_readers_give_their_exits():
    jp = read_log(DATA / "jpscore_corridor.txt")  # a transition in the east wall
    o = openings(jp)
    assert o.origin == ("log",) and o.doors[0].equals(shapely.LineString([(4, 1), (4, 3)]))
    vadere = read_log(DATA / "vadere_corridor" / "postvis.traj")  # a target at the end
    o = openings(vadere)
    assert o.origin == ("log",) and np.allclose(o.outward[0], [1.0, 0.0])
    assert np.allclose(shapely.get_coordinates(o.doors[0])[:, 0], 10.0)
    grid = read_log(ROOT / "scenes" / "examples" / "grid.rlog")
    assert len(log_exits(grid.geometry)) == 1  # two neighbouring exit cells: one door
    # The demo and the JuPedSim example record none: inferred where agents leave.
    for name in ("demo.rlog", "examples/jupedsim_bottleneck.sqlite"):
        tracks = read_log(ROOT / "scenes" / name)
        o = openings(tracks)
        assert o.origin and set(o.origin) == {"inferred"}
        left, _ = leaving_points(tracks)
        assert (o.nearest(left)[1] <= EXIT_REACH_M).all()
