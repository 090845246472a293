"""JuPedSim SQLite trajectories (schema versions 1-3).

Tables read (JuPedSim's ``SqliteTrajectoryWriter``):

- ``metadata(key, value)``: ``version`` (schema) and ``fps`` (frames per second of the
  *written* frames, already divided by ``every_nth_frame``);
- ``trajectory_data(frame, id, pos_x, pos_y[, ori_x, ori_y])``: metres; frame ``k`` is at
  ``k / fps`` seconds. The orientation columns (v1, v2; dropped in v3) are not read:
  ``replay`` derives heading from the motion itself;
- ``geometry``: the walkable area as WKT; v1 has one ``geometry(wkt)`` row, v2+ has
  ``geometry(hash, wkt)`` with one row per geometry used. All rows are united into
  ``Geometry.walkable`` (the geometry a run can switch between, frame by frame through
  ``frame_data(frame, geometry_hash)``, is not replayed per frame).

The file is opened read-only: unlike ``jupedsim.Recording``, which upgrades a v1 file in
place, this reader never modifies it. JuPedSim logs carry no actions.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from replay.errors import LogError, echo, place
from replay.simlog.rows import tracks_from_rows
from replay.simlog.tracks import Geometry, Tracks

NAME = "jupedsim"
KNOWN_VERSIONS = (1, 2, 3)
_SQLITE_MAGIC = b"SQLite format 3\x00"
_COLUMNS = ("frame", "id", "pos_x", "pos_y")


def _connect(path: Path) -> sqlite3.Connection:
    # mode=ro: never create, lock for writing or migrate the user's file.
    return sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True)


def _tables(con: sqlite3.Connection) -> set[str]:
    rows = con.execute("SELECT name FROM sqlite_master WHERE type = 'table'").fetchall()
    return {r[0] for r in rows}


def sniff(path: Path, head: bytes) -> bool:
    """True for an SQLite file with JuPedSim's ``trajectory_data`` and ``metadata`` tables."""
    if not head.startswith(_SQLITE_MAGIC):
        return False
    try:
        con = _connect(path)
        try:
            return {"trajectory_data", "metadata"} <= _tables(con)
        finally:
            con.close()
    except sqlite3.Error:
        return False


def _metadata(con, name: str) -> tuple[int, float]:
    meta = dict(con.execute("SELECT key, value FROM metadata").fetchall())
    if "version" not in meta:
        raise LogError(
            f"{name}: metadata has no 'version'; expected a JuPedSim schema "
            f"version ({KNOWN_VERSIONS[0]}-{KNOWN_VERSIONS[-1]})"
        )
    try:
        version = int(str(meta["version"]).strip())
    except ValueError:
        raise LogError(
            f"{name}: metadata version {echo(meta['version'])} is not an integer"
        ) from None
    if version > KNOWN_VERSIONS[-1]:
        raise LogError(
            f"{name}: schema version {version} is newer than this reader "
            f"({KNOWN_VERSIONS[0]}-{KNOWN_VERSIONS[-1]})"
        )
    if version not in KNOWN_VERSIONS:
        raise LogError(
            f"{name}: schema version {version} is unknown; this reader knows "
            f"{KNOWN_VERSIONS[0]}-{KNOWN_VERSIONS[-1]}"
        )
    if "fps" not in meta:
        raise LogError(f"{name}: metadata has no 'fps'; expected the frames per second")
    try:
        fps = float(meta["fps"])
    except (TypeError, ValueError):
        fps = float("nan")
    if not np.isfinite(fps) or fps <= 0:
        raise LogError(f"{name}: metadata fps is {echo(meta['fps'])}; expected a positive number")
    return version, fps


def _check_columns(con, name: str) -> None:
    have = [r[1] for r in con.execute("PRAGMA table_info(trajectory_data)").fetchall()]
    missing = [c for c in _COLUMNS if c not in have]
    if missing:
        raise LogError(
            f"{name}: trajectory_data has no column {', '.join(missing)}; expected "
            f"{', '.join(_COLUMNS)} (found {', '.join(have)})"
        )


def _bad_value(con, name: str) -> LogError:
    """Find the first row holding a non-number (only called once a conversion failed)."""
    for col in _COLUMNS:
        row = con.execute(
            f"SELECT rowid, {col} FROM trajectory_data "
            f"WHERE typeof({col}) NOT IN ('integer', 'real') LIMIT 1"
        ).fetchone()
        if row is not None:
            return LogError(
                f"{name}: trajectory_data row {row[0]}: expected a number in {col}, "
                f"got {echo(row[1])}"
            )
    return LogError(f"{name}: trajectory_data holds values that are not numbers")


def _trajectory(con, name: str) -> np.ndarray:
    cur = con.execute("SELECT rowid, frame, id, pos_x, pos_y FROM trajectory_data")
    try:
        # Straight from the cursor into the array: no list of a million tuples on the way.
        data = np.fromiter(cur, dtype=np.dtype((np.float64, 5)))
    except (TypeError, ValueError):
        raise _bad_value(con, name) from None
    if data.size == 0:
        raise LogError(f"{name}: trajectory_data is empty; expected at least one row")
    return data


def _walkable(con, name: str, tables: set[str]):
    if "geometry" not in tables:
        return None
    shapes = []
    for i, (wkt,) in enumerate(con.execute("SELECT wkt FROM geometry").fetchall(), 1):
        try:
            shapes.append(shapely.from_wkt(wkt))
        except (shapely.errors.GEOSException, TypeError) as err:
            raise LogError(
                f"{name}: geometry row {i}: expected WKT of the walkable area, "
                f"got {echo(str(wkt))} ({err})"
            ) from None
    return shapely.union_all(shapes) if shapes else None


def read(path: Path, **options: Any) -> Tracks:
    """Read a JuPedSim SQLite trajectory file.

    Parameters
    ----------
    path : pathlib.Path
    **options
        None are taken; an unknown option is an error.

    Returns
    -------
    Tracks
        Actions all -1 with an empty vocabulary (JuPedSim records none); times are
        ``frame / fps``; ``metadata`` holds ``schema_version`` and ``fps``.
    """
    if options:
        raise LogError(
            f"{place(path)}: the jupedsim reader takes no options, got {', '.join(sorted(options))}"
        )
    name = place(path)
    try:
        con = _connect(path)
    except sqlite3.Error as err:
        raise LogError(f"{name}: cannot open as SQLite ({err})") from None
    try:
        tables = _tables(con)
        for table in ("metadata", "trajectory_data"):
            if table not in tables:
                raise LogError(
                    f"{name}: no table '{table}'; expected a JuPedSim trajectory "
                    f"file (found {', '.join(sorted(tables)) or 'no tables'})"
                )
        version, fps = _metadata(con, name)
        _check_columns(con, name)
        data = _trajectory(con, name)
        walkable = _walkable(con, name, tables)
    except sqlite3.Error as err:
        raise LogError(f"{name}: damaged SQLite file ({err})") from None
    finally:
        con.close()
    tracks = tracks_from_rows(
        data[:, 1],
        data[:, 2],
        data[:, 3:5],
        tick_seconds=1.0 / fps,
        geometry=Geometry(walkable=walkable),
        source=str(path),
        format=NAME,
        rows=data[:, 0].astype(np.int64),
    )
    tracks.metadata.update(schema_version=version, fps=fps)
    return tracks
