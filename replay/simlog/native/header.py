"""The native ``replay-log`` format's constants and its header: ``# key: value`` lines.

``_parse_header`` reads from the ``# replay-log N`` line through the column line and
returns a checked :class:`_Header`: the space, tick length in seconds, declared actions
and geometry (grid cells of ``cell`` metres from ``origin``, network nodes in metres,
WKT shapes). The format is specified in ``docs/log-format.md``; the reader is in
:mod:`.reader`, the data rows in :mod:`.rows`, the writer in :mod:`.writer`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from replay import limits
from replay.errors import LogError, echo, place
from replay.simlog.tracks import Geometry, Grid, Network

MAGIC = "# replay-log"
#: Versions of the format this reader understands (it writes the last one).
KNOWN_VERSIONS = (1,)

# Rows per loadtxt call: large enough to amortise the call, small enough that the
# transient string columns (64 characters each) stay at a few MB. The writer writes
# its rows in blocks of the same size.
CHUNK_LINES = 16_384
# Longest action word / node id; loadtxt would silently cut a longer one.
_WORD = 64

_INT, _FLOAT, _WORDCOL = "i8", "f8", f"U{_WORD}"
COLUMN_TYPES = {
    "tick": _INT,
    "agent": _INT,
    "time": _FLOAT,
    "col": _INT,
    "row": _INT,
    "x": _FLOAT,
    "y": _FLOAT,
    "node": _WORDCOL,
    "to": _WORDCOL,
    "fraction": _WORDCOL,
    "action": _WORDCOL,
    "level": _INT,
}
REQUIRED = {
    "grid": ("tick", "agent", "col", "row"),
    "network": ("tick", "agent", "node"),
    "continuous": ("tick", "agent", "x", "y"),
}
ALLOWED = {
    "grid": {"time", "action", "level"},
    "network": {"time", "action", "to", "fraction"},
    "continuous": {"time", "action", "level"},
}


# ---------------------------------------------------------------- header

SINGLE_KEYS = ("space", "tick", "actions", "actions-derived", "cell", "origin", "grid", "walkable")
REPEATED_KEYS = ("blocked", "exit", "node", "edge", "obstacle")
SPACES = tuple(REQUIRED)


@dataclass
class _Header:
    """Header values as parsed, with the line each came from (for messages)."""

    name: str
    version: int = 0
    values: dict[str, tuple[str, int]] = field(default_factory=dict)  # key -> (text, line)
    repeated: dict = field(default_factory=lambda: {k: [] for k in REPEATED_KEYS})
    extra: dict = field(default_factory=dict)  # x-* keys, kept in Tracks.metadata
    space: str = ""
    tick: float | None = None
    actions: tuple[str, ...] = ()
    actions_derived: bool = False
    grid: Grid | None = None
    network: Network | None = None
    walkable: object = None
    obstacles: tuple = ()
    # Sorted keys a * N + b of the network's edges, both directions: a sparse lookup
    # (a dense N x N table would be 37 GiB for 200,000 nodes).
    edge_keys: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    exits: tuple = ()

    def add(self, key: str, value: str, line: int) -> None:
        if key.startswith("x-"):
            self.extra[key] = value
        elif key in REPEATED_KEYS:
            self.repeated[key].append((value, line))
        elif key in SINGLE_KEYS:
            if key in self.values:
                raise LogError(
                    f"{place(self.name, line)}: header key {key!r} given twice "
                    f"(first on line {self.values[key][1]})"
                )
            self.values[key] = (value, line)
        else:
            known = ", ".join(SINGLE_KEYS + REPEATED_KEYS)
            raise LogError(
                f"{place(self.name, line)}: unknown header key {echo(key)}; known: {known} "
                "(or x-anything for your own metadata)"
            )

    def _where(self, key: str) -> str:
        return place(self.name, self.values[key][1])

    def finish(self) -> None:
        """Check and convert the collected values (called at the column line)."""
        if "space" not in self.values:
            raise LogError(
                f"{self.name}: missing header line '# space: ...'; expected one of "
                f"{', '.join(SPACES)}"
            )
        self.space = self.values["space"][0]
        if self.space not in SPACES:
            raise LogError(
                f"{self._where('space')}: space {echo(self.space)} is unknown; "
                f"expected one of {', '.join(SPACES)}"
            )
        if "tick" in self.values:
            (self.tick,) = _numbers(self.values["tick"][0], (1,), "tick", self._where("tick"))
            if not (np.isfinite(self.tick) and self.tick > 0):
                raise LogError(
                    f"{self._where('tick')}: tick: expected a positive number of "
                    f"seconds, got {echo(self.values['tick'][0])}"
                )
        if "actions" in self.values:
            self.actions = tuple(self.values["actions"][0].split())
        if "actions-derived" in self.values:
            flag = self.values["actions-derived"][0].lower()
            if flag not in ("yes", "no", "true", "false"):
                raise LogError(
                    f"{self._where('actions-derived')}: expected yes or no, got {echo(flag)}"
                )
            self.actions_derived = flag in ("yes", "true")
        self._finish_grid()
        self._finish_network()
        self._finish_shapes()

    def _finish_grid(self) -> None:
        keys = [k for k in ("cell", "grid") if k in self.values]
        if not keys:
            if self.space == "grid":
                raise LogError(
                    f"{self.name}: a grid log needs '# cell: SIZE' and "
                    "'# grid: COLUMNS ROWS' header lines"
                )
            cells = [(t, n) for t, n in self.repeated["exit"] if not _is_wkt(t)]
            for key, given in (
                ("origin", self.values.get("origin")),
                ("blocked", self.repeated["blocked"]),
                ("exit", cells),
            ):
                if given:
                    raise LogError(
                        f"{self.name}: header key {key!r} needs a grid ('# cell:' and '# grid:')"
                    )
            return
        if len(keys) == 1:
            other = "grid" if keys[0] == "cell" else "cell"
            raise LogError(
                f"{self._where(keys[0])}: '{keys[0]}' without '{other}'; a grid needs both"
            )
        (size,) = _numbers(self.values["cell"][0], (1,), "cell", self._where("cell"))
        if not (np.isfinite(size) and size > 0):
            raise LogError(f"{self._where('cell')}: cell: expected a positive size in metres")
        shape = _numbers(self.values["grid"][0], (2,), "grid", self._where("grid"), int)
        if min(shape) < 1:
            raise LogError(
                f"{self._where('grid')}: grid: expected COLUMNS ROWS >= 1, "
                f"got {shape[0]} {shape[1]}"
            )
        # The blocked and exit masks are one byte a cell: check before making them.
        limits.check(
            "cells",
            float(shape[0]) * shape[1],
            where=self._where("grid"),
            asked=f"grid: {shape[0]:,} x {shape[1]:,}",
        )
        origin = (0.0, 0.0)
        if "origin" in self.values:
            origin = tuple(
                _numbers(self.values["origin"][0], (2,), "origin", self._where("origin"))
            )
        far = max(abs(origin[0]), abs(origin[1])) + max(shape) * size
        limits.check(
            "extent", far, where=self._where("grid"), what="m from the origin", asked="grid corner"
        )
        blocked = self._cells("blocked", shape)
        exits = self._cells("exit", shape, skip_wkt=True)
        # (col, row) pairs sorted by column, then row.
        exit_cells = tuple((int(c), int(r)) for c, r in zip(*np.nonzero(exits.T), strict=True))
        mask = blocked if blocked.any() else None
        self.grid = Grid(float(size), origin, (shape[0], shape[1]), mask, exit_cells)

    def _cells(self, key: str, shape, *, skip_wkt: bool = False) -> np.ndarray:
        """Mask (rows, columns) of the cells of 'C R' or 'C0 R0 C1 R1' (inclusive
        rectangle) lines (exit areas given as WKT skipped with ``skip_wkt``); filled by
        slices, so a rectangle costs no cell list."""
        if not self.repeated[key]:
            return np.zeros((0, 0), dtype=bool)
        mask = np.zeros((shape[1], shape[0]), dtype=bool)
        for text, line in self.repeated[key]:
            if skip_wkt and _is_wkt(text):
                continue
            where = place(self.name, line)
            v = _numbers(text, (2, 4), key, where, int)
            c0, r0, c1, r1 = v if len(v) == 4 else v + v
            if not (
                0 <= min(c0, c1)
                and max(c0, c1) < shape[0]
                and 0 <= min(r0, r1)
                and max(r0, r1) < shape[1]
            ):
                raise LogError(
                    f"{where}: {key}: cells {echo(text)} are outside the grid; "
                    f"expected col 0-{shape[0] - 1}, row 0-{shape[1] - 1}"
                )
            mask[min(r0, r1) : max(r0, r1) + 1, min(c0, c1) : max(c0, c1) + 1] = True
        return mask

    def _finish_network(self) -> None:
        nodes, edges = self.repeated["node"], self.repeated["edge"]
        if not nodes:
            if self.space == "network":
                raise LogError(
                    f"{self.name}: a network log needs '# node: ID X Y [LEVEL [KIND]]' header lines"
                )
            if edges:
                raise LogError(f"{place(self.name, edges[0][1])}: edge without any nodes")
            return
        ids, coords, levels, kinds = [], [], [], []
        seen: dict[str, int] = {}  # node id -> header line
        for text, line in nodes:
            where = place(self.name, line)
            parts = text.split()
            if len(parts) < 3 or len(parts) > 5:
                raise LogError(f"{where}: node: expected 'ID X Y [LEVEL [KIND]]', got {echo(text)}")
            if parts[0] in seen:
                raise LogError(
                    f"{where}: node {echo(parts[0])} declared twice "
                    f"(first on line {seen[parts[0]]})"
                )
            seen[parts[0]] = line
            x, y = _numbers(" ".join(parts[1:3]), (2,), "node coordinates", where)
            limits.check("extent", max(abs(x), abs(y)), where=where, what="m from the origin")
            level = _numbers(parts[3], (1,), "node level", where, int)[0] if len(parts) > 3 else 0
            ids.append(parts[0])
            coords.append((x, y))
            levels.append(level)
            kinds.append(parts[4] if len(parts) > 4 else "")
        index = {n: i for i, n in enumerate(ids)}
        pairs = []
        for text, line in edges:
            parts = text.split()
            if len(parts) != 2:
                raise LogError(f"{place(self.name, line)}: edge: expected 'A B', got {echo(text)}")
            for node in parts:
                if node not in index:
                    raise LogError(
                        f"{place(self.name, line)}: edge names unknown node "
                        f"{echo(node)}; declare it with '# node:' first"
                    )
            pairs.append((index[parts[0]], index[parts[1]]))
        edges = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        n = np.int64(len(ids))
        self.edge_keys = np.unique(
            np.concatenate([edges[:, 0] * n + edges[:, 1], edges[:, 1] * n + edges[:, 0]])
        )
        self.network = Network(
            tuple(ids),
            np.asarray(coords, dtype=float),
            np.asarray(levels, dtype=np.int64),
            edges,
            tuple(kinds) if any(kinds) else (),
        )

    def _finish_shapes(self) -> None:
        if "walkable" in self.values:
            self.walkable = _wkt(*self.values["walkable"], self.name)
        self.obstacles = tuple(
            _wkt(text, line, self.name) for text, line in self.repeated["obstacle"]
        )
        self.exits = tuple(
            _wkt(text, line, self.name) for text, line in self.repeated["exit"] if _is_wkt(text)
        )

    def geometry(self) -> Geometry | None:
        if (
            self.grid is None
            and self.network is None
            and self.walkable is None
            and not self.obstacles
            and not self.exits
        ):
            return None
        return Geometry(
            walkable=self.walkable,
            obstacles=self.obstacles,
            grid=self.grid,
            network=self.network,
            exits=self.exits,
        )


def _is_wkt(text: str) -> bool:
    """An ``exit`` value that is an area (WKT, in any space), not grid cells."""
    return text.lstrip()[:1].isalpha()


def _wkt(text: str, line: int, name: str):
    import shapely

    try:
        # 1e309 overflows to inf (a RuntimeWarning): refused below, naming the line.
        with np.errstate(over="ignore", invalid="ignore"):
            geometry = shapely.from_wkt(text)
    except Exception as err:  # shapely raises its own GEOSException type
        raise LogError(
            f"{place(name, line)}: expected WKT geometry such as "
            f"'POLYGON ((0 0, 10 0, 10 5, 0 5, 0 0))', got {echo(text)}"
        ) from err
    # WKT takes 1e309 (inf) and nan: no shape computed with them means anything.
    if not np.all(np.isfinite(shapely.get_coordinates(geometry))):
        raise LogError(
            f"{place(name, line)}: expected WKT geometry with finite coordinates, got {echo(text)}"
        )
    return geometry


def _numbers(text, count, what, where, kind=float):
    parts = text.split()
    try:
        values = [kind(p) for p in parts]
    except ValueError:
        values = None
    if (
        values is None
        or len(values) not in count
        or (kind is float and not all(map(math.isfinite, values)))
    ):
        want = " or ".join(str(c) for c in count)
        noun = "integers" if kind is int else "finite numbers"
        raise LogError(f"{where}: {what}: expected {want} {noun}, got {echo(text.strip())}")
    # Python's int has no bound; what is read goes into int64 arrays (a node's level).
    if kind is int and not all(-(2**63) <= v < 2**63 for v in values):
        raise LogError(
            f"{where}: {what}: expected integers within +-2^63, got {echo(text.strip())}"
        )
    return values


def _version(first: str, name: str) -> int:
    if not first.startswith(MAGIC):
        raise LogError(
            f"{place(name, 1)}: expected '{MAGIC} {KNOWN_VERSIONS[-1]}' on the "
            f"first line, got {echo(first.strip())}"
        )
    text = first[len(MAGIC) :].strip()
    if not text.isdigit():
        raise LogError(
            f"{place(name, 1)}: expected a version number after '{MAGIC}', got {echo(text)}"
        )
    version = int(text)
    if version not in KNOWN_VERSIONS:
        newer = "newer than this reader" if version > KNOWN_VERSIONS[-1] else "unknown"
        raise LogError(
            f"{place(name, 1)}: replay-log version {version} is {newer} "
            f"(knows {', '.join(map(str, KNOWN_VERSIONS))})"
        )
    return version


def _parse_header(fh, name: str) -> tuple[_Header, list[str], int]:
    """Read header lines up to and including the column line.

    Returns the header, the column names and the column line's number.
    """
    head = _Header(name)
    head.version = _version(fh.readline(), name)
    for number, raw in enumerate(fh, start=2):
        text = raw.strip()
        if not text or text.startswith("##"):
            continue
        if not text.startswith("#"):
            head.finish()
            return head, [c.strip() for c in text.split(",")], number
        key, colon, value = text[1:].partition(":")
        key = key.strip()
        if not colon:
            raise LogError(
                f"{place(name, number)}: expected '# key: value' (or '## comment'), "
                f"got {echo(text)}"
            )
        head.add(key, value.strip(), number)
    raise LogError(
        f"{name}: the header never ends; expected a column line such as "
        f"'{','.join(REQUIRED['continuous'])}' after the '#' lines"
    )
