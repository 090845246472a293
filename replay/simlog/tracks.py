"""The one in-memory model every simulation-log reader returns.

Conventions: seconds, metres, simulation plane (x, y); a plane point maps to world
(x, h, -y) with h the floor height (done by later stages, not here). Arrays are indexed
tick first, then agent: ``positions[t, a]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Grid:
    """A cell space: cell (col, row) has its lower-left corner at origin + (col, row) * size."""

    cell_size: float
    origin: tuple[float, float]
    shape: tuple[int, int]  # (columns, rows)
    blocked: np.ndarray | None = None  # (rows, columns) bool, True = wall
    exits: tuple[tuple[int, int], ...] = ()  # (col, row) cells

    def cell_centres(self, cols, rows) -> np.ndarray:
        """Plane coordinates (..., 2) of the centres of cells (cols, rows)."""
        ox, oy = self.origin
        return np.stack(
            [
                ox + (np.asarray(cols) + 0.5) * self.cell_size,
                oy + (np.asarray(rows) + 0.5) * self.cell_size,
            ],
            axis=-1,
        )


@dataclass(frozen=True, eq=False)
class Network:
    """A node graph: rooms, doors, stairs at plane coordinates on levels."""

    node_ids: tuple[str, ...]
    coordinates: np.ndarray  # (N, 2) metres
    levels: np.ndarray  # (N,) int
    edges: np.ndarray  # (E, 2) node indices
    kinds: tuple[str, ...] = ()  # per node: "room", "door", "stair", ... (may be empty)


@dataclass(frozen=True, eq=False)
class Geometry:
    """Scene geometry a log carries; any part may be missing."""

    walkable: object | None = None  # shapely (Multi)Polygon, metres
    obstacles: tuple = ()  # shapely geometries, metres
    grid: Grid | None = None
    network: Network | None = None


@dataclass(frozen=True, eq=False)
class Tracks:
    """Per-agent, per-tick positions and actions.

    Attributes
    ----------
    agent_ids : ndarray of int64, shape (A,)
    times : ndarray of float64, shape (T,)
        Seconds, strictly increasing.
    positions : ndarray of float64, shape (T, A, 2)
        Plane positions in metres (NaN where not valid).
    valid : ndarray of bool, shape (T, A)
        The agent exists at that tick (agents enter and leave; gaps allowed).
    actions : ndarray of int16, shape (T, A)
        Codes into ``vocabulary`` (-1 where not valid).
    vocabulary : tuple of str
        Action words, e.g. ("idle", "walk", "run").
    levels : ndarray of int, shape (T, A), or None
        Floor index when the log has several levels.
    geometry : Geometry or None
    source : str
        The file the tracks were read from (for messages).
    format : str
        The reader that produced them ("native", "jupedsim", ...).
    actions_derived : bool
        True when actions were derived from speed because the log had none.
    """

    agent_ids: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    valid: np.ndarray
    actions: np.ndarray
    vocabulary: tuple[str, ...]
    levels: np.ndarray | None = None
    geometry: Geometry | None = None
    source: str = ""
    format: str = ""
    actions_derived: bool = False
    metadata: dict = field(default_factory=dict)

    @property
    def n_agents(self) -> int:
        return self.agent_ids.shape[0]

    @property
    def n_ticks(self) -> int:
        return self.times.shape[0]
