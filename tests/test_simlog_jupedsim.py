"""JuPedSim SQLite reader, against trajectories written by jupedsim itself.

jupedsim (1.4) writes schema version 2. Version 1 (one ``geometry(wkt)`` row, no
``frame_data``) and version 3 (no ``ori_x``/``ori_y``) files are derived here from a real
run following the documented schema.
"""

import hashlib
import shutil
import sqlite3

import numpy as np
import pytest
import shapely
from capped import refused, run_capped
from jupedsim_runs import run_scenario

from replay.errors import LogError
from replay.simlog import jupedsim as reader


@pytest.fixture(scope="session")
def jupedsim_sims(tmp_path_factory):
    folder = tmp_path_factory.mktemp("jupedsim")
    return {name: run_scenario(name, folder) for name in ("room", "bottleneck")}


def _rows(path, columns="frame, id, pos_x, pos_y"):
    with sqlite3.connect(path) as con:
        return np.array(con.execute(f"SELECT {columns} FROM trajectory_data").fetchall())


def _copy(run, tmp_path, name="copy.sqlite"):
    out = tmp_path / name
    shutil.copy(run.path, out)
    return out


def _edit(path, *sql):
    con = sqlite3.connect(path)
    for statement in sql:
        con.execute(statement)
    con.commit()
    con.close()


@pytest.mark.parametrize("scenario", ["room", "bottleneck"])
def test_reads_a_real_run(jupedsim_sims, scenario):
    run = jupedsim_sims[scenario]
    head = run.path.read_bytes()[:65536]
    assert reader.sniff(run.path, head)
    tracks = reader.read(run.path)
    rows = _rows(run.path)
    assert tracks.format == "jupedsim" and tracks.metadata["schema_version"] == 2
    assert tracks.n_agents == run.agents
    assert tracks.n_ticks == run.frames_written
    np.testing.assert_allclose(tracks.times, np.unique(rows[:, 0]) / run.fps)
    assert tracks.dense().valid.sum() == len(rows)
    t = np.searchsorted(tracks.metadata["ticks"], rows[:, 0].astype(int))
    a = np.searchsorted(tracks.agent_ids, rows[:, 1].astype(int))
    np.testing.assert_array_equal(tracks.dense().positions[t, a], rows[:, 2:4])
    assert tracks.vocabulary == () and (tracks.dense().actions == -1).all()
    assert tracks.geometry.walkable.equals(run.walkable)
    inside = shapely.contains_xy(
        tracks.geometry.walkable.buffer(1e-6), tracks.dense().positions[tracks.dense().valid]
    )
    assert inside.all()


def test_writer_kept_every_frame(jupedsim_sims):
    # 0.01 s steps, every 10th written: frames 0, 1, ... one per 0.1 s of simulated time.
    run = jupedsim_sims["bottleneck"]
    frames = np.unique(_rows(run.path)[:, 0])
    np.testing.assert_array_equal(frames, np.arange(frames.size))
    assert frames.size == 61  # 6 s simulated, frame 0 included


def test_agents_leave_through_the_exit(jupedsim_sims):
    tracks = reader.read(jupedsim_sims["room"].path)
    gone = ~tracks.dense().valid[-1]
    assert tracks.dense().valid[0].all() and gone.any()
    # The last position of an agent that left is at the exit side of the room.
    last = np.where(tracks.dense().valid, np.arange(tracks.n_ticks)[:, None], -1).max(axis=0)
    xy = tracks.dense().positions[last[gone], np.flatnonzero(gone)]
    assert (xy[:, 0] > 6.5).all()


def test_bottleneck_agents_queue(jupedsim_sims):
    # After 6 s only a few of the 40 agents are through the 0.8 m door; the rest stand in
    # front of it, barely moving over the last second (desired speed is 1.2 m/s).
    tracks = reader.read(jupedsim_sims["bottleneck"].path)
    x = tracks.dense().positions[-1, :, 0]
    waiting = tracks.dense().valid[-1] & (x < 6.0) & tracks.dense().valid[-11]
    through = (~tracks.dense().valid[-1]) | (x > 6.4)
    assert waiting.sum() >= 30 and 1 <= through.sum() <= 10
    moved = np.linalg.norm(tracks.dense().positions[-1] - tracks.dense().positions[-11], axis=-1)
    speed = moved / (tracks.times[-1] - tracks.times[-11])
    assert np.median(speed[waiting]) < 0.5


def test_version_1_file_read_without_modifying_it(jupedsim_sims, tmp_path):
    path = _copy(jupedsim_sims["room"], tmp_path)
    wkt = jupedsim_sims["room"].walkable.wkt
    _edit(
        path,
        "DROP TABLE geometry",
        "DROP TABLE frame_data",
        "CREATE TABLE geometry(wkt TEXT NOT NULL)",
        f"INSERT INTO geometry VALUES('{wkt}')",
        "UPDATE metadata SET value = '1' WHERE key = 'version'",
    )
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    tracks = reader.read(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    expected = reader.read(jupedsim_sims["room"].path)
    assert tracks.metadata["schema_version"] == 1
    np.testing.assert_array_equal(tracks.dense().positions, expected.dense().positions)
    assert tracks.geometry.walkable.equals(jupedsim_sims["room"].walkable)


def test_version_3_file_without_orientation(jupedsim_sims, tmp_path):
    path = _copy(jupedsim_sims["bottleneck"], tmp_path)
    _edit(
        path,
        "ALTER TABLE trajectory_data DROP COLUMN ori_x",
        "ALTER TABLE trajectory_data DROP COLUMN ori_y",
        "UPDATE metadata SET value = '3' WHERE key = 'version'",
    )
    tracks = reader.read(path)
    expected = reader.read(jupedsim_sims["bottleneck"].path)
    assert tracks.metadata["schema_version"] == 3
    np.testing.assert_array_equal(tracks.dense().positions, expected.dense().positions)
    np.testing.assert_array_equal(tracks.dense().valid, expected.dense().valid)


def _write_like_the_schema_3_writer(path, *, fps=2.5, every_nth_frame=4, agents=3, frames=12):
    """A file laid out as JuPedSim's main-branch SqliteTrajectoryWriter (DATABASE_VERSION
    3) writes it: the same tables, indexes and inserts, including its frame number
    ``iteration / every_nth_frame`` -- a float that the INTEGER column stores as an
    integer -- and the version and fps stored in a TEXT column."""
    wkt = "POLYGON ((0 0, 10 0, 10 5, 0 5, 0 0))"
    con = sqlite3.connect(path)
    con.executescript(
        """
        CREATE TABLE trajectory_data (frame INTEGER NOT NULL, id INTEGER NOT NULL,
            pos_x REAL NOT NULL, pos_y REAL NOT NULL);
        CREATE TABLE metadata(key TEXT NOT NULL UNIQUE PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE geometry(hash INTEGER NOT NULL, wkt TEXT NOT NULL);
        CREATE UNIQUE INDEX geometry_hash on geometry( hash);
        CREATE TABLE frame_data(frame INTEGER NOT NULL, geometry_hash INTEGER NOT NULL);
        CREATE INDEX frame_id_idx ON trajectory_data(frame, id);
        """
    )
    con.executemany("INSERT INTO metadata VALUES(?, ?)", (("version", 3), ("fps", fps)))
    con.execute("INSERT INTO geometry VALUES(?, ?)", (hash(wkt), wkt))
    for iteration in range(0, frames * every_nth_frame, every_nth_frame):
        frame = iteration / every_nth_frame
        con.executemany(
            "INSERT INTO trajectory_data VALUES(?, ?, ?, ?)",
            [(frame, k, 1.0 + 0.5 * frame, 1.0 + k) for k in range(1, agents + 1)],
        )
        con.execute("INSERT INTO frame_data VALUES(?, ?)", (frame, hash(wkt)))
    con.commit()
    con.close()
    return path


def test_schema_3_as_the_main_branch_writes_it(tmp_path):
    path = _write_like_the_schema_3_writer(tmp_path / "v3.sqlite")
    with sqlite3.connect(path) as con:  # the layout really is the writer's
        assert con.execute("SELECT typeof(frame) FROM trajectory_data LIMIT 1").fetchone() == (
            "integer",
        )
        columns = [r[1] for r in con.execute("PRAGMA table_info(trajectory_data)")]
    assert columns == ["frame", "id", "pos_x", "pos_y"]
    assert reader.sniff(path, path.read_bytes()[:4096])
    tracks = reader.read(path)
    assert tracks.metadata == {**tracks.metadata, "schema_version": 3, "fps": 2.5}
    np.testing.assert_allclose(tracks.times, np.arange(12) / 2.5)
    assert tracks.agent_ids.tolist() == [1, 2, 3] and tracks.dense().valid.all()
    np.testing.assert_allclose(tracks.dense().positions[:, 0, 0], 1.0 + 0.5 * np.arange(12))
    assert tracks.geometry.walkable.equals(shapely.box(0, 0, 10, 5))


def test_several_geometries_are_united(jupedsim_sims, tmp_path):
    path = _copy(jupedsim_sims["room"], tmp_path)
    _edit(path, "INSERT INTO geometry VALUES(1, 'POLYGON ((8 2, 10 2, 10 4, 8 4, 8 2))')")
    walkable = reader.read(path).geometry.walkable
    assert walkable.area == pytest.approx(48 + 4)


@pytest.mark.parametrize(
    ("sql", "message"),
    [
        (
            "UPDATE metadata SET value = '9' WHERE key = 'version'",
            r"^copy\.sqlite: schema version 9 is newer than this reader \(1-3\)$",
        ),
        (
            "UPDATE metadata SET value = '0' WHERE key = 'version'",
            r"schema version 0 is unknown; this reader knows 1-3",
        ),
        (
            "UPDATE metadata SET value = 'two' WHERE key = 'version'",
            r"metadata version 'two' is not an integer",
        ),
        ("DELETE FROM metadata WHERE key = 'version'", r"metadata has no 'version'"),
        ("DELETE FROM metadata WHERE key = 'fps'", r"metadata has no 'fps'"),
        (
            "UPDATE metadata SET value = '-10' WHERE key = 'fps'",
            r"metadata fps is '-10'; expected a positive number",
        ),
        (
            "UPDATE trajectory_data SET pos_x = 'abc' WHERE rowid = 17",
            r"^copy\.sqlite: trajectory_data row 17: expected a number in pos_x, got 'abc'$",
        ),
        (
            "UPDATE trajectory_data SET frame = 2.5 WHERE rowid = 5",
            r"^copy\.sqlite:5: expected an integer tick, got 2\.5$",
        ),
        (
            "INSERT INTO trajectory_data SELECT * FROM trajectory_data WHERE rowid = 3",
            r"^copy\.sqlite:\d+: agent \d+ appears twice at tick 0 \(also at line 3\)",
        ),
        ("UPDATE geometry SET wkt = 'POLYGON ((0 0, 1'", r"geometry row 1: expected WKT"),
        ("DELETE FROM trajectory_data", r"trajectory_data is empty"),
        ("DROP TABLE metadata", r"no table 'metadata'; expected a JuPedSim trajectory file"),
    ],
)
def test_bad_files(jupedsim_sims, tmp_path, sql, message):
    path = _copy(jupedsim_sims["room"], tmp_path)
    _edit(path, sql)
    with pytest.raises(LogError, match=message):
        reader.read(path)


def test_missing_column(jupedsim_sims, tmp_path):
    path = _copy(jupedsim_sims["room"], tmp_path)
    _edit(path, "ALTER TABLE trajectory_data RENAME COLUMN pos_y TO y")
    with pytest.raises(
        LogError,
        match=r"trajectory_data has no column pos_y; expected frame, "
        r"id, pos_x, pos_y \(found frame, id, pos_x, y, ori_x, ori_y\)",
    ):
        reader.read(path)


def test_truncated_file(jupedsim_sims, tmp_path):
    path = tmp_path / "cut.sqlite"
    data = jupedsim_sims["bottleneck"].path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogError, match=r"^cut\.sqlite: damaged SQLite file \(.*malformed"):
        reader.read(path)


def test_sniff_rejects_other_files(tmp_path, jupedsim_sims):
    other = tmp_path / "other.sqlite"
    _edit(other, "CREATE TABLE t(a)")
    assert not reader.sniff(other, other.read_bytes()[:100])
    text = tmp_path / "a.txt"
    text.write_text("#framerate: 16\n1 0 0 0 0\n")
    assert not reader.sniff(text, text.read_bytes())


def test_unknown_option(jupedsim_sims):
    with pytest.raises(LogError, match="the jupedsim reader takes no options, got fps"):
        reader.read(jupedsim_sims["room"].path, fps=25)


def test_read_log_detects_a_real_run_and_derives_actions(jupedsim_sims):
    from replay.simlog import detect_format, read_log

    run = jupedsim_sims["bottleneck"]
    assert detect_format(run.path) == "jupedsim"
    tracks = read_log(run.path)
    assert tracks.actions_derived and set(tracks.vocabulary) == {"idle", "walk", "run"}
    assert (tracks.dense().actions[tracks.dense().valid] >= 0).all()
    # Nobody jupedsim_sims in a jammed corridor (desired speed 1.2 m/s).
    assert not (tracks.dense().actions == tracks.vocabulary.index("run")).any()


# ------------------------------------------------------ sizes past the limits
LAST = "(SELECT max(rowid) FROM trajectory_data)"


def test_frame_numbers_a_float_cannot_hold_are_refused(jupedsim_sims, tmp_path):
    path = _copy(jupedsim_sims["room"], tmp_path)
    _edit(path, f"UPDATE trajectory_data SET frame = {2**62} WHERE rowid = {LAST}")
    with pytest.raises(LogError, match=r"copy\.sqlite:\d+: expected an integer tick below 2\*\*53"):
        reader.read(path)


def test_far_frames_and_slow_rates_read_but_are_refused_for_animation(jupedsim_sims, tmp_path):
    # One row at frame 10^9, or fps = 1e-9: a log that lasts years. Reading it is cheap;
    # animating it would allocate frames x agents arrays.
    far, slow = (
        _copy(jupedsim_sims["room"], tmp_path, "far.sqlite"),
        _copy(jupedsim_sims["room"], tmp_path, "slow.sqlite"),
    )
    _edit(far, f"UPDATE trajectory_data SET frame = 1000000000 WHERE rowid = {LAST}")
    _edit(slow, "UPDATE metadata SET value = '1e-9' WHERE key = 'fps'")
    info_far, info_slow, metrics_far, metrics_slow = run_capped(
        ["log", "info", far, "--json"],
        ["log", "info", slow, "--json"],
        ["metrics", far],
        ["metrics", slow],
    )
    assert info_far["code"] == 0 and info_slow["code"] == 0
    assert refused(metrics_far, r"LimitError: far\.sqlite: [\d,]+ frames \([\d,]+ s at 30 fps\)")
    assert refused(metrics_slow, r"LimitError: slow\.sqlite: [\d,]+ frames \(.* s at 30 fps\)")
