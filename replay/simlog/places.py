"""Places a log's geometry names: its exits and its walkable area, as plane polygons.

Exits come from a grid's exit cells (each cell a square) and a network's nodes of kind
``exit`` (a 1 m square around the node); formats without exits (JuPedSim, jpscore,
Vadere as read here) have none, and a scene's ``[overlay] plane_exits_m`` adds its own.
The walkable area is the log's own polygon, else a grid's open cells, else the box around
where agents went (1 m margin). Plane metres throughout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from replay.simlog.tracks import Geometry

EXIT_NODE_KINDS = ("exit",)
NODE_EXIT_SIZE_M = 1.0


def exit_polygons(geometry: Geometry | None) -> list[np.ndarray]:
    """The exits ``geometry`` records, each an (n, 2) polygon."""
    out: list[np.ndarray] = []
    if geometry is None:
        return out
    if geometry.grid is not None and geometry.grid.exits:
        g = geometry.grid
        for col, row in g.exits:
            x, y = g.origin[0] + col * g.cell_size, g.origin[1] + row * g.cell_size
            s = g.cell_size
            out.append(np.array([[x, y], [x + s, y], [x + s, y + s], [x, y + s]]))
    net = geometry.network
    if net is not None and net.kinds:
        h = NODE_EXIT_SIZE_M / 2
        for (x, y), kind in zip(net.coordinates, net.kinds, strict=False):
            if kind in EXIT_NODE_KINDS:
                corners = [[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]]
                out.append(np.array(corners))
    return out


def walkable_polygon(geometry: Geometry | None, points: ArrayLike) -> Any:
    """A shapely polygon of where agents may walk (see the module docstring); ``points``
    (n, 2) are the log's positions, for the fallback box."""
    import shapely
    import shapely.affinity

    if geometry is not None and geometry.walkable is not None:
        return geometry.walkable
    if geometry is not None and geometry.grid is not None:
        g = geometry.grid
        cols, rows = g.shape
        blocked = np.zeros((rows, cols), bool) if g.blocked is None else np.asarray(g.blocked)
        r, c = np.nonzero(~blocked)
        if r.size:  # united in whole cells (exact), then scaled: no slivers between cells
            cells = shapely.union_all(shapely.box(c, r, c + 1, r + 1))
            cells = shapely.affinity.scale(cells, g.cell_size, g.cell_size, origin=(0, 0))
            return shapely.affinity.translate(cells, *g.origin)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.size == 0:
        return shapely.box(-5.0, -5.0, 5.0, 5.0)
    lo, hi = p.min(axis=0) - 1.0, p.max(axis=0) + 1.0
    return shapely.box(lo[0], lo[1], hi[0], hi[1])


def distance_to_exits(points: ArrayLike, exits: Sequence[ArrayLike]) -> np.ndarray:
    """Distance (n,) in metres from each plane point (n, 2) to the nearest exit polygon
    (0 inside one); ``inf`` without exits."""
    import shapely

    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not len(exits):
        return np.full(p.shape[0], np.inf)
    union = shapely.union_all([shapely.Polygon(e) for e in exits])
    return shapely.distance(shapely.points(p), union)
