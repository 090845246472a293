"""Openings: where agents leave or enter the walkable area, from a log's geometry or
inferred from its tracks; and that area itself.

Conventions: simulation plane (x, y), metres, seconds. The *walkable* area of a geometry
(:func:`walkable`) is where agents may walk: the log's walkable polygon (obstacles its
holes), else a grid's free and exit cells, else the floor under a network's nodes
(``NETWORK_MARGIN`` beyond them), else the envelope of the obstacles (else, given the
log's points, the box around them, 1 m beyond). Its *region* (:func:`region`) is the
area the building's outer walls enclose: the walkable polygon's outline (holes are
obstacles, not boundary), the same cells, floor or envelope otherwise.

An :class:`Openings` record holds K shapes (a door: a stretch of the region's boundary,
or an exit area) and, for each, the outward direction at the boundary next to it (NaN
for an exit well inside the region, such as a Vadere target in a room's middle).

* **From the log** (:func:`log_exits`): the native format's exit cells, exit areas and
  network nodes of kind ``exit`` (a ``NODE_EXIT_M`` square about the node), jpscore's
  transitions and crossings, Vadere's targets (``Geometry.exits``).
* **Inferred** (:func:`infer_exits`), for logs that record none (JuPedSim SQLite): each
  agent's last row before the log's last tick and first row after its first tick are
  where it left or arrived; those within ``reach`` of the region's boundary are
  projected onto it, grouped along it (points less than ``join_m`` apart in arc length
  share a door), and each group becomes the stretch of boundary it covers, widened by
  ``DOOR_PAD_M`` on either side (at least ``MIN_DOOR_M`` wide).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry.base import BaseGeometry

from replay import limits
from replay.errors import LogError, place
from replay.simlog.tracks import Geometry, Tracks

#: Metres of floor a network's nodes get beyond the outermost ones.
NETWORK_MARGIN = 1.0
#: An agent whose track ends (or begins) this close to an opening leaves (arrives) by it.
EXIT_REACH_M = 1.5
#: Points of leaving closer than this along the boundary share one door (metres).
JOIN_M = 1.0
DOOR_PAD_M = 0.4
MIN_DOOR_M = 0.9
#: A network node of one of these kinds is an exit: a square this wide about the node.
EXIT_NODE_KINDS = ("exit",)
NODE_EXIT_M = 1.0
#: An opening that is a line (a door along a wall) is drawn as a band this wide.
DOOR_BAND_M = 0.3
OPENING_SOURCES = ("auto", "log", "infer", "none")


@dataclass(frozen=True, eq=False)
class Openings:
    """K openings: ``shapes`` (shapely geometries, plane metres); ``doors`` the stretch
    of the region's boundary each one opens (a line, or None for an exit inside the
    region: a building leaves that stretch unwalled); ``outward`` (K, 2) unit directions
    out of the region there (NaN: inside); ``origin`` per opening ("log", "inferred" or
    "scene")."""

    shapes: tuple
    doors: tuple
    outward: np.ndarray
    origin: tuple

    def __len__(self) -> int:
        return len(self.shapes)

    def nearest(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For points ``xy`` (N, 2): the index of the nearest opening (N,) (-1 without
        any), the distance to it (N,) (inf without any) and the nearest point on it
        (N, 2)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        n = xy.shape[0]
        if not self.shapes or n == 0:
            return np.full(n, -1), np.full(n, np.inf), xy.copy()
        points = shapely.points(xy)
        dist = np.stack([shapely.distance(points, s) for s in self.shapes])  # (K, N)
        which = np.argmin(dist, axis=0)
        near = np.empty((n, 2))
        for k, shape in enumerate(self.shapes):
            mine = which == k
            if mine.any():
                lines = shapely.shortest_line(points[mine], shape)
                near[mine] = shapely.get_coordinates(shapely.get_point(lines, 1))
        return which, dist[which, np.arange(n)], near

    def areas(self, *, band_m: float = DOOR_BAND_M) -> tuple[np.ndarray, ...]:
        """The openings as plane polygons (n, 2), for drawing: an area as it is (each
        part of it), a door along a wall as a band ``band_m`` wide centred on it."""
        out = []
        for shape in self.shapes:
            if shape.geom_type not in ("Polygon", "MultiPolygon"):
                shape = shapely.buffer(shape, band_m / 2, cap_style="flat")
            out += [
                np.asarray(p.exterior.coords)[:-1]
                for p in shapely.get_parts(shape)
                if p.geom_type == "Polygon" and not p.is_empty
            ]
        return tuple(out)


def no_openings() -> Openings:
    return Openings((), (), np.zeros((0, 2)), ())


def farthest_m(geometry: Geometry | None, shapes: Sequence[object] = ()) -> float:
    """The largest absolute coordinate (m) of ``geometry`` (its shapes and exits, grid
    corner and network nodes) and of the shapely ``shapes``; NaN or inf where one is not
    finite, 0 without any."""
    found = [] if geometry is None else [geometry.walkable, *geometry.obstacles, *geometry.exits]
    # Coordinates, not bounds: GEOS envelopes skip NaN.
    values = [
        np.abs(shapely.get_coordinates(g)).ravel()
        for g in (*found, *shapes)
        if isinstance(g, BaseGeometry) and not g.is_empty
    ]
    if geometry is not None and (g := geometry.grid) is not None:
        corner = np.abs(np.asarray(g.origin, float)) + np.asarray(g.shape, float) * g.cell_size
        values.append(corner.ravel())
    if geometry is not None and geometry.network is not None:
        values.append(np.abs(np.asarray(geometry.network.coordinates, float)).ravel())
    values = [v for v in values if v.size]
    # np.max, not max(): a NaN anywhere must come out as NaN.
    return float(np.max(np.concatenate(values))) if values else 0.0


def check_extent(geometry: Geometry | None, shapes: Sequence[object] = (), *, where: str) -> None:
    """Refuse geometry (and ``shapes``) whose coordinates are not finite (``LogError``) or
    lie beyond the ``extent`` limit (``LimitError``), before any shape is computed with."""
    far = farthest_m(geometry, shapes)
    if not np.isfinite(far):
        raise LogError(f"{where}: geometry coordinates are not all finite")
    limits.check("extent", far, where=where, what="m from the origin", asked="the geometry")


def walkable(geometry: Geometry | None, points: ArrayLike | None = None) -> BaseGeometry | None:
    """Where agents may walk (see the module docstring): for density and the plan of a
    log. ``points`` (n, 2), the log's positions, give the box of a log without geometry
    (None without them)."""
    polygons = _walkable_polygons(geometry)
    area = shapely.union_all(polygons) if polygons else _region_otherwise(geometry)
    if area is not None or points is None:
        return area
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.size == 0:
        return None
    (x0, y0), (x1, y1) = p.min(axis=0) - 1.0, p.max(axis=0) + 1.0
    return shapely.box(x0, y0, x1, y1)


def region(geometry: Geometry | None) -> BaseGeometry | None:
    """The area agents move in, holes filled (see the module docstring), or None
    without geometry."""
    polygons = _walkable_polygons(geometry)
    if polygons:
        return shapely.union_all([shapely.Polygon(p.exterior) for p in polygons])
    return _region_otherwise(geometry)


def _walkable_polygons(geometry: Geometry | None) -> list:
    """The polygons of a log's walkable area (made valid), or [] without one."""
    if geometry is None or geometry.walkable is None:
        return []
    area = cast(BaseGeometry, geometry.walkable)
    area = area if area.is_valid else shapely.make_valid(area)
    return [p for p in shapely.get_parts(area) if p.geom_type == "Polygon"]


def _region_otherwise(geometry: Geometry | None) -> BaseGeometry | None:
    """The region of a geometry without a walkable polygon: its grid's free and exit
    cells, its network's floor, its obstacles' envelope, or None."""
    if geometry is None:
        return None
    if (grid := geometry.grid) is not None:
        cols, rows = grid.shape
        free = np.ones((rows, cols), bool) if grid.blocked is None else ~np.asarray(grid.blocked)
        for col, row in grid.exits:
            if 0 <= col < cols and 0 <= row < rows:
                free[row, col] = True
        r, c = np.nonzero(free)
        size, (ox, oy) = float(grid.cell_size), grid.origin
        boxes = shapely.box(ox + c * size, oy + r * size, ox + (c + 1) * size, oy + (r + 1) * size)
        return shapely.union_all(boxes) if len(boxes) else None
    if (net := geometry.network) is not None:
        xy = np.asarray(net.coordinates, dtype=np.float64).reshape(-1, 2)
        if len(xy) and np.all(np.isfinite(xy)):
            (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
            m = NETWORK_MARGIN
            return shapely.box(x0 - m, y0 - m, x1 + m, y1 + m)
    if geometry.obstacles:
        return shapely.union_all(list(geometry.obstacles)).envelope
    return None


def log_exits(geometry: Geometry | None) -> tuple:
    """The exits a log's geometry records: its exit shapes, its grid's exit cells and its
    network's exit nodes."""
    if geometry is None:
        return ()
    shapes = [g for g in geometry.exits if isinstance(g, BaseGeometry) and not g.is_empty]
    if (net := geometry.network) is not None and net.kinds:
        exit_nodes = np.isin(np.asarray(net.kinds, dtype=object), EXIT_NODE_KINDS)
        xy = np.asarray(net.coordinates, dtype=np.float64).reshape(-1, 2)[exit_nodes]
        h = NODE_EXIT_M / 2
        shapes += list(shapely.box(xy[:, 0] - h, xy[:, 1] - h, xy[:, 0] + h, xy[:, 1] + h))
    if (grid := geometry.grid) is not None and grid.exits:
        cells = np.asarray(grid.exits, dtype=np.float64).reshape(-1, 2)
        size, (ox, oy) = float(grid.cell_size), grid.origin
        boxes = shapely.box(
            ox + cells[:, 0] * size,
            oy + cells[:, 1] * size,
            ox + (cells[:, 0] + 1) * size,
            oy + (cells[:, 1] + 1) * size,
        )
        # Neighbouring exit cells are one door.
        shapes += list(shapely.get_parts(shapely.union_all(boxes)))
    return tuple(shapes)


def leaving_points(tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
    """Plane points (N, 2) where agents left the log before its last tick, and (M, 2)
    where they arrived after its first."""
    first, last = tracks.first_tick, tracks.last_tick
    has = first >= 0
    order, starts = tracks.by_agent, tracks.agent_starts
    xy = tracks.rows.xy
    begin = xy[order[np.minimum(starts[:-1], max(tracks.n_rows - 1, 0))]] if tracks.n_rows else xy
    end = xy[order[np.maximum(starts[1:] - 1, 0)]] if tracks.n_rows else xy
    left = has & (last < tracks.n_ticks - 1)
    came = has & (first > 0)
    return (end[left] if tracks.n_rows else end), (begin[came] if tracks.n_rows else begin)


def infer_exits(
    tracks: Tracks,
    *,
    area: BaseGeometry | None = None,
    reach: float = EXIT_REACH_M,
    join_m: float = JOIN_M,
) -> tuple:
    """Doors where agents leave or enter near the boundary of ``area`` (default: the
    region of the tracks' geometry); see the module docstring. Line strings, metres."""
    area = region(tracks.geometry) if area is None else area
    if area is None or area.is_empty:
        return ()
    left, came = leaving_points(tracks)
    points = np.concatenate([left, came])
    if points.size == 0:
        return ()
    doors = []
    for ring in _rings(area):
        pts = shapely.points(points)
        near = shapely.distance(pts, ring) <= reach
        if not near.any():
            continue
        s = np.sort(shapely.line_locate_point(ring, pts[near]))
        doors += _stretches(ring, s, join_m)
    return tuple(doors)


def openings(
    tracks: Tracks,
    *,
    source: str = "auto",
    extra: Sequence[object] = (),
    reach: float = EXIT_REACH_M,
) -> Openings:
    """The openings of ``tracks``: ``source`` "auto" (the log's exits, inferred where it
    records none), "log", "infer" or "none", plus the shapes ``extra`` (a scene's own)."""
    if source not in OPENING_SOURCES:
        raise LogError(
            f"openings: source must be one of {', '.join(OPENING_SOURCES)}, got {source!r}"
        )
    check_extent(tracks.geometry, extra, where=place(tracks.source) if tracks.source else "log")
    shapes: list[BaseGeometry] = []
    origin: list[str] = []
    if source in ("auto", "log"):
        found = log_exits(tracks.geometry)
        shapes += found
        origin += ["log"] * len(found)
    if source == "infer" or (source == "auto" and not shapes):
        found = infer_exits(tracks, reach=reach)
        shapes += found
        origin += ["inferred"] * len(found)
    for shape in extra:
        if not isinstance(shape, BaseGeometry):
            raise LogError(f"openings: expected shapely geometries, got {type(shape).__name__}")
        shapes.append(shape)
        origin.append("scene")
    area = region(tracks.geometry)
    doors = tuple(_door(s, area, reach) for s in shapes)
    outward = np.array([_outward(d, area) for d in doors]).reshape(-1, 2)
    return Openings(tuple(shapes), doors, outward, tuple(origin))


# ------------------------------------------------------------------ helpers
def _rings(area: BaseGeometry) -> list:
    """Outer boundary rings (closed line strings) of a (multi)polygon."""
    return [
        shapely.LineString(p.exterior.coords)
        for p in shapely.get_parts(area)
        if p.geom_type == "Polygon"
    ]


def _stretches(ring, s: np.ndarray, join_m: float) -> list:
    """Stretches of ``ring`` covering the sorted arc positions ``s``, grouped."""
    length = ring.length
    breaks = np.flatnonzero(np.diff(s) > join_m)
    groups = np.split(s, breaks + 1)
    # The ring closes: a group at its end and one at its start may be one door.
    if len(groups) > 1 and (length - groups[-1][-1]) + groups[0][0] <= join_m:
        groups[0] = np.r_[groups[-1] - length, groups[0]]
        groups.pop()
    out = []
    for g in groups:
        lo, hi = g[0] - DOOR_PAD_M, g[-1] + DOOR_PAD_M
        short = MIN_DOOR_M - (hi - lo)
        if short > 0:
            lo, hi = lo - short / 2, hi + short / 2
        out.append(_substring(ring, lo, hi))
    return out


def _substring(ring, lo: float, hi: float):
    """The stretch of a closed ``ring`` from arc length ``lo`` to ``hi`` (may wrap)."""
    from shapely.ops import substring

    length = ring.length
    if hi - lo >= length:
        return ring
    lo, hi = lo % length, hi % length
    if lo <= hi:
        return substring(ring, lo, hi)
    return shapely.line_merge(shapely.union(substring(ring, lo, length), substring(ring, 0, hi)))


def _door(shape: BaseGeometry, area: BaseGeometry | None, reach: float):
    """The stretch of ``area``'s boundary that ``shape`` opens, or None: for a shape
    within ``reach`` of the boundary, the boundary under its extent along the wall
    nearest its centre (looking outward there), at least ``MIN_DOOR_M`` long."""
    if area is None or shape.is_empty:
        return None
    rings = [r for r in _rings(area) if shapely.distance(shape, r) <= reach]
    if not rings:
        return None
    ring = min(rings, key=lambda r: shapely.distance(shape, r))
    if shape.geom_type in ("LineString", "MultiLineString") and ring.buffer(1e-3).covers(shape):
        return shape  # already a stretch of the boundary (a door on a wall)
    centre = shape.centroid
    q = np.asarray(ring.interpolate(ring.project(centre)).coords[0])
    n = _outward(shapely.Point(q), area)
    if not np.all(np.isfinite(n)):
        return None
    t = np.array([-n[1], n[0]])
    pts = shapely.get_coordinates(shape) - q
    lo, hi = float((pts @ t).min()), float((pts @ t).max())
    short = MIN_DOOR_M - (hi - lo)
    if short > 0:
        lo, hi = lo - short / 2, hi + short / 2
    depth = max(float(-(pts @ n).max(initial=0.0)), float(-(pts @ n).min())) + 0.05
    band = shapely.Polygon(
        [
            q + t * lo + n * 0.05,
            q + t * hi + n * 0.05,
            q + t * hi - n * depth,
            q + t * lo - n * depth,
        ]
    )
    door = shapely.line_merge(shapely.intersection(ring, band))
    return None if door.is_empty else door


def _outward(door, area: BaseGeometry | None) -> np.ndarray:
    """The unit direction out of ``area`` at the middle of ``door`` (a line on its
    boundary, or a point there; NaN without one)."""
    nan = np.full(2, np.nan)
    if area is None or door is None or door.is_empty:
        return nan
    boundary = area.boundary
    centre = door
    if door.geom_type != "Point":
        centre = shapely.line_interpolate_point(shapely.line_merge(door), 0.5, normalized=True)
        if centre.is_empty:
            centre = door.centroid
    s = boundary.project(centre)
    a = np.asarray(boundary.interpolate(max(s - 0.05, 0.0)).coords[0])
    b = np.asarray(boundary.interpolate(min(s + 0.05, boundary.length)).coords[0])
    t = b - a
    if np.linalg.norm(t) < 1e-9:
        return nan
    n = np.array([t[1], -t[0]]) / np.linalg.norm(t)
    at = np.asarray(boundary.interpolate(s).coords[0])
    probe = shapely.Point(*(at + 0.05 * n))
    return n if not area.contains(probe) else -n
