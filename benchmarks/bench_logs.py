"""Log readers against the floor of loading the same rows with plain numpy / sqlite3.

For A agents x T ticks (default 1,000 x 1,000 = 1e6 rows) of random-walk positions this
writes, in a temporary folder, the same tracks as

- a native ``replay-log`` (``write_native``), floor: ``np.loadtxt`` of its numeric
  columns (tick, agent, x, y);
- a JuPedSim v2 SQLite file (the schema ``jupedsim.SqliteTrajectoryWriter`` creates),
  floor: ``sqlite3`` ``fetchall`` of frame, id, pos_x, pos_y into a float64 array;
- a jpscore TXT and a PedPy CSV, floor: ``np.loadtxt`` of their four used columns;

then times each reader and its floor side by side in this process (alternately, best
of ``--repeat``), and ``read_log`` (detection, action derivation, teleport check) for the
native and JuPedSim files. Ratios are reader time / floor time.

Run: ``.venv/bin/python benchmarks/bench_logs.py [--agents 1000 --ticks 1000 --repeat 5]``
"""

from __future__ import annotations

import argparse
import sqlite3
import tempfile
import time
from pathlib import Path

import numpy as np

from replay.simlog import jpscore, jupedsim, native, pedpy, read_log
from replay.simlog.native import write_native
from replay.simlog.tracks import Tracks

FPS = 10.0
JUPEDSIM_SCHEMA = (
    "CREATE TABLE trajectory_data (frame INTEGER NOT NULL, id INTEGER NOT NULL,"
    " pos_x REAL NOT NULL, pos_y REAL NOT NULL, ori_x REAL NOT NULL, ori_y REAL NOT NULL)",
    "CREATE TABLE metadata(key TEXT NOT NULL UNIQUE PRIMARY KEY, value TEXT NOT NULL)",
    "CREATE TABLE geometry(hash INTEGER NOT NULL, wkt TEXT NOT NULL)",
    "CREATE TABLE frame_data(frame INTEGER NOT NULL, geometry_hash INTEGER NOT NULL)",
)


def make_tracks(n_agents: int, n_ticks: int, seed: int = 0) -> Tracks:
    """Random walks at ~1.2 m/s, positions rounded to the millimetre like real logs."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0, 0.2, (n_ticks, n_agents)), axis=0)
    step = 0.12 * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    start = rng.uniform(0, 100, (1, n_agents, 2))
    positions = np.round(start + np.cumsum(step, axis=0), 3)
    valid = np.ones((n_ticks, n_agents), dtype=bool)
    actions = rng.integers(0, 2, (n_ticks, n_agents)).astype(np.int16)
    return Tracks.from_dense(
        np.arange(1, n_agents + 1),
        np.arange(n_ticks) / FPS,
        positions,
        valid,
        actions,
        ("walk", "run"),
    )


def _long_rows(tracks: Tracks) -> np.ndarray:
    rows = tracks.rows
    return np.column_stack([rows.tick, tracks.agent_ids[rows.agent], rows.xy])


def write_jupedsim(path: Path, rows: np.ndarray) -> None:
    con = sqlite3.connect(path)
    for statement in JUPEDSIM_SCHEMA:
        con.execute(statement)
    con.executemany("INSERT INTO metadata VALUES(?, ?)", (("version", "2"), ("fps", str(FPS))))
    con.execute(
        "INSERT INTO geometry VALUES(1, 'POLYGON ((-50 -50, 150 -50, 150 150, -50 150, -50 -50))')"
    )
    zeros = np.zeros(len(rows))
    con.executemany(
        "INSERT INTO trajectory_data VALUES(?, ?, ?, ?, ?, ?)",
        zip(
            rows[:, 0].astype(int).tolist(),
            rows[:, 1].astype(int).tolist(),
            rows[:, 2].tolist(),
            rows[:, 3].tolist(),
            zeros.tolist(),
            zeros.tolist(),
            strict=True,
        ),
    )
    con.executemany(
        "INSERT INTO frame_data VALUES(?, 1)", ((int(f),) for f in np.unique(rows[:, 0]))
    )
    con.commit()
    con.close()


def write_jpscore(path: Path, rows: np.ndarray) -> None:
    header = (
        f"description: jpscore (0.8.4)\ncount: 0\nframerate: {FPS:.2f}\n"
        "X,Y,Z: the agents coordinates (in metres)\n\nID\tFR\tX\tY\tZ\tA\tB\tANGLE\tCOLOR"
    )
    extra = np.tile([0.0, 0.18, 0.25, 0.0, 0], (len(rows), 1))
    table = np.column_stack([rows[:, 1], rows[:, 0], rows[:, 2:4], extra])
    np.savetxt(
        path,
        table,
        fmt=["%d", "%d", "%.3f", "%.3f", "%.2f", "%.2f", "%.2f", "%.2f", "%d"],
        delimiter="\t",
        header=header,
        comments="#",
    )


def write_pedpy(path: Path, rows: np.ndarray) -> None:
    table = np.column_stack([rows[:, 1], rows[:, 0], rows[:, 2:4]])
    np.savetxt(
        path,
        table,
        fmt=["%d", "%d", "%.3f", "%.3f"],
        delimiter=",",
        header=f"fps: {FPS:g}\nid,frame,x,y",
        comments="",
    )
    text = path.read_text().replace("fps:", "# fps:", 1)
    path.write_text(text)


def _header_lines(path: Path) -> int:
    with open(path) as f:
        for number, line in enumerate(f):
            if not line.startswith("#"):
                return number + 1  # the column line too
    raise ValueError(path)


def floor_loadtxt(path: Path, *, usecols, delimiter=None, skip=0) -> np.ndarray:
    return np.loadtxt(
        path, usecols=usecols, delimiter=delimiter, skiprows=skip, comments="#", dtype=np.float64
    )


def floor_sqlite(path: Path) -> np.ndarray:
    con = sqlite3.connect(path)
    try:
        rows = con.execute("SELECT frame, id, pos_x, pos_y FROM trajectory_data").fetchall()
        return np.array(rows, dtype=np.float64)
    finally:
        con.close()


def best_of_pair(repeat: int, floor, reader) -> tuple[float, float]:
    """Best times of ``floor`` and ``reader``, run alternately so that load from other
    processes on a shared machine hits both alike."""
    times = ([], [])
    for _ in range(repeat):
        for fn, out in zip((floor, reader), times, strict=True):
            start = time.perf_counter()
            fn()
            out.append(time.perf_counter() - start)
    return min(times[0]), min(times[1])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--ticks", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    tracks = make_tracks(args.agents, args.ticks)
    rows = _long_rows(tracks)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        files = {
            "native": folder / "run.rlog",
            "jupedsim": folder / "run.sqlite",
            "jpscore": folder / "run.txt",
            "pedpy": folder / "run.csv",
        }
        write_native(files["native"], tracks)
        write_jupedsim(files["jupedsim"], rows)
        write_jpscore(files["jpscore"], rows)
        write_pedpy(files["pedpy"], rows)
        cases = [
            (
                "native",
                lambda: native.read(files["native"]),
                lambda: floor_loadtxt(
                    files["native"],
                    usecols=(0, 1, 2, 3),
                    delimiter=",",
                    skip=_header_lines(files["native"]),
                ),
                "np.loadtxt",
            ),
            (
                "jupedsim",
                lambda: jupedsim.read(files["jupedsim"]),
                lambda: floor_sqlite(files["jupedsim"]),
                "sqlite3 fetchall",
            ),
            (
                "jpscore",
                lambda: jpscore.read(files["jpscore"]),
                lambda: floor_loadtxt(files["jpscore"], usecols=(0, 1, 2, 3)),
                "np.loadtxt",
            ),
            (
                "pedpy",
                lambda: pedpy.read(files["pedpy"]),
                lambda: floor_loadtxt(files["pedpy"], usecols=(0, 1, 2, 3), delimiter=",", skip=2),
                "np.loadtxt",
            ),
            (
                "read_log native",
                lambda: read_log(files["native"]),
                lambda: floor_loadtxt(
                    files["native"],
                    usecols=(0, 1, 2, 3),
                    delimiter=",",
                    skip=_header_lines(files["native"]),
                ),
                "np.loadtxt",
            ),
            (
                "read_log jupedsim",
                lambda: read_log(files["jupedsim"]),
                lambda: floor_sqlite(files["jupedsim"]),
                "sqlite3 fetchall",
            ),
        ]
        n = len(rows)
        print(f"{args.agents} agents x {args.ticks} ticks = {n:,} rows, best of {args.repeat}")
        print(
            f"{'reader':<18} {'MB':>6} {'floor':<16} {'floor s':>8} {'reader s':>9} "
            f"{'Mrows/s':>8} {'MB/s':>6} {'ratio':>6}"
        )
        for name, run_reader, run_floor, floor_name in cases:
            size = files[name.split()[-1]].stat().st_size / 1e6
            floor_s, reader_s = best_of_pair(args.repeat, run_floor, run_reader)
            print(
                f"{name:<18} {size:6.1f} {floor_name:<16} {floor_s:8.3f} {reader_s:9.3f} "
                f"{n / reader_s / 1e6:8.2f} {size / reader_s:6.1f} "
                f"{reader_s / floor_s:6.2f}"
            )


if __name__ == "__main__":
    main()
