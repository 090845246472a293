"""The native replay-log format: examples, bad input, round trips, streaming, detection."""

from __future__ import annotations

import tracemalloc
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
from capped import refused, run_capped
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import LimitError, LogError
from replay.simlog import (
    DERIVED_VOCABULARY,
    Geometry,
    LogWarning,
    Tracks,
    detect_format,
    native,
    read_log,
    write_native,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenes" / "examples"
DATA = ROOT / "tests" / "data" / "logs"


def _read_quiet(path, **kw) -> Tracks:
    """Read, failing on any warning but the network example's one about its two levels."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        warnings.filterwarnings("ignore", r".*: agents on 2 levels", LogWarning)
        return read_log(path, **kw)


def assert_same_tracks(a: Tracks, b: Tracks) -> None:
    np.testing.assert_array_equal(a.agent_ids, b.agent_ids)
    np.testing.assert_array_equal(a.times, b.times)
    ra, rb = a.rows, b.rows
    np.testing.assert_array_equal(ra.tick, rb.tick)
    np.testing.assert_array_equal(ra.agent, rb.agent)
    np.testing.assert_array_equal(ra.xy, rb.xy)
    words_a = np.asarray(a.vocabulary + ("",), dtype=object)[ra.action]
    words_b = np.asarray(b.vocabulary + ("",), dtype=object)[rb.action]
    np.testing.assert_array_equal(words_a, words_b)
    assert a.actions_derived == b.actions_derived
    if ra.level is None:
        assert rb.level is None
    else:
        np.testing.assert_array_equal(ra.level, rb.level)


# ---------------------------------------------------------------- the shipped examples


def test_grid_example_places_agents_at_cell_centres():
    tracks = _read_quiet(EXAMPLES / "grid.rlog")
    grid = tracks.geometry.grid
    assert tracks.format == "native" and tracks.metadata["space"] == "grid"
    assert grid.shape == (16, 10) and grid.cell_size == 0.4
    assert grid.blocked.shape == (10, 16) and grid.blocked[0].all() and grid.blocked[9].all()
    assert (15, 7) in grid.exits and (15, 8) in grid.exits
    pos = tracks.dense().positions[tracks.dense().valid]
    frac = (pos - np.asarray(grid.origin)) / grid.cell_size % 1.0
    np.testing.assert_allclose(frac, 0.5, atol=1e-9)
    cells = np.floor(pos / grid.cell_size).astype(int)
    assert not grid.blocked[cells[:, 1], cells[:, 0]].any(), "an agent stands in a wall"
    assert set(tracks.vocabulary) == {"walk", "wait", "crawl"}
    assert not tracks.actions_derived


def test_network_example_interpolates_edges_and_levels():
    # Two levels joined by stairs: read, with the one warning that one floor is drawn.
    with pytest.warns(LogWarning, match=r"^network\.rlog: agents on 2 levels \(0, 1\)") as caught:
        tracks = read_log(EXAMPLES / "network.rlog")
    assert len(caught) == 1
    net = tracks.geometry.network
    assert "stair_top" in net.node_ids and net.kinds[net.node_ids.index("exit")] == "door"
    place = tracks.metadata["network_place"]  # per row, like tracks.rows
    on_edge = place["to"] >= 0
    assert on_edge.any() and (~on_edge).any()
    a = net.coordinates[place["node"][on_edge]]
    b = net.coordinates[place["to"][on_edge]]
    f = place["fraction"][on_edge][:, None]
    np.testing.assert_allclose(tracks.rows.xy[on_edge], (1 - f) * a + f * b)
    assert set(np.unique(tracks.rows.level)) == {0, 1}
    assert "stairs_down" in tracks.vocabulary


def test_continuous_example_gets_derived_actions():
    tracks = _read_quiet(EXAMPLES / "continuous.rlog")
    assert tracks.actions_derived and tracks.vocabulary == DERIVED_VOCABULARY
    assert tracks.geometry.walkable.area == pytest.approx(61.0)
    assert len(tracks.geometry.obstacles) == 1
    queuer = tracks.dense().actions[:50, tracks.agent_ids.tolist().index(5)]
    assert (queuer == DERIVED_VOCABULARY.index("idle")).all(), "a wobbling queuer walks"
    runner = tracks.dense().actions[5:20, tracks.agent_ids.tolist().index(4)]
    assert (runner == DERIVED_VOCABULARY.index("run")).all()


@pytest.mark.parametrize("name", ["grid", "network", "continuous"])
def test_examples_are_detected_as_native(name):
    assert detect_format(EXAMPLES / f"{name}.rlog") == "native"


# ---------------------------------------------------------------- bad input, one per message

BAD = [
    ("native_missing_column.rlog", r"native_missing_column\.rlog:6: missing column\(s\) row"),
    (
        "native_non_numeric.rlog",
        r"native_non_numeric\.rlog:6: column 'y': expected a number, "
        r"got 'abc'",
    ),
    ("native_non_integer.rlog", r":6: column 'agent': expected an integer, got '1\.5'"),
    (
        "native_field_count.rlog",
        r":6: expected 4 comma-separated fields \(tick,agent,x,y\), "
        r"got 3",
    ),
    (
        "native_tick_backwards.rlog",
        r":8: tick 1 comes after tick 2; expected ticks in "
        r"increasing order",
    ),
    ("native_duplicate.rlog", r":8: agent 1 appears twice at tick 1 \(also at line 7\)"),
    (
        "native_outside_grid.rlog",
        r":9: cell \(4, 2\) is outside the grid; expected col 0-3, "
        r"row 0-2",
    ),
    ("native_unknown_node.rlog", r":11: node 'kitchen' is not declared; known: room, door, hall"),
    ("native_unknown_edge.rlog", r":10: no edge door - hall in the header"),
    (
        "native_bad_fraction.rlog",
        r":9: column 'fraction': expected a number from 0 to 1, "
        r"got '1\.5'",
    ),
    ("native_unknown_key.rlog", r":3: unknown header key 'tik'; known: space, tick"),
    ("native_header_no_colon.rlog", r":3: expected '# key: value'"),
    (
        "native_newer_version.rlog",
        r":1: replay-log version 7 is newer than this reader "
        r"\(knows 1\)",
    ),
    (
        "native_unknown_space.rlog",
        r":2: space 'hexagons' is unknown; expected one of grid, "
        r"network, continuous",
    ),
    ("native_no_space.rlog", r"missing header line '# space: \.\.\.'"),
    ("native_no_tick.rlog", r"no time step; expected a '# tick: SECONDS' header line"),
    ("native_unknown_column.rlog", r":4: unknown column 'speed' for space continuous"),
    ("native_bad_wkt.rlog", r":4: expected WKT geometry"),
    ("native_no_rows.rlog", r"no rows after the column line"),
    ("native_undeclared_action.rlog", r":7: action 'jog' is not declared; known: walk, run"),
    ("native_not_utf8.rlog", r"native_not_utf8\.rlog:5: expected UTF-8 text, got byte 0xe9"),
]


@pytest.mark.parametrize(("fixture", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_file_line_and_expectation(fixture, message):
    with pytest.raises(LogError, match=message):
        read_log(DATA / fixture)


def test_every_native_fixture_is_covered():
    tested = {b[0] for b in BAD} | {"native_truncated.rlog", "native_teleport.rlog"}
    assert {p.name for p in DATA.glob("native_*")} == tested


def test_truncated_file_reads_whole_lines_then_warns():
    with pytest.warns(
        LogWarning,
        match=r"native_truncated\.rlog:10: file ends mid-line.*"
        r"read it up to line 9",
    ):
        tracks = read_log(DATA / "native_truncated.rlog")
    assert tracks.dense().valid.sum() == 5 and tracks.n_ticks == 3
    assert not tracks.dense().valid[2, 1]


def test_cut_final_line_with_newline_is_an_error_not_a_truncation(tmp_path):
    text = (DATA / "native_truncated.rlog").read_text() + "\n"
    (tmp_path / "cut.rlog").write_text(text)
    with pytest.raises(LogError, match=r"cut\.rlog:10: expected 4 comma-separated fields"):
        read_log(tmp_path / "cut.rlog")


def test_teleport_warns_naming_agent_and_tick():
    with pytest.warns(
        LogWarning,
        match=r"1 jump\(s\) faster than 10 m/s: agent 1 at tick 2 "
        r"\(t=0\.2 s\) moved 5\.00 m in 0\.1 s",
    ):
        read_log(DATA / "native_teleport.rlog")
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        read_log(DATA / "native_teleport.rlog", max_speed=60.0)


def test_unknown_format_and_unrecognised_file(tmp_path):
    with pytest.raises(
        LogError,
        match=r"unknown log format 'csv'; known formats: native, "
        r"jupedsim",
    ):
        read_log(EXAMPLES / "grid.rlog", format="csv")
    junk = tmp_path / "notes.txt"
    junk.write_text("shopping list\neggs\n")
    with pytest.raises(
        LogError,
        match=r"notes\.txt: not a simulation log .*known formats: "
        r"native, jupedsim, hdf5, jpscore, vadere, pedpy \(force one with --format NAME, "
        r"log_format = NAME in a scene or format= in Python\)$",
    ):
        read_log(junk)
    with pytest.raises(LogError, match=r"missing\.rlog: no such file"):
        read_log(tmp_path / "missing.rlog")


def test_forced_native_on_another_file_says_what_it_expected(tmp_path):
    other = tmp_path / "traj.csv"
    other.write_text("id,frame,x,y\n1,0,0,0\n")
    with pytest.raises(LogError, match=r"traj\.csv:1: expected '# replay-log 1' on the first"):
        read_log(other, format="native")


def test_misspelt_reader_option_is_a_log_error():
    with pytest.raises(
        LogError,
        match=r"the native reader does not take the option\(s\) chunk; it takes chunk_lines$",
    ):
        read_log(EXAMPLES / "grid.rlog", chunk=10)


# ---------------------------------------------------------------- format details


def _write(tmp_path, text: str, name="t.rlog") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_comments_blank_lines_spaces_and_time_column(tmp_path):
    path = _write(
        tmp_path,
        "# replay-log 1\n## about this run\n# space: continuous\n"
        "# x-model: my-ca 2.1\n\n tick , agent , x , y , time , action\n"
        "0,1,0.0,0.0,0.0, walk\n## mid-file comment\n\n"
        "3,1,0.5,0.0,0.25,walk \n3,2,1,1,0.25,run\n",
    )
    tracks = _read_quiet(path)
    np.testing.assert_array_equal(tracks.times, [0.0, 0.25])
    assert tracks.vocabulary == ("run", "walk")
    assert tracks.metadata["header"] == {"x-model": "my-ca 2.1"}
    with pytest.raises(LogError, match=r"t\.rlog:11: time 0\.3 s differs from other rows"):
        _read_quiet(_write(tmp_path, path.read_text().replace("3,2,1,1,0.25", "3,2,1,1,0.3")))


def test_results_do_not_depend_on_chunk_size():
    whole = native.read(EXAMPLES / "grid.rlog")
    for chunk in (1, 7, 64):
        assert_same_tracks(native.read(EXAMPLES / "grid.rlog", chunk_lines=chunk), whole)


def test_truncation_found_when_lines_fill_chunks_exactly(tmp_path):
    rows = "".join(f"{t},1,{t / 10},0\n" for t in range(8)) + "8,1,0."
    path = _write(
        tmp_path, "# replay-log 1\n# space: continuous\n# tick: 0.1\ntick,agent,x,y\n" + rows
    )
    for chunk in (3, 9, 100):
        with pytest.warns(LogWarning, match="file ends mid-line"):
            tracks = native.read(path, chunk_lines=chunk)
        assert tracks.n_ticks == 8


def test_grid_header_rectangles_and_errors(tmp_path):
    head = "# replay-log 1\n# space: grid\n# tick: 1\n# cell: 1\n# origin: 10 20\n# grid: 4 3\n"
    path = _write(
        tmp_path,
        head + "# blocked: 0 0 3 0\n# blocked: 2 2\n# exit: 3 1\ntick,agent,col,row\n0,7,1,1\n",
    )
    tracks = _read_quiet(path)
    assert tracks.geometry.grid.blocked.sum() == 5
    np.testing.assert_array_equal(tracks.dense().positions[0, 0], [11.5, 21.5])
    bad = _write(tmp_path, head + "# blocked: 0 0 4 0\ntick,agent,col,row\n0,7,1,1\n", "b.rlog")
    with pytest.raises(LogError, match=r"b\.rlog:7: blocked: cells '0 0 4 0' are outside"):
        read_log(bad)
    bad = _write(
        tmp_path, head.replace("# grid: 4 3\n", "") + "tick,agent,col,row\n0,7,1,1\n", "c.rlog"
    )
    with pytest.raises(LogError, match=r"c\.rlog:4: 'cell' without 'grid'"):
        read_log(bad)


def test_header_key_twice_and_edge_to_unknown_node(tmp_path):
    path = _write(
        tmp_path,
        "# replay-log 1\n# space: continuous\n# tick: 1\n# tick: 2\ntick,agent,x,y\n0,1,0,0\n",
    )
    with pytest.raises(
        LogError,
        match=r"t\.rlog:4: header key 'tick' given twice "
        r"\(first on line 3\)",
    ):
        read_log(path)
    path = _write(
        tmp_path,
        "# replay-log 1\n# space: network\n# tick: 1\n# node: a 0 0\n"
        "# edge: a b\ntick,agent,node\n0,1,a\n",
        "n.rlog",
    )
    with pytest.raises(LogError, match=r"n\.rlog:5: edge names unknown node 'b'"):
        read_log(path)


# ---------------------------------------------------------------- writer round trips


@pytest.mark.parametrize("name", ["grid", "network", "continuous"])
def test_examples_round_trip_through_the_writer(name, tmp_path):
    original = _read_quiet(EXAMPLES / f"{name}.rlog")
    out = write_native(tmp_path / "copy.rlog", original)
    again = _read_quiet(out)
    assert_same_tracks(original, again)
    assert again.metadata["space"] == name
    if name == "grid":
        np.testing.assert_array_equal(again.geometry.grid.blocked, original.geometry.grid.blocked)
        assert again.geometry.grid.exits == original.geometry.grid.exits
    if name == "continuous":
        assert again.geometry.walkable.equals(original.geometry.walkable)
        assert again.actions_derived  # the header says so; they are not derived twice
    assert not list(tmp_path.glob(".*.tmp")), "temporary file left behind"


def _synthetic(rng, n_ticks, n_agents, *, uneven=False, levels=False) -> Tracks:
    valid = rng.random((n_ticks, n_agents)) < 0.7
    valid[0, 0] = True
    pos = np.where(valid[..., None], rng.normal(0, 30, (n_ticks, n_agents, 2)), np.nan)
    times = np.cumsum(rng.uniform(0.05, 0.2, n_ticks)) if uneven else np.arange(n_ticks) * 0.1
    vocab = ("walk", "run", "crouch")
    actions = np.where(valid, rng.integers(0, 3, valid.shape), -1).astype(np.int16)
    lev = np.where(valid, rng.integers(-1, 3, valid.shape), -1) if levels else None
    return Tracks.from_dense(
        np.arange(n_agents, dtype=np.int64) * 3 + 1,
        times,
        pos,
        valid,
        actions,
        vocab,
        levels=lev,
        geometry=Geometry(walkable=shapely.box(-100, -100, 100, 100)),
        source="synthetic",
        format="test",
    )


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_ticks=st.integers(1, 12),
    n_agents=st.integers(1, 6),
    uneven=st.booleans(),
    levels=st.booleans(),
)
def test_any_tracks_round_trip_exactly(tmp_path_factory, seed, n_ticks, n_agents, uneven, levels):
    tracks = _synthetic(
        np.random.default_rng(seed), n_ticks, n_agents, uneven=uneven, levels=levels
    )
    path = tmp_path_factory.mktemp("rt") / "rt.rlog"
    write_native(path, tracks)
    again = native.read(path)
    # Drop ticks with no valid agent: a row-based log cannot record them.
    dense = tracks.dense()
    keep = dense.valid.any(axis=1)
    used = dense.valid.any(axis=0)
    expected = Tracks.from_dense(
        tracks.agent_ids[used],
        tracks.times[keep],
        dense.positions[keep][:, used],
        dense.valid[keep][:, used],
        dense.actions[keep][:, used],
        tracks.vocabulary,
        levels=None if dense.levels is None else dense.levels[keep][:, used],
        geometry=tracks.geometry,
    )
    assert_same_tracks(expected, again)


def test_writer_refuses_words_it_cannot_write(tmp_path):
    tracks = _synthetic(np.random.default_rng(1), 3, 2)
    bad = replace(tracks, vocabulary=("walk", "run fast", "crouch"))
    with pytest.raises(LogError, match=r"cannot write action 'run fast'"):
        write_native(tmp_path / "x.rlog", bad)
    assert not list(tmp_path.iterdir()), "a partial file was left behind"


# ---------------------------------------------------------------- streaming memory


@pytest.mark.slow
def test_reader_needs_its_arrays_and_one_chunk_not_python_objects(tmp_path):
    n_agents, n_ticks, chunk = 200, 1000, 1024  # 200,000 rows
    rng = np.random.default_rng(0)
    ticks = np.repeat(np.arange(n_ticks), n_agents)
    agents = np.tile(np.arange(n_agents), n_ticks)
    xy = rng.uniform(0, 50, (ticks.size, 2))
    path = tmp_path / "big.rlog"
    with open(path, "w") as fh:
        fh.write("# replay-log 1\n# space: continuous\n# tick: 0.1\ntick,agent,x,y,action\n")
        fh.writelines(
            f"{t},{a},{x:.3f},{y:.3f},walk\n"
            for t, a, (x, y) in zip(ticks, agents, xy, strict=True)
        )
    tracemalloc.start()
    try:
        tracks = native.read(path, chunk_lines=chunk)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    rows = tracks.rows
    final = sum(a.nbytes for a in (rows.tick, rows.agent, rows.xy, rows.action))
    # Budget: the final rows (34 bytes a row here), the gathered columns and line numbers
    # they are sorted from (as much again, plus 8 bytes a row), one chunk being parsed
    # (about 1.1 KB a line, measured) and 2 MB of fixed overhead. Holding every line as a
    # Python str (readlines) would alone cost 84 bytes a row: that breaks this budget.
    budget = 2 * final + 8 * len(rows) + 2 * 2**20 + 1536 * chunk
    assert peak < budget, f"peak {peak / 2**20:.1f} MiB, budget {budget / 2**20:.1f} MiB"
    assert tracks.n_rows == n_agents * n_ticks and tracks.vocabulary == ("walk",)


def test_duplicate_found_across_chunk_boundaries():
    for chunk in (1, 2, 3):
        with pytest.raises(
            LogError,
            match=r"native_duplicate\.rlog:8: agent 1 appears twice "
            r"at tick 1 \(also at line 7\)",
        ):
            native.read(DATA / "native_duplicate.rlog", chunk_lines=chunk)


def test_the_ten_lines_in_the_docs_write_a_readable_log(tmp_path, monkeypatch):
    doc = (ROOT / "docs" / "log-format.md").read_text()
    section = doc.split("## Writing a log in ten lines", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 10

    class Agent:
        def __init__(self, i):
            self.id, self.col, self.row, self.action = i, 2 + i, 12, "walk"

    class Model:
        agents = (Agent(1), Agent(2))

        def step(self):
            for a in self.agents:
                a.col += 1
                a.action = "run" if a.col > 10 else "walk"

    monkeypatch.chdir(tmp_path)
    exec(code, {"walls": [(0, r) for r in range(25)], "n_ticks": 12, "model": Model()})
    tracks = _read_quiet(tmp_path / "evac.rlog")
    assert tracks.n_ticks == 12 and tracks.n_agents == 2
    assert tracks.geometry.grid.blocked[:, 0].all() and tracks.geometry.grid.exits == ((39, 12),)
    assert tracks.vocabulary == ("run", "walk")


# ---------------------------------------------------------------- plausibility (every format)


def _line_tracks(x, valid=None, ids=None) -> Tracks:
    x = np.asarray(x, dtype=float)
    n_ticks, n_agents = x.shape
    valid = np.ones(x.shape, bool) if valid is None else valid
    pos = np.where(valid[..., None], np.stack([x, np.zeros_like(x)], -1), np.nan)
    return Tracks.from_dense(
        np.arange(n_agents) + 1 if ids is None else ids,
        np.arange(n_ticks) * 0.5,
        pos,
        valid,
        np.where(valid, 0, -1).astype(np.int16),
        ("walk",),
        source="x.log",
    )


def test_a_gap_is_not_a_teleport():
    from replay.simlog.validate import find_teleports

    x = np.array([[0.0], [0.5], [99.0], [99.5]])
    valid = np.array([[True], [True], [False], [True]])
    assert find_teleports(_line_tracks(x, valid)).shape == (0, 2)
    assert find_teleports(_line_tracks(x)).tolist() == [[2, 1]]  # (arrival row, row before)


def test_many_teleports_are_summarised():
    from replay.simlog.validate import warn_teleports

    x = np.tile((np.arange(10) % 2 * 20.0)[:, None], (1, 2))  # 20 m jumps every 0.5 s
    with pytest.warns(
        LogWarning,
        match=r"x\.log: 18 jump\(s\) faster than 10 m/s: agent 1 at "
        r"tick 1 .* and 13 more$",
    ):
        assert warn_teleports(_line_tracks(x)) == 18
    with pytest.raises(LogError, match=r"max_speed must be a positive number of m/s, got 0"):
        warn_teleports(_line_tracks(x), max_speed=0)


def test_teleport_check_applies_to_other_formats(tmp_path):
    path = tmp_path / "jumpy.csv"
    path.write_text("# fps: 10\nid,frame,x,y\n4,0,0,0\n4,1,0.1,0\n4,2,9,0\n4,3,9.1,0\n")
    with pytest.warns(LogWarning, match=r"jumpy\.csv: 1 jump\(s\) .* agent 4 at tick 2"):
        tracks = read_log(path)
    assert tracks.format == "pedpy"


def test_structure_check_catches_reader_bugs():
    from replay.simlog.validate import check_structure

    good = _line_tracks(np.zeros((3, 2)))
    check_structure(good)
    rows = good.rows
    with pytest.raises(LogError, match=r"x\.log: rows\.agent has shape \(5,\), expected \(6,\)"):
        check_structure(replace(good, rows=replace(rows, agent=rows.agent[:5])))
    with pytest.raises(LogError, match=r"x\.log: rows must be sorted by tick, then agent"):
        check_structure(replace(good, rows=rows.take(np.arange(6)[::-1])))
    with pytest.raises(LogError, match=r"x\.log: times must increase; tick 2 is at 0\.5 s"):
        check_structure(replace(good, times=np.array([0.0, 0.5, 0.5])))
    with pytest.raises(LogError, match=r"action codes run to 3 but the vocabulary has 1 words"):
        check_structure(replace(good, rows=replace(rows, action=np.full(6, 3, dtype=np.int16))))


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    out = tmp_path / "out.rlog"
    out.write_text("previous contents")
    tracks = _read_quiet(EXAMPLES / "grid.rlog")

    def broken_rows(*args, **kwargs):  # as if the disk filled up after the first block
        yield ["tick,agent,col,row,action\n"]
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(native.writer, "_row_blocks", broken_rows)
    with pytest.raises(OSError, match="No space left"):
        write_native(out, tracks)
    assert out.read_text() == "previous contents"
    assert [p.name for p in tmp_path.iterdir()] == ["out.rlog"]


@pytest.mark.parametrize("length", [15, 16, 17, 63])
def test_long_words_are_not_cut(tmp_path, length):
    word = "w" * (length - 1) + "z"
    path = _write(
        tmp_path,
        "# replay-log 1\n# space: continuous\n# tick: 1\n"
        f"tick,agent,x,y,action\n0,1,0,0,walk\n1,1,0.5,0,{word}\n",
    )
    assert native.read(path, chunk_lines=1).vocabulary == tuple(sorted(("walk", word)))
    assert native.read(path).vocabulary == tuple(sorted(("walk", word)))


def test_too_long_word_is_an_error(tmp_path):
    path = _write(
        tmp_path,
        "# replay-log 1\n# space: continuous\n# tick: 1\n"
        f"tick,agent,x,y,action\n0,1,0,0,{'w' * 64}\n",
    )
    with pytest.raises(
        LogError,
        match=r"t\.rlog:5: column 'action': expected a word, got more "
        r"than 63 characters",
    ):
        native.read(path)


# ------------------------------------------------------ sizes past the limits
def native_log(tmp_path, name, header, columns="tick,agent,col,row", rows=("0,1,0,0", "1,1,1,0")):
    path = tmp_path / name
    path.write_text("# replay-log 1\n" + header + columns + "\n" + "\n".join(rows) + "\n")
    return path


GRID = "# space: grid\n# tick: 0.3\n# cell: 0.4\n"


def test_grids_past_the_cell_limit_are_refused_at_their_line_within_a_memory_cap(tmp_path):
    # Each of these once allocated 7-10 GiB (a dense mask, or a cell list per rectangle).
    one = native_log(tmp_path, "one.rlog", GRID + "# grid: 100000 100000\n# blocked: 5 5\n")
    full = native_log(
        tmp_path, "full.rlog", GRID + "# grid: 31623 31623\n# blocked: 0 0 31622 31622\n"
    )
    exits = native_log(
        tmp_path,
        "exits.rlog",
        GRID + "# grid: 1000000000 1000000000\n# exit: 0 0 999999999 999999999\n",
    )
    results = run_capped(["log", "info", one], ["log", "info", full], ["metrics", exits])
    for result, pattern in zip(
        results,
        [
            r"LimitError: one\.rlog:5: 10,000,000,000 cells \(grid: 100,000 x 100,000\); the limit "
            r"is 4,000,000 cells \(raise it with --limit cells=N\)$",
            r"LimitError: full\.rlog:5: 1,000,014,129 cells",
            r"LimitError: exits\.rlog:5: 1e\+18 cells",
        ],
        strict=True,
    ):
        assert refused(result, pattern), result


def test_a_rectangle_fills_the_mask_without_a_cell_list(tmp_path):
    path = native_log(
        tmp_path,
        "big.rlog",
        GRID
        + "# grid: 2000 1000\n# blocked: 0 0 1999 999\n# blocked: 3 3\n# exit: 1999 0 1998 9\n",
    )
    grid = native.read(path).geometry.grid
    assert grid.blocked.shape == (1000, 2000) and grid.blocked.all()
    assert grid.exits == tuple((c, r) for c in (1998, 1999) for r in range(10))


def test_a_large_network_is_read_with_memory_for_its_edges(tmp_path):
    # 60,000 nodes: a dense node x node table of edges would take 3.4 GiB.
    n = 60_000
    nodes = "".join(f"# node: n{i} {i * 0.5} 0\n" for i in range(n))
    path = native_log(
        tmp_path,
        "net.rlog",
        "# space: network\n# tick: 0.5\n" + nodes + "# edge: n1 n0\n# edge: n7 n8\n",
        columns="tick,agent,node,to,fraction",
        rows=("0,1,n0,n1,0.5", "1,1,n1,,", "2,1,n8,n7,0.25"),
    )
    (info,) = run_capped(["log", "info", path, "--json"])
    assert info["code"] == 0, info
    tracks = native.read(path)
    np.testing.assert_allclose(tracks.dense().positions[:, 0], [[0.25, 0], [0.5, 0], [3.875, 0]])
    bad = native_log(
        tmp_path,
        "bad.rlog",
        "# space: network\n# tick: 0.5\n# node: a 0 0\n# node: b 1 0\n# node: c 2 0\n# edge: a b\n",
        columns="tick,agent,node,to,fraction",
        rows=("0,1,a,b,0.5", "1,1,b,c,0.5"),
    )
    with pytest.raises(LogError, match=r"bad\.rlog:10: no edge b - c in the header"):
        native.read(bad)


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("# node: a nan 0\n", r":4: node coordinates: expected 2 finite numbers, got 'nan 0'"),
        ("# node: a 1e300 0\n", r":4: 1e\+300 m from the origin; the limit is 10,000,000 m"),
        ("# origin: inf 0\n# cell: 1\n# grid: 2 2\n", r":4: origin: expected 2 finite numbers"),
        ("# cell: 1e300\n# grid: 2 2\n", r":5: 2e\+300 m from the origin \(grid corner\)"),
        (
            "# node: a 0 0 99999999999999999999\n",
            r":4: node level: expected integers within \+-2\^63, got '99999999999999999999'",
        ),
    ],
)
def test_header_numbers_out_of_range_are_refused_where_read(tmp_path, header, message):
    path = native_log(
        tmp_path,
        "h.rlog",
        "# space: continuous\n# tick: 1\n" + header,
        "tick,agent,x,y",
        ("0,1,0,0",),
    )
    with pytest.raises((LogError, LimitError), match=message):
        native.read(path)


def test_far_ticks_and_times_read_but_are_refused_for_animation(tmp_path):
    head = "# space: continuous\n"
    ticks = native_log(
        tmp_path,
        "ticks.rlog",
        head + "# tick: 0.1\n",
        "tick,agent,x,y",
        ("0,1,0,0", f"{10**18},1,1,1"),
    )
    step = native_log(
        tmp_path, "step.rlog", head + "# tick: 1e9\n", "tick,agent,x,y", ("0,1,0,0", "1,1,1,1")
    )
    times = native_log(
        tmp_path, "times.rlog", head, "tick,agent,time,x,y", ("0,1,0,0,0", "1,1,1e12,1,1")
    )
    results = run_capped(
        ["log", "info", ticks], ["metrics", ticks], ["metrics", step], ["metrics", times]
    )
    assert results[0]["code"] == 0, results[0]
    for result, pattern in zip(
        results[1:],
        [
            r"LimitError: ticks\.rlog: 3e\+18 frames \(1e\+17 s at 30 fps\)",
            r"LimitError: step\.rlog: 30,000,000,001 frames \(1,000,000,000 s at 30 fps\)",
            r"LimitError: times\.rlog: 30,000,000,000,001 frames",
        ],
        strict=True,
    ):
        assert refused(result, pattern), result


def test_declared_words_longer_than_the_rows_words(tmp_path):
    # Found by tests/test_fuzz.py: a node id (or declared action) of 16 characters or
    # more, in a file whose rows hold only short words, once raised a KeyError.
    long = "a_rather_long_node_identifier"
    path = native_log(
        tmp_path,
        "long.rlog",
        f"# space: network\n# tick: 0.5\n# actions: walk {'w' * 40}\n# node: a 0 0\n"
        f"# node: {long} 1 0\n# edge: a {long}\n",
        columns="tick,agent,node,to,fraction,action",
        rows=("0,1,a,,,walk", "1,1,a,,,walk"),
    )
    tracks = native.read(path)
    assert tracks.geometry.network.node_ids == ("a", long) and tracks.vocabulary[0] == "walk"


def test_characters_that_crash_numpys_integer_parser_are_refused_first(tmp_path):
    # Found by tests/test_fuzz.py: numpy 2.4.6's loadtxt dies with SIGSEGV on some
    # characters above U+CFFFF in an integer field. Run in a child: a regression must
    # fail this test, not kill the test run.
    path = native_log(
        tmp_path,
        "odd.rlog",
        "# space: continuous\n# tick: 0.1\n",
        "tick,agent,x,y,action",
        ("0,1,0,0,walk", "\U000daed1,2,0,0,walk", "1,1,1,0,\U000daed1"),
    )
    (result,) = run_capped(["log", "info", path])
    assert refused(
        result, r"LogError: odd\.rlog:6: column 'tick': expected an integer, got '\\U000daed1'"
    )


def test_exit_areas_in_any_space_and_exit_cells_in_a_grid(tmp_path):
    head = "# replay-log 1\n# space: continuous\n# tick: 1\n"
    path = _write(
        tmp_path,
        head + "# exit: LINESTRING (8 2, 8 3)\n# exit: POLYGON ((0 0, 1 0, 1 1, 0 1, 0 0))\n"
        "tick,agent,x,y\n0,7,1,1\n",
    )
    tracks = _read_quiet(path)
    assert [g.geom_type for g in tracks.geometry.exits] == ["LineString", "Polygon"]
    again = _read_quiet(write_native(tmp_path / "copy.rlog", tracks))
    assert all(
        a.equals(b) for a, b in zip(again.geometry.exits, tracks.geometry.exits, strict=True)
    )
    # Cells still need a grid; areas do not.
    bad = _write(tmp_path, head + "# exit: 3 1\ntick,agent,x,y\n0,7,1,1\n", "c.rlog")
    with pytest.raises(LogError, match=r"c\.rlog: header key 'exit' needs a grid"):
        read_log(bad)
    bad = _write(tmp_path, head + "# exit: LINESTRING (8 2\ntick,agent,x,y\n0,7,1,1\n", "w.rlog")
    with pytest.raises(LogError, match=r"w\.rlog:4: expected WKT geometry"):
        read_log(bad)
    # WKT reads 1e309 as inf: refused at its line, as no shape computed with it means anything.
    for key in ("exit", "walkable", "obstacle"):
        text = head + f"# {key}: LINESTRING (8 2, 1e309 3)\ntick,agent,x,y\n0,7,1,1\n"
        bad = _write(tmp_path, text, "inf.rlog")
        with pytest.raises(LogError, match=r"inf\.rlog:4: expected WKT geometry with finite"):
            read_log(bad)
    grid = "# replay-log 1\n# space: grid\n# tick: 1\n# cell: 1\n# grid: 4 3\n"
    path = _write(
        tmp_path,
        grid
        + "# exit: 3 1\n# exit: POLYGON ((3 1, 4 1, 4 2, 3 2, 3 1))\ntick,agent,col,row\n0,7,1,1\n",
        "g.rlog",
    )
    geometry = _read_quiet(path).geometry
    assert geometry.grid.exits == ((3, 1),) and len(geometry.exits) == 1
