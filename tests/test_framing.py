"""Views fitted to where the agents are: an L-shaped corridor fills the frame, an orbit
keeps the whole floor in view and centred at every angle."""

import numpy as np
import pytest
import shapely

from replay.render.camera import fitted_overview
from replay.render.framing import fill, fit_points, frame_points, framed_orbit, framed_overview

ASPECT, YFOV = 16 / 9, np.radians(45.0)
L_CORRIDOR = shapely.union_all([shapely.box(0, 0, 20, 2.5), shapely.box(17.5, 0, 20, 20)])
WALKERS = np.concatenate(
    [
        np.c_[np.linspace(0.5, 18.7, 50), np.full(50, 1.2)],
        np.c_[np.full(50, 18.7), np.linspace(1.2, 19.5, 50)],
    ]
)


def extents(camera, points):
    local = (points - camera.pose[:3, 3]) @ camera.pose[:3, :3]
    depth = -local[:, 2]
    tan = np.tan(camera.yfov / 2)
    return np.stack([local[:, 0] / depth / (tan * ASPECT), local[:, 1] / depth / tan])


def test_an_l_shaped_corridor_fills_far_more_of_the_frame_than_its_box():
    points, area = frame_points(L_CORRIDOR, WALKERS, extra_height_m=2.5)
    x0, y0, x1, y1 = L_CORRIDOR.bounds
    box = np.array([[x0 - 0.2, 0.0, -y1 - 0.2], [x1 + 0.2, 2.5, -y0 + 0.2]])
    before = fill(fitted_overview(box, aspect=ASPECT, yfov=YFOV), L_CORRIDOR, aspect=ASPECT)
    camera = framed_overview(points, area, aspect=ASPECT, yfov=YFOV)
    after = fill(camera, L_CORRIDOR, aspect=ASPECT)
    assert after >= 2.0 * before, (before, after)
    assert np.abs(extents(camera, points)).max() <= 0.95 + 1e-6


def test_a_view_holds_where_agents_go_not_the_whole_building():
    wing = shapely.box(0, 0, 60, 40)  # a big floor, the crowd in one corner
    _, area = frame_points(wing, np.array([[2.0, 2.0], [8.0, 5.0], [4.0, 9.0]]))
    assert area.bounds[2] < 12.0 and area.bounds[3] < 13.0
    assert area.area < wing.area / 10


@pytest.mark.parametrize("time_s", [0.0, 7.0, 13.0, 29.0])
def test_an_orbit_keeps_every_point_in_view_and_centred(time_s):
    points, _ = frame_points(L_CORRIDOR, WALKERS, extra_height_m=2.5)
    camera = framed_orbit(points, time_s, period_s=40.0, yfov=YFOV, aspect=ASPECT)
    ndc = extents(camera, points)
    assert np.abs(ndc).max() <= 0.95 + 1e-6
    middle = 0.5 * (ndc.min(axis=1) + ndc.max(axis=1))
    assert np.abs(middle).max() < 0.05
    assert np.abs(ndc).max(axis=1).max() > 0.9  # tight: it touches two borders


def test_fit_points_is_as_near_as_fits():
    points = np.array([[x, y, z] for x in (0, 4) for y in (0, 2) for z in (0, -3)], float)
    camera = fit_points(points, aspect=ASPECT, yfov=YFOV)
    assert np.abs(extents(camera, points)).max() == pytest.approx(0.95, abs=1e-3)
