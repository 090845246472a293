"""Writing a native ``replay-log`` from :class:`Tracks`: header and rows, atomically.

Numbers are written in Python's shortest round-trip form (``repr``), so reading the file
back gives equal arrays.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import LogError
from replay.files import atomic_output
from replay.simlog.native.header import _WORD, CHUNK_LINES, KNOWN_VERSIONS, MAGIC
from replay.simlog.tracks import Geometry, Grid, Tracks


def _check_word(word: str, what: str) -> str:
    if not word or any(ch in word for ch in ",#\r\n\t ") or len(word) >= _WORD:
        raise LogError(
            f"cannot write {what} {word!r} in a replay-log: expected one word "
            f"without spaces, commas or '#', under {_WORD} characters"
        )
    return word


def _tick_numbers(tracks: Tracks) -> tuple[np.ndarray, float | None]:
    """Integer ticks and the tick duration that reproduce ``times`` exactly, if any."""
    ticks = np.asarray(tracks.metadata.get("ticks", np.arange(tracks.n_ticks)))
    times = tracks.times
    if ticks.shape == times.shape and ticks.dtype.kind in "iu" and np.any(ticks != 0):
        k = int(np.argmax(ticks != 0))
        step = float(times[k] / ticks[k])
        if step > 0 and np.array_equal(ticks * step, times):
            return ticks, step
    return np.arange(tracks.n_ticks), None


def _grid_cells(tracks: Tracks, grid: Grid):
    """(cols, rows) of every valid position if all sit on cell centres, else None."""
    pos = tracks.rows.xy
    cells = np.floor((pos - np.asarray(grid.origin)) / grid.cell_size).astype(np.int64)
    inside = ((cells >= 0) & (cells < np.asarray(grid.shape))).all()
    if inside and np.array_equal(grid.cell_centres(cells[:, 0], cells[:, 1]), pos):
        return cells
    return None


def _space(tracks: Tracks) -> tuple[str, Any]:
    geometry = tracks.geometry or Geometry()
    place_ = tracks.metadata.get("network_place")
    if (
        geometry.network is not None
        and isinstance(place_, dict)
        and np.shape(place_.get("node", ())) == (tracks.n_rows,)
    ):
        return "network", place_
    if geometry.grid is not None:
        cells = _grid_cells(tracks, geometry.grid)
        if cells is not None:
            return "grid", cells
    return "continuous", None


def _geometry_lines(geometry: Geometry | None) -> list[str]:
    import shapely

    if geometry is None:
        return []
    out = []
    if (grid := geometry.grid) is not None:
        out += [
            f"# cell: {grid.cell_size!r}\n",
            f"# origin: {float(grid.origin[0])!r} {float(grid.origin[1])!r}\n",
            f"# grid: {grid.shape[0]} {grid.shape[1]}\n",
        ]
        if grid.blocked is not None and grid.blocked.any():
            # One line per horizontal run of walls keeps a drawn building short.
            padded = np.pad(np.asarray(grid.blocked, dtype=np.int8), ((0, 0), (1, 1)))
            r_on, c_on = np.nonzero(np.diff(padded, axis=1) == 1)
            _, c_off = np.nonzero(np.diff(padded, axis=1) == -1)
            out += [
                f"# blocked: {c0} {r} {c1 - 1} {r}\n"
                for r, c0, c1 in zip(r_on.tolist(), c_on.tolist(), c_off.tolist(), strict=True)
            ]
        out += [f"# exit: {c} {r}\n" for c, r in grid.exits]
    if (net := geometry.network) is not None:
        kinds = net.kinds or ("",) * len(net.node_ids)
        for nid, (x, y), level, kind in zip(
            net.node_ids, net.coordinates.tolist(), net.levels.tolist(), kinds, strict=True
        ):
            tail = f" {_check_word(kind, 'node kind')}" if kind else ""
            out.append(f"# node: {_check_word(nid, 'node id')} {x!r} {y!r} {level}{tail}\n")
        out += [
            f"# edge: {net.node_ids[a]} {net.node_ids[b]}\n"
            for a, b in np.asarray(net.edges).tolist()
        ]
    if geometry.walkable is not None:
        out.append(f"# walkable: {shapely.to_wkt(geometry.walkable, rounding_precision=-1)}\n")
    out += [f"# obstacle: {shapely.to_wkt(g, rounding_precision=-1)}\n" for g in geometry.obstacles]
    out += [f"# exit: {shapely.to_wkt(g, rounding_precision=-1)}\n" for g in geometry.exits]
    return out


def _header_lines(tracks: Tracks, space: str, step: float | None) -> list[str]:
    out = [
        f"{MAGIC} {KNOWN_VERSIONS[-1]}\n",
        f"## written by replay from {Path(tracks.source).name or 'memory'} "
        f"({tracks.format or 'unknown'} format)\n",
        f"# space: {space}\n",
    ]
    if step is not None:
        out.append(f"# tick: {step!r}\n")
    if tracks.vocabulary:
        words = [_check_word(w, "action") for w in tracks.vocabulary]
        out.append(f"# actions: {' '.join(words)}\n")
        if tracks.actions_derived:
            out.append("# actions-derived: yes\n")
    out += _geometry_lines(tracks.geometry)
    for key, value in dict(tracks.metadata.get("header", {})).items():
        if key.startswith("x-") and "\n" not in str(value):
            out.append(f"# {key}: {value}\n")
    return out


def _columns(tracks: Tracks, rows: slice, ticks, step) -> dict[str, list]:
    """Text of the tick, agent (and time) columns of the ``rows``."""
    ti, ai = tracks.rows.tick[rows], tracks.rows.agent[rows]
    cols = {"tick": ticks[ti].tolist(), "agent": tracks.agent_ids[ai].tolist()}
    if step is None:
        cols["time"] = list(map(repr, tracks.times[ti].tolist()))
    return cols


def _row_blocks(tracks: Tracks, space: str, located, ticks, step, *, chunk=CHUNK_LINES):
    """Yield lists of row lines, the column line first."""
    names = None
    words = np.asarray(tracks.vocabulary + ("",), dtype=object)
    table = tracks.rows  # tick-major, as the reader expects
    for start in range(0, max(tracks.n_rows, 1), chunk):
        part = slice(start, start + chunk)
        cols = _columns(tracks, part, ticks, step)
        if space == "grid":
            cols["col"] = located[part, 0].tolist()
            cols["row"] = located[part, 1].tolist()
        elif space == "network":
            network = tracks.geometry.network if tracks.geometry else None
            assert network is not None  # _space said "network"
            ids = np.asarray(network.node_ids + ("",), dtype=object)
            to = located["to"][part]
            frac = located["fraction"][part]
            cols["node"] = ids[located["node"][part]].tolist()
            cols["to"] = ids[to].tolist()
            cols["fraction"] = [
                "" if t < 0 else repr(f) for t, f in zip(to.tolist(), frac.tolist(), strict=True)
            ]
        else:
            cols["x"] = list(map(repr, table.xy[part, 0].tolist()))
            cols["y"] = list(map(repr, table.xy[part, 1].tolist()))
        if table.level is not None and space != "network":
            cols["level"] = table.level[part].tolist()
        if tracks.vocabulary:
            cols["action"] = words[table.action[part]].tolist()
        if names is None:
            names = list(cols)
            yield [",".join(names) + "\n"]
        yield [",".join(map(str, row)) + "\n" for row in zip(*cols.values(), strict=True)]


def write_native(path: str | os.PathLike[str], tracks: Tracks, *, overwrite: bool = True) -> Path:
    """Write ``tracks`` as a native log (atomically: :func:`replay.files.atomic_output`).

    Grid tracks whose positions are all cell centres are written in grid space, network
    tracks read from a native log in network space, anything else in continuous space;
    geometry, actions (and whether they were derived), levels and ``x-`` header keys are
    kept. Numbers are written in Python's shortest round-trip form, so reading the file
    back gives equal arrays.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    tracks : Tracks
    overwrite : bool, keyword-only
        Replace a regular file under ``path``; False: never replace anything.

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    if tracks.vocabulary and (tracks.rows.action < 0).any():
        raise LogError(f"cannot write {path.name}: some rows have no action")
    space, located = _space(tracks)
    ticks, step = _tick_numbers(tracks)
    head = _header_lines(tracks, space, step)
    with (
        atomic_output(path, overwrite=overwrite) as tmp,
        open(tmp, "w", encoding="utf-8", newline="\n") as fh,
    ):
        fh.writelines(head)
        for block in _row_blocks(tracks, space, located, ticks, step):
            fh.writelines(block)
    return path
