"""The one in-memory model every simulation-log reader returns.

Conventions: seconds, metres, simulation plane (x, y); a plane point maps to world
(x, h, -y) with h the floor height (done by later stages, not here).

A log is stored as its rows -- one per (tick, agent) the file records -- sorted by tick,
then agent: memory follows what the file holds, not agents x ticks (a log of 6,000
one-tick agents is 6,000 rows, not 36 million cells). Dense ``(t, a)`` arrays exist
only for the windows a later stage asks for (:meth:`Tracks.dense`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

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
    """Scene geometry a log carries; any part may be missing.

    ``exits`` are the places the log says agents leave or enter by (shapely geometries,
    metres): the native format's exit areas, jpscore's transitions and crossings,
    Vadere's targets. A grid's exit cells stay in ``grid.exits``;
    :func:`replay.simlog.exits.openings` gathers both (or infers openings where a log
    records none).
    """

    walkable: object | None = None  # shapely (Multi)Polygon, metres
    obstacles: tuple = ()  # shapely geometries, metres
    grid: Grid | None = None
    network: Network | None = None
    exits: tuple = ()  # shapely geometries, metres


@dataclass(frozen=True, eq=False)
class Rows:
    """The rows of a log, sorted by tick, then agent (tick-major, as logs are written).

    Attributes
    ----------
    tick : ndarray of int32, shape (N,)
        Index into ``Tracks.times``.
    agent : ndarray of int32, shape (N,)
        Index into ``Tracks.agent_ids``. (32 bits: 8 bytes a row fewer than int64; cast
        to int64 before combining the two into one key.)
    xy : ndarray of float64, shape (N, 2)
        Plane position in metres.
    action : ndarray of int16, shape (N,)
        Code into ``Tracks.vocabulary`` (-1: none recorded).
    level : ndarray of int64, shape (N,), or None
        Floor index, when the log has several levels.
    """

    tick: np.ndarray
    agent: np.ndarray
    xy: np.ndarray
    action: np.ndarray
    level: np.ndarray | None = None

    def __len__(self) -> int:
        return self.tick.shape[0]

    def take(self, index) -> Rows:
        """The rows at ``index`` (indices or a boolean mask), order kept."""
        level = None if self.level is None else self.level[index]
        return Rows(self.tick[index], self.agent[index], self.xy[index], self.action[index], level)


@dataclass(frozen=True, eq=False)
class Dense:
    """Dense arrays of a window of ticks and a set of agents (see :meth:`Tracks.dense`).

    ``ticks`` (t,) and ``agents`` (a,) are indices into the log's ticks and agents;
    ``positions`` (t, a, 2) is NaN, ``actions`` (t, a) -1 and ``levels`` (t, a) -1 where
    ``valid`` (t, a) is False.
    """

    ticks: np.ndarray
    agents: np.ndarray
    positions: np.ndarray
    valid: np.ndarray
    actions: np.ndarray
    levels: np.ndarray | None


@dataclass(frozen=True, eq=False)
class Tracks:
    """Positions and actions of agents over ticks, stored as the log's rows.

    Attributes
    ----------
    agent_ids : ndarray of int64, shape (A,)
        Sorted (words are kept as given when a log names agents).
    times : ndarray of float64, shape (T,)
        Seconds of each tick present in the log, strictly increasing.
    rows : Rows
        One per (tick, agent) recorded, sorted by tick, then agent.
    vocabulary : tuple of str
        Action words, e.g. ("idle", "walk", "run").
    geometry : Geometry or None
    source : str
        The file the tracks were read from (for messages).
    format : str
        The reader that produced them ("native", "jupedsim", ...).
    actions_derived : bool
        True when actions were derived from speed because the log had none.
    metadata : dict
        Reader specifics (``ticks``: the log's own tick numbers, (T,)).
    """

    agent_ids: np.ndarray
    times: np.ndarray
    rows: Rows
    vocabulary: tuple[str, ...] = ()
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

    @property
    def n_rows(self) -> int:
        return len(self.rows)

    @property
    def has_levels(self) -> bool:
        return self.rows.level is not None

    @cached_property
    def tick_starts(self) -> np.ndarray:
        """(T + 1,) row offsets: the rows of tick ``k`` are ``tick_starts[k]:tick_starts[k+1]``."""
        return np.searchsorted(self.rows.tick, np.arange(self.n_ticks + 1))

    @cached_property
    def by_agent(self) -> np.ndarray:
        """(N,) row indices sorted by agent, then tick: each agent's rows in time order."""
        return np.argsort(self.rows.agent, kind="stable").astype(np.int32)

    @cached_property
    def agent_starts(self) -> np.ndarray:
        """(A + 1,) offsets into :attr:`by_agent`: agent ``a`` owns
        ``by_agent[agent_starts[a]:agent_starts[a+1]]``."""
        return np.searchsorted(self.rows.agent[self.by_agent], np.arange(self.n_agents + 1))

    @cached_property
    def first_tick(self) -> np.ndarray:
        """(A,) index of each agent's first tick (-1 for an agent without rows)."""
        return self._agent_end(self.agent_starts[:-1])

    @cached_property
    def last_tick(self) -> np.ndarray:
        """(A,) index of each agent's last tick (-1 for an agent without rows)."""
        return self._agent_end(self.agent_starts[1:] - 1)

    def _agent_end(self, at: np.ndarray) -> np.ndarray:
        empty = self.agent_starts[1:] == self.agent_starts[:-1]
        if self.n_rows == 0:
            return np.full(self.n_agents, -1, dtype=np.int64)
        tick = self.rows.tick[self.by_agent[np.clip(at, 0, self.n_rows - 1)]]
        return np.where(empty, -1, tick)

    def agents_between(self, first: int, last: int) -> np.ndarray:
        """Sorted indices of the agents with a row at any tick in ``first..last``."""
        lo, hi = self.tick_starts[max(first, 0)], self.tick_starts[min(last + 1, self.n_ticks)]
        return np.unique(self.rows.agent[lo:hi])

    def dense(self, ticks=None, agents=None) -> Dense:
        """Dense arrays of a window: ``ticks`` a range (or slice) of tick indices, default
        all; ``agents`` sorted agent indices, default all (:meth:`agents_between` gives
        those with a row in a window).

        Memory is ticks x agents of the window: ask for windows of a long log.
        """
        if ticks is None:
            ticks = range(self.n_ticks)
        elif isinstance(ticks, slice):
            ticks = range(*ticks.indices(self.n_ticks))
        first, stop = (ticks.start, ticks.stop) if len(ticks) else (0, 0)
        lo, hi = self.tick_starts[first], self.tick_starts[stop]
        window = self.rows.take(slice(lo, hi))
        agents = np.arange(self.n_agents) if agents is None else np.asarray(agents, np.int64)
        slot = np.full(self.n_agents, -1, dtype=np.int64)
        slot[agents] = np.arange(agents.shape[0])
        keep = slot[window.agent] >= 0
        ti, ai = window.tick[keep] - first, slot[window.agent[keep]]
        shape = (stop - first, agents.shape[0])
        positions = np.full(shape + (2,), np.nan)
        positions[ti, ai] = window.xy[keep]
        valid = np.zeros(shape, dtype=bool)
        valid[ti, ai] = True
        actions = np.full(shape, -1, dtype=np.int16)
        actions[ti, ai] = window.action[keep]
        levels = None
        if window.level is not None:
            levels = np.full(shape, -1, dtype=np.int64)
            levels[ti, ai] = window.level[keep]
        return Dense(np.arange(first, stop), agents, positions, valid, actions, levels)

    def with_actions(self, codes, vocabulary, *, derived: bool) -> Tracks:
        """The same tracks with per-row action ``codes`` (N,) into ``vocabulary``."""
        rows = replace(self.rows, action=np.asarray(codes, dtype=np.int16))
        return replace(self, rows=rows, vocabulary=tuple(vocabulary), actions_derived=derived)

    @classmethod
    def from_dense(
        cls,
        agent_ids,
        times,
        positions,
        valid,
        actions=None,
        vocabulary=(),
        *,
        levels=None,
        **fields,
    ) -> Tracks:
        """Tracks from dense (T, A) arrays (tests, benchmarks, small synthetic logs)."""
        valid = np.asarray(valid, dtype=bool)
        ti, ai = np.nonzero(valid)  # tick-major, as rows are kept
        codes = (
            np.full(ti.shape, -1, np.int16)
            if actions is None
            else np.asarray(actions)[ti, ai].astype(np.int16)
        )
        level = None if levels is None else np.asarray(levels)[ti, ai].astype(np.int64)
        rows = Rows(
            ti.astype(np.int32),
            ai.astype(np.int32),
            np.asarray(positions, dtype=np.float64)[ti, ai],
            codes,
            level,
        )
        return cls(
            np.asarray(agent_ids),
            np.asarray(times, dtype=np.float64),
            rows,
            tuple(vocabulary),
            **fields,
        )
