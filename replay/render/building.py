"""Buildings: load a mesh file, or build one from the geometry a simulation log carries.

Conventions (DESIGN.md): world frame Y up, metres. A simulation plane point (x, y) maps
to world (x, h, -y), h the height above the floor; the floor's top face is at h = 0.

Built buildings follow what the simulators mean by their geometry:

* A **walkable area** (JuPedSim) is where agents may be; everything outside it is wall.
  Walls are a band ``wall_thickness`` wide *outside* the area's outer boundary, so they
  never cover a walkable point; holes in the area (pillars, obstacles) become solid
  blocks. JuPedSim exits lie *inside* the area at its edge and its boundary is wall
  everywhere, so a door only appears where the caller names one: ``openings`` are
  shapely geometries, and the stretch of outer boundary they touch gets no wall (the
  door is exactly as wide as that stretch).
* **Obstacles** (Vadere) are solids of their own; gaps between them are the doors.
* A **grid** (cell-based models) builds its blocked cells, merged into as few solids as
  their shape allows (one polygon per connected wall, not one box per cell); exit cells
  are never walled, even if the log also marks them blocked.
* A **network** alone has no shape: it gets a floor under its nodes, 1 m beyond them.

With ``lowered_toward`` (the plane direction toward a camera outside), walls next to a
stretch of the region's boundary that faces that way (its outward normal within 60
degrees of it) are built only ``lowered_height`` tall: the classic cut-away, so the wall
between the camera and the room hides nobody next to it.

Each part is a closed prism with outward normals. Faces carry colours (``FLOOR_COLOR``,
``WALL_COLOR``, ``OBSTACLE_COLOR``) and ``mesh.metadata["parts"]`` maps each part name to
its ``(first_face, end_face)`` range, so a renderer can colour or hide parts.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import cast

import numpy as np
import shapely
import trimesh
from numpy.typing import ArrayLike
from shapely.geometry.base import BaseGeometry

from replay import limits
from replay.errors import SceneError, echo, place
from replay.simlog.exits import NETWORK_MARGIN, farthest_m, region
from replay.simlog.tracks import Geometry, Grid, Network

MESH_FORMATS = ("obj", "gltf", "glb", "stl", "ply")
FLOOR_COLOR = (200, 196, 186, 255)
WALL_COLOR = (150, 160, 175, 255)
OBSTACLE_COLOR = (120, 128, 140, 255)
FLOOR_THICKNESS = 0.05  # metres below h = 0, so the floor is a closed slab
MIN_SIZE = 0.001  # metres: the thinnest wall, the lowest obstacle that can be built
# Plane (x, y, z=h) -> world (x, h, -y): a proper rotation, so face winding is kept.
PLANE_TO_WORLD = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
_UP_AXES = {"y": np.eye(4), "z": PLANE_TO_WORLD}


# ----------------------------------------------------------------------- mesh files
def load_building(
    path: str | os.PathLike[str], *, units: float = 1.0, up: str = "y"
) -> trimesh.Trimesh:
    """Read a building mesh (OBJ, glTF/GLB, STL, PLY) as one mesh in world metres.

    Parameters
    ----------
    path : str or Path
    units : float, keyword-only
        Metres per file unit (0.01 for a file in centimetres).
    up : {"y", "z"}, keyword-only
        The file's up axis. ``"z"`` (CAD and most STL files) is turned so that file
        (x, y, z) lands at world (x, z, -y), the same mapping as simulation coordinates.

    Returns
    -------
    trimesh.Trimesh
        All meshes of the file's scene, with their node transforms applied, merged.
    """
    path = Path(path)
    if up not in _UP_AXES:
        raise SceneError(f"{place(path)}: up axis must be 'y' or 'z', got {echo(up)}")
    if not (np.isfinite(units) and units > 0):
        raise SceneError(f"{place(path)}: units must be a positive number of metres, got {units!r}")
    kind = path.suffix.lower().lstrip(".")
    if kind not in MESH_FORMATS:
        raise SceneError(
            f"{place(path)}: building mesh must be one of "
            f"{', '.join(MESH_FORMATS)}, got {path.suffix or 'no extension'!r}"
        )
    if not path.is_file():
        raise SceneError(f"{place(path)}: building mesh not found ({path})")
    mesh = _read_mesh(path, kind)
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        mesh.apply_transform(_UP_AXES[up] @ np.diag([units, units, units, 1.0]))
    if not np.all(np.isfinite(mesh.vertices)):
        raise SceneError(
            f"{place(path)}: vertex coordinates times units = {units:g} are not all finite"
        )
    limits.check(
        "extent",
        float(np.abs(mesh.vertices).max()),
        where=place(path),
        what="m from the origin",
        asked=f"the farthest vertex coordinate, with units = {units:g}",
    )
    mesh.metadata["source"] = str(path)
    return mesh


def _read_mesh(path: Path, kind: str) -> trimesh.Trimesh:
    try:
        loaded = trimesh.load(path, file_type=kind, force="scene", process=False)
        mesh = loaded.to_geometry() if isinstance(loaded, trimesh.Scene) else loaded
    except Exception as err:  # trimesh raises many types for broken files
        raise SceneError(
            f"{place(path)}: cannot read the {kind.upper()} file: {type(err).__name__}: {err}"
        ) from err
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneError(f"{place(path)}: expected a triangle mesh, found no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise SceneError(f"{place(path)}: vertex coordinates are not all finite numbers")
    return mesh


# ------------------------------------------------------------- built from a log
def building_from_geometry(
    geometry: Geometry,
    *,
    wall_height: float = 2.5,
    obstacle_height: float | None = None,
    wall_thickness: float = 0.2,
    floor: bool = True,
    openings: Sequence[object] = (),
    lowered_toward: ArrayLike | None = None,
    lowered_height: float = 0.4,
    source: str = "",
) -> trimesh.Trimesh:
    """A floor, walls and obstacles built from a log's geometry (see module docstring).

    Parameters
    ----------
    geometry : replay.simlog.tracks.Geometry
    wall_height, wall_thickness : float, keyword-only
        Metres.
    obstacle_height : float or None, keyword-only
        Metres; obstacles (desks, pillars, holes in the walkable area) are this tall
        (None: as tall as the walls).
    floor : bool, keyword-only
        Build the floor slab (top at h = 0, ``FLOOR_THICKNESS`` thick).
    openings : iterable of shapely geometries, keyword-only
        Doors: no wall is built along the stretches of the walkable area's outer boundary
        that they touch (within 1 mm).
    lowered_toward : array_like, shape (2,), or None, keyword-only
        Plane direction toward the camera: walls facing it are ``lowered_height`` tall.
    source : str, keyword-only
        File the geometry came from, for messages.

    Returns
    -------
    trimesh.Trimesh
        World coordinates; ``metadata["parts"]`` gives the face range of each part.
    """
    where = place(source) if source else "geometry"
    obstacle_height = wall_height if obstacle_height is None else obstacle_height
    for name, value in (
        ("wall_height", wall_height),
        ("wall_thickness", wall_thickness),
        ("obstacle_height", obstacle_height),
    ):
        # Thinner than this, trimesh cannot extrude ("Height must be nonzero!").
        if not (np.isfinite(value) and value >= MIN_SIZE):
            raise SceneError(
                f"{where}: {name} must be a number of metres >= {MIN_SIZE:g}, got {value!r}"
            )
        limits.check("extent", value, where=f"{where}: {name}")
    _check_size(geometry, where)
    walls, solids, ground = _plan(geometry, wall_thickness, _openings(openings, where), where)
    lowered = shapely.Polygon()
    if lowered_toward is not None:
        reach = max(2.0 * wall_thickness, geometry.grid.cell_size if geometry.grid else 0.0)
        lowered, walls = _cut_away(walls, region(geometry), lowered_toward, reach + 1e-3)
    parts = []
    if floor:
        parts.append(("floor", _extrude(ground, -FLOOR_THICKNESS, 0.0), FLOOR_COLOR))
    parts.append(("walls", _extrude(walls, 0.0, wall_height), WALL_COLOR))
    low = min(lowered_height, wall_height)
    parts.append(("lowered_walls", _extrude(lowered, 0.0, low), WALL_COLOR))
    parts.append(("obstacles", _extrude(solids, 0.0, obstacle_height), OBSTACLE_COLOR))
    return _assemble(parts, source)


def _check_size(geometry: Geometry, where: str) -> None:
    """Refuse geometry too large to build before building any of it: the vertices of the
    shapes (the grid's walls counted as the rectangles they merge into) against the
    ``vertices`` limit, and every coordinate against ``extent``."""
    shapes = [g for g in (geometry.walkable, *geometry.obstacles) if isinstance(g, BaseGeometry)]
    count = sum(int(shapely.get_num_coordinates(g)) for g in shapes)
    grid = geometry.grid
    if (
        grid is not None
        and grid.blocked is not None
        and grid.blocked.shape == tuple(grid.shape)[::-1]
    ):
        count += 4 * len(_wall_runs(grid)[0])  # a bad mask is reported by _grid_plan
    limits.check("vertices", count, where=where, asked="of the geometry to build")
    farthest = farthest_m(geometry)
    if not np.isfinite(farthest):
        raise SceneError(f"{where}: geometry coordinates are not all finite")
    limits.check("extent", farthest, where=where, what="m from the origin", asked="the geometry")


def _plan(geometry: Geometry, thickness: float, doors: BaseGeometry, where: str):
    """Plane polygons (walls, obstacle solids, floor) for the geometry."""
    walls: list[BaseGeometry] = []
    solids: list[BaseGeometry] = []
    floors: list[BaseGeometry] = []
    if geometry.walkable is not None:
        area = _polygonal(geometry.walkable, f"{where}: walkable area")
        walls.append(_boundary_walls(area, thickness, doors))
        solids.extend(shapely.Polygon(ring) for poly in _polygons(area) for ring in poly.interiors)
        floors.append(
            shapely.union_all([shapely.Polygon(p.exterior) for p in _polygons(area)]).buffer(
                thickness, join_style="mitre"
            )
        )
    for i, obstacle in enumerate(geometry.obstacles):
        solids.append(_solid(obstacle, thickness, f"{where}: obstacle {i}"))
    if geometry.grid is not None:
        blocked, cells = _grid_plan(geometry.grid, where)
        walls.append(blocked)
        floors.append(cells)
    if not floors and solids:  # obstacles only (Vadere): floor under all of them
        floors.append(shapely.union_all(solids).envelope.buffer(thickness, join_style="mitre"))
    if not floors and geometry.network is not None:
        floors.append(_network_floor(geometry.network, where))
    if not floors:
        raise SceneError(
            f"{where}: the log has no walkable area, obstacles, grid or network "
            "to build a building from; give the scene a building mesh"
        )
    solid = shapely.union_all(solids) if solids else shapely.Polygon()
    # Obstacles touching a wall are drawn once, as obstacle, never as two coincident solids.
    return (
        shapely.union_all(walls).difference(solid) if walls else shapely.Polygon(),
        solid,
        shapely.union_all(floors),
    )


def _boundary_walls(area, thickness: float, doors: BaseGeometry):
    """The band just outside the area's outer boundary, minus the door stretches."""
    outline = shapely.union_all([shapely.Polygon(p.exterior) for p in _polygons(area)])
    band = outline.buffer(thickness, join_style="mitre").difference(outline)
    if doors.is_empty:
        return band
    gaps = outline.boundary.intersection(doors.buffer(1e-3))
    # Flat caps: the cut is exactly as long as the touched stretch, through the band.
    cut = gaps.buffer(2.0 * thickness, cap_style="flat", join_style="mitre")
    return band.difference(cut)


def _cut_away(walls, area, toward, reach: float):
    """(near, far) wall polygons: near, the walls within ``reach`` of a stretch of
    ``area``'s boundary whose outward normal is within 60 degrees of ``toward``."""
    t = np.asarray(toward, dtype=np.float64)
    if area is None or walls.is_empty or not np.linalg.norm(t) > 0:
        return shapely.Polygon(), walls
    t = t / np.linalg.norm(t)
    near = []
    for poly in _polygons(area):
        ring = shapely.get_coordinates(shapely.geometry.polygon.orient(poly, 1.0).exterior)
        d = np.diff(ring, axis=0)
        length = np.linalg.norm(d, axis=1)
        ok = length > 1e-9
        normal = np.stack([d[:, 1], -d[:, 0]], axis=1) / np.where(ok, length, 1.0)[:, None]
        facing = ok & (normal @ t >= 0.5)  # counter-clockwise: outward is to the right
        near += [shapely.LineString(ring[i : i + 2]) for i in np.flatnonzero(facing)]
    if not near:
        return shapely.Polygon(), walls
    zone = shapely.union_all(near).buffer(reach, cap_style="flat", join_style="mitre")
    return walls.intersection(zone), walls.difference(zone)


def _grid_plan(grid: Grid, where: str):
    """(blocked cells merged, the whole grid's rectangle) in plane metres."""
    cols, rows = grid.shape
    size = float(grid.cell_size)
    if not (np.isfinite(size) and size > 0) or cols <= 0 or rows <= 0:
        raise SceneError(
            f"{where}: grid needs a positive cell size and shape, got "
            f"cell_size={grid.cell_size!r}, shape={grid.shape!r}"
        )
    ox, oy = grid.origin
    floor = shapely.box(ox, oy, ox + cols * size, oy + rows * size)
    if grid.blocked is None:
        return shapely.Polygon(), floor
    blocked = np.array(grid.blocked, dtype=bool)
    if blocked.shape != (rows, cols):
        raise SceneError(
            f"{where}: grid blocked mask must have shape (rows, columns) = "
            f"{(rows, cols)}, got {blocked.shape}"
        )
    r, c0, c1 = _wall_runs(grid)
    boxes = shapely.box(ox + c0 * size, oy + r * size, ox + c1 * size, oy + (r + 1) * size)
    # The union merges neighbouring runs into one polygon per connected wall.
    return shapely.union_all(boxes), floor


def _wall_runs(grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocked cells (exits open) as runs along each row: row, first column, end column.

    One rectangle per run instead of one per cell: a wall along a row is one box, and
    the union that merges them has far fewer shapes to merge.
    """
    cols, rows = grid.shape
    blocked = np.array(grid.blocked, dtype=bool)
    exits = np.asarray(grid.exits, dtype=np.int64).reshape(-1, 2)
    inside = (exits[:, 0] >= 0) & (exits[:, 0] < cols) & (exits[:, 1] >= 0) & (exits[:, 1] < rows)
    blocked[exits[inside, 1], exits[inside, 0]] = False
    edges = np.diff(np.pad(blocked, ((0, 0), (1, 1))).astype(np.int8), axis=1)
    r0, c0 = np.nonzero(edges == 1)  # row-major: starts and ends pair up in order
    _, c1 = np.nonzero(edges == -1)
    return r0, c0, c1


def _network_floor(network: Network, where: str):
    xy = np.asarray(network.coordinates, dtype=np.float64).reshape(-1, 2)
    if len(xy) == 0 or not np.all(np.isfinite(xy)):
        raise SceneError(f"{where}: network has no usable node coordinates")
    (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
    return shapely.box(
        x0 - NETWORK_MARGIN, y0 - NETWORK_MARGIN, x1 + NETWORK_MARGIN, y1 + NETWORK_MARGIN
    )


# ------------------------------------------------------------------ shapely helpers
def _polygonal(geom, what: str):
    """A valid (Multi)Polygon, or a SceneError saying what was found."""
    if not isinstance(geom, BaseGeometry):
        raise SceneError(f"{what}: expected a shapely polygon, got {type(geom).__name__}")
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    polys = _polygons(geom)
    if not polys:
        raise SceneError(f"{what}: expected a polygon with area, got {geom.geom_type}")
    return shapely.MultiPolygon(polys) if len(polys) > 1 else polys[0]


def _polygons(geom) -> list:
    """The polygons with area inside any geometry (collections flattened)."""
    parts = shapely.get_parts(geom)
    return [p for p in parts if isinstance(p, shapely.Polygon) and p.area > 0] + [
        q
        for p in parts
        if isinstance(p, shapely.MultiPolygon | shapely.GeometryCollection)
        for q in _polygons(p)
    ]


def _solid(geom, thickness: float, what: str):
    """Obstacle footprint: polygons as they are, lines (thin walls) given thickness."""
    if not isinstance(geom, BaseGeometry) or geom.is_empty:
        raise SceneError(f"{what}: expected a shapely geometry, got {echo(geom)}")
    if geom.geom_type in ("LineString", "LinearRing", "MultiLineString"):
        return geom.buffer(0.5 * thickness, cap_style="flat", join_style="mitre")
    return _polygonal(geom, what)


def _openings(openings, where: str) -> BaseGeometry:
    items = [openings] if isinstance(openings, BaseGeometry) else list(openings)
    for i, item in enumerate(items):
        if not isinstance(item, BaseGeometry):
            raise SceneError(
                f"{where}: opening {i} must be a shapely geometry, got {type(item).__name__}"
            )
    return shapely.union_all(items) if items else shapely.Polygon()


# ------------------------------------------------------------------- mesh building
def _extrude(geom, bottom: float, top: float) -> trimesh.Trimesh | None:
    """Plane polygons extruded from h = bottom to h = top, in world coordinates."""
    # Repeated points (shapely leaves some after buffer/difference) would give zero-length
    # edges and an open prism; collinear ones only cost triangles.
    clean = shapely.remove_repeated_points(shapely.simplify(geom, 0.0), tolerance=1e-9)
    try:
        prisms = [trimesh.creation.extrude_polygon(p, top - bottom) for p in _polygons(clean)]
    except ValueError as err:
        if "triangulation engine" not in str(err):
            raise
        raise SceneError(
            "building a mesh from log geometry needs a polygon triangulator: "
            "pip install mapbox-earcut"
        ) from err
    if not prisms:
        return None
    mesh = cast(trimesh.Trimesh, trimesh.util.concatenate(prisms))
    mesh.apply_translation([0.0, 0.0, bottom])
    mesh.apply_transform(PLANE_TO_WORLD)
    return mesh


def _assemble(parts, source: str) -> trimesh.Trimesh:
    meshes, ranges, start = [], {}, 0
    for name, mesh, color in parts:
        if mesh is None:
            continue
        mesh.visual.face_colors = np.broadcast_to(np.asarray(color, np.uint8), (len(mesh.faces), 4))
        meshes.append(mesh)
        ranges[name] = (start, start + len(mesh.faces))
        start += len(mesh.faces)
    building = cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))
    building.metadata.update(parts=ranges, source=source)
    return building
