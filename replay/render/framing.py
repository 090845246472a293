"""Framing: views fitted to where the agents are, not to the building's bounding box.

An L-shaped corridor's bounding box is two-thirds empty, and so is a view that frames
it; a large building with the crowd in one wing shows the crowd small. Here a view holds
a set of *points* (the floor the agents walk on, at the floor and at head height:
:func:`frame_points`) and is judged by its *fill*: the share of the image the projected
floor covers.

* :func:`fit_points`: along a view direction, the distance at which every point just
  fits the image (a bisection).
* :func:`framed_overview`: the azimuth (every 15 degrees round, at the overview's
  elevation) whose fitted view fills the image most, preferring the default azimuth's
  neighbours where fills are alike.
* :func:`framed_orbit`: an orbit whose distance is fitted at every angle, so no side of
  the building leaves the image.

World frame Y up, metres; a plane point (x, y) is world (x, h, -y).
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, QhullError
from shapely.geometry.base import BaseGeometry

from replay.render.camera import Camera, look_at

ELEVATION = 0.95  # radians above the ground plane, as the overview's default
AZIMUTH = 0.3  # radians about +Y from the +Z side, the default view direction
ORBIT_ELEVATION = 0.55
AZIMUTHS = np.radians(np.arange(0.0, 360.0, 15.0))
#: A view must fill this much more of the image than the default azimuth's to win.
PREFER_DEFAULT = 1.15
HEAD_HEIGHT_M = 1.9
MARGIN_M = 2.5  # of floor kept round where the agents go
WALL_M = 0.3  # and of wall round that


def frame_points(
    region: BaseGeometry | None,
    agent_xy: ArrayLike,
    floors: tuple[float, float] = (0.0, 0.0),
    *,
    extra_height_m: float = HEAD_HEIGHT_M,
) -> tuple[np.ndarray, BaseGeometry | None]:
    """(points (N, 3) a view must hold, the plane polygon whose fill judges it): the
    walkable ``region`` (shapely, plane metres, or None) where it lies within
    ``MARGIN_M`` of the agents' positions ``agent_xy`` (M, 2), from the lowest of
    ``floors`` (the agents' lowest and highest floor heights) to ``extra_height_m``
    above the highest."""
    xy = np.asarray(agent_xy, dtype=np.float64).reshape(-1, 2)
    area = None
    if len(xy):
        try:
            xy = xy[ConvexHull(xy).vertices]  # the hull of a million rows, in C
        except (QhullError, ValueError):
            pass  # fewer than three points, or all on a line: shapely copes
        hull = shapely.MultiPoint(xy).convex_hull.buffer(MARGIN_M)
        area = hull if region is None or region.is_empty else region.intersection(hull)
        if area.is_empty:
            area = hull
    elif region is not None and not region.is_empty:
        area = region
    if area is None:
        area = shapely.box(-5.0, -5.0, 5.0, 5.0)
    # A wall's thickness beyond the floor, so the walls round it stay in the image.
    outline = shapely.get_coordinates(shapely.segmentize(area.buffer(WALL_M).boundary, 1.0))
    low = np.c_[outline[:, 0], np.full(len(outline), floors[0]), -outline[:, 1]]
    high = low + [0.0, floors[1] - floors[0] + extra_height_m, 0.0]
    return np.concatenate([low, high]), area


def _direction(elevation: float, azimuth: float) -> np.ndarray:
    return np.array(
        [
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
            np.cos(elevation) * np.cos(azimuth),
        ]
    )


def fit_points(
    points: ArrayLike,
    /,
    *,
    aspect: float,
    yfov: float,
    elevation: float = ELEVATION,
    azimuth: float = AZIMUTH,
    margin: float = 0.95,
) -> Camera:
    """The camera looking along (``elevation``, ``azimuth``), as near as it can be with
    every point within ``margin`` of the half image, and the points centred in it (the
    look-at point moved in the image plane until their extents are even, three times)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.5)
    direction = _direction(elevation, azimuth)
    tan_y = np.tan(yfov / 2)
    tan_x = tan_y * aspect

    def extents(target, distance):
        """Projected (x, y) extents of the points, in units of the half image."""
        pose = look_at(target + distance * direction, target)
        local = (p - pose[:3, 3]) @ pose[:3, :3]  # camera frame, looking along -z
        depth = -local[:, 2]
        if np.any(depth <= 0.05):
            return None, pose
        return np.stack([local[:, 0] / depth / tan_x, local[:, 1] / depth / tan_y]), pose

    def fits(target, distance) -> bool:
        ndc, _ = extents(target, distance)
        return ndc is not None and bool(np.all(np.abs(ndc) <= margin))

    def fitted(target) -> float:
        near, far = 0.0, radius / np.sin(min(yfov, 2 * np.arctan(tan_x)) / 2) * 1.5
        while not fits(target, far):  # (rarely: the sphere fit fits)
            far *= 1.5
        for _ in range(30):
            mid = (near + far) / 2
            near, far = (near, mid) if fits(target, mid) else (mid, far)
        return far

    distance = fitted(centre)
    for _ in range(3):
        ndc, pose = extents(centre, distance)
        mid = 0.5 * (ndc.min(axis=1) + ndc.max(axis=1))
        # Move the target by the middle's offset at the target's depth.
        centre = centre + distance * (mid[0] * tan_x * pose[:3, 0] + mid[1] * tan_y * pose[:3, 1])
        distance = fitted(centre)
    return Camera(
        look_at(centre + distance * direction, centre),
        yfov=yfov,
        znear=max(distance - radius, 0.05) * 0.5,
        zfar=(distance + radius) * 2,
    )


def fill(
    camera: Camera, area: BaseGeometry | None, floor_height: float = 0.0, *, aspect: float
) -> float:
    """Share of the image the plane polygon ``area`` covers, seen by ``camera``."""
    parts = [g for g in shapely.get_parts(area) if g.geom_type == "Polygon"]
    assert camera.yfov is not None  # framing fits perspective cameras
    tan_y = np.tan(camera.yfov / 2)
    total = 0.0
    for poly in parts:
        xy = shapely.get_coordinates(shapely.segmentize(poly.exterior, 0.5))
        world = np.c_[xy[:, 0], np.full(len(xy), floor_height), -xy[:, 1]]
        local = (world - camera.pose[:3, 3]) @ camera.pose[:3, :3]
        depth = np.maximum(-local[:, 2], 1e-3)
        ndc = np.c_[local[:, 0] / depth / (tan_y * aspect), local[:, 1] / depth / tan_y]
        total += shapely.Polygon(ndc).buffer(0).intersection(shapely.box(-1, -1, 1, 1)).area
    return total / 4.0


def framed_overview(
    points: ArrayLike,
    area: BaseGeometry | None,
    floor_height: float = 0.0,
    /,
    *,
    aspect: float,
    yfov: float,
) -> Camera:
    """The overview of ``points`` (from :func:`frame_points`) whose azimuth fills the
    image most with ``area`` (see the module docstring)."""
    best = fit_points(points, aspect=aspect, yfov=yfov)
    best_fill = fill(best, area, floor_height, aspect=aspect) * PREFER_DEFAULT
    for azimuth in AZIMUTHS:
        camera = fit_points(points, aspect=aspect, yfov=yfov, azimuth=float(azimuth))
        f = fill(camera, area, floor_height, aspect=aspect)
        if f > best_fill:
            best, best_fill = camera, f
    return best


def framed_orbit(
    points: ArrayLike, time_s: float, /, *, period_s: float, yfov: float, aspect: float
) -> Camera:
    """An orbit once every ``period_s`` round ``points``, its distance fitted at every
    angle (at ``time_s`` seconds)."""
    angle = 2 * np.pi * time_s / period_s
    return fit_points(
        points, aspect=aspect, yfov=yfov, elevation=ORBIT_ELEVATION, azimuth=float(angle)
    )
