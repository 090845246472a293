"""Crowd density on a grid of floor cells, with PedPy (the field's analysis library).

``classic``: the agents in each cell over the cell's area (PedPy's classic density
profile, persons / m²); ``voronoi``: each agent's Voronoi cell (cut off at 1 m, within
the walkable area) carries a density of 1 / its area, and each grid cell the
area-weighted mean of the Voronoi cells over it (PedPy's Voronoi density profile).
Classic costs a few tens of milliseconds for 300 agents; Voronoi about a second.

Conventions: simulation plane (x, y), metres. PedPy and pandas are imported only when a
density is asked for.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import RenderError

DENSITY_METHODS = ("classic", "voronoi")


@dataclass(frozen=True, eq=False)
class DensityGrid:
    """``values`` (rows, cols) persons / m²; row 0 is the top (largest y); cell ``(i, j)``
    spans x from ``x0 + j * cell`` and y down from ``y1 - i * cell``."""

    values: np.ndarray
    x0: float
    y1: float
    cell: float

    def at(self, xy: ArrayLike) -> np.ndarray:
        """Density at plane points (..., 2); 0 outside the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        rows, cols = self.values.shape
        j = np.floor((xy[..., 0] - self.x0) / self.cell)
        i = np.floor((self.y1 - xy[..., 1]) / self.cell)
        inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols) & np.isfinite(i + j)
        ii = np.where(inside, i, 0).astype(np.int64)
        jj = np.where(inside, j, 0).astype(np.int64)
        return np.where(inside, self.values[ii, jj], 0.0)


def density_grid(
    points: ArrayLike, walkable: Any, /, *, method: str = "classic", cell_m: float = 1.0
) -> DensityGrid:
    """The density of agents at ``points`` (n, 2) over ``walkable`` (a shapely polygon).

    Returns a :class:`DensityGrid` whose cells of ``cell_m`` metres cover the walkable
    area's bounding box. Points outside the walkable area count for no cell (classic)
    or are left out (Voronoi).
    """
    if method not in DENSITY_METHODS:
        raise RenderError(
            f"density: method must be one of {', '.join(DENSITY_METHODS)}, got {method!r}"
        )
    if not cell_m > 0:
        raise RenderError(f"density: cell size must be > 0 m, got {cell_m!r}")
    import pandas as pd
    import pedpy
    import shapely

    xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if walkable.geom_type != "Polygon":  # PedPy takes one polygon: rooms apart get a box
        walkable = shapely.box(*walkable.bounds)
    try:
        area = pedpy.WalkableArea(walkable)
    except Exception as err:  # PedPy's GeometryError and shapely's own
        raise RenderError(f"density: PedPy cannot use the walkable area ({err})") from err
    x0, _, _, y1 = walkable.bounds
    inside = shapely.contains_xy(walkable, xy[:, 0], xy[:, 1])
    xy = xy[inside]
    frame = pd.DataFrame({"id": np.arange(len(xy)), "frame": 0, "x": xy[:, 0], "y": xy[:, 1]})
    empty = pedpy.get_grid_cells(walkable_area=area, grid_size=cell_m)
    if len(xy) == 0:
        return DensityGrid(np.zeros(empty[1:]), float(x0), float(y1), float(cell_m))
    with warnings.catch_warnings():  # PedPy warns about pandas internals it uses
        warnings.simplefilter("ignore")
        if method == "voronoi":
            traj = pedpy.TrajectoryData(data=frame, frame_rate=1.0)
            frame = pedpy.compute_individual_voronoi_polygons(
                traj_data=traj,
                walkable_area=area,
                cut_off=pedpy.Cutoff(radius=1.0, quad_segments=3),
            )
            how = pedpy.DensityMethod.VORONOI
        else:
            how = pedpy.DensityMethod.CLASSIC
        (values,) = pedpy.compute_density_profile(
            data=frame, walkable_area=area, grid_size=cell_m, density_method=how
        )
    return DensityGrid(np.asarray(values, dtype=np.float64), float(x0), float(y1), float(cell_m))
