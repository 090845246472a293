"""jpscore TXT, Vadere postvis.traj and PedPy-style CSV readers, on hand-made fixtures
in each simulator's documented format (tests/data/logs/, see docs/readers.md)."""

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import LogError
from replay.simlog import jpscore, pedpy, vadere
from replay.simlog.validate import LogWarning

DATA = Path(__file__).parent / "data" / "logs"
READERS = (jpscore, vadere, pedpy)


def _head(path):
    return path.read_bytes()[:65536]


# The three fixtures of one corridor: agents 1, 2 from frame 0 to 15 and 11, agent 3
# from frame 4, walking +x at 0.15 m a frame (1.2 m/s at 8 fps).
def _expected_x(frame, start):
    return 0.5 + 0.15 * (frame - start)


def _check_corridor(tracks):
    assert tracks.agent_ids.tolist() == [1, 2, 3]
    np.testing.assert_allclose(tracks.times, np.arange(16) / 8)
    assert tracks.dense().valid[:, 0].all()
    assert tracks.dense().valid[:12, 1].all() and not tracks.dense().valid[12:, 1].any()
    assert not tracks.dense().valid[:4, 2].any() and tracks.dense().valid[4:, 2].all()
    np.testing.assert_allclose(tracks.dense().positions[:, 0, 0], _expected_x(np.arange(16), 0))
    np.testing.assert_allclose(tracks.dense().positions[4:, 2, 0], _expected_x(np.arange(4, 16), 4))
    np.testing.assert_allclose(tracks.dense().positions[tracks.dense().valid][:, 1] % 1, 0)
    assert tracks.vocabulary == () and (tracks.dense().actions == -1).all()


# --- sniffing: each reader knows its own files and no other reader's -----------------

SNIFF_CASES = {
    "jpscore_corridor.txt": jpscore,
    "jpscore_cm.txt": jpscore,
    "vadere_corridor/postvis.traj": vadere,
    "pedpy_corridor.csv": pedpy,
    "pedpy_cm_spaces.txt": pedpy,
    "pedpy_semicolon.csv": pedpy,
    "pedpy_missing_column.csv": pedpy,
    "vadere_missing_column.traj": vadere,
    "vadere_corridor/corridor.scenario": None,
}


@pytest.mark.parametrize("name", SNIFF_CASES)
def test_sniff(name):
    path = DATA / name
    claimed = [r for r in READERS if r.sniff(path, _head(path))]
    assert claimed == ([SNIFF_CASES[name]] if SNIFF_CASES[name] else [])


# --- jpscore -------------------------------------------------------------------------


def test_jpscore_corridor():
    tracks = jpscore.read(DATA / "jpscore_corridor.txt")
    _check_corridor(tracks)
    assert tracks.format == "jpscore" and tracks.metadata["fps"] == 8.0
    assert tracks.metadata["unit"] == "m"
    assert tracks.metadata["geometry_file"] == "corridor_geometry.xml"


def test_jpscore_centimetres_from_header_and_option():
    _check_corridor(jpscore.read(DATA / "jpscore_cm.txt"))
    as_metres = jpscore.read(DATA / "jpscore_cm.txt", unit="m")
    assert as_metres.dense().positions[0, 0, 0] == pytest.approx(50.0)


def test_jpscore_split_parts_are_joined_in_count_order():
    tracks = jpscore.read(DATA / "jpscore_split.txt")
    _check_corridor(tracks)
    assert tracks.metadata["parts"] == ["jpscore_split.txt", "jpscore_split_1.txt"]
    globbed = jpscore.read(DATA / "jpscore_split.txt", parts="jpscore_split*.txt")
    np.testing.assert_array_equal(globbed.dense().positions, tracks.dense().positions)
    listed = jpscore.read(
        DATA / "jpscore_split.txt", parts=[DATA / "jpscore_split_1.txt", DATA / "jpscore_split.txt"]
    )
    np.testing.assert_array_equal(
        listed.dense().positions, tracks.dense().positions
    )  # ordered by #count
    first = jpscore.read(DATA / "jpscore_split.txt", parts=[DATA / "jpscore_split.txt"])
    assert first.n_ticks == 8


def test_jpscore_parts_that_overlap(tmp_path):
    for name in ("jpscore_split.txt", "jpscore_split_1.txt"):
        shutil.copy(DATA / name, tmp_path / name)
    text = (tmp_path / "jpscore_split_1.txt").read_text().replace("#count: 1", "#count: 0")
    (tmp_path / "jpscore_split_1.txt").write_text(text.replace("\t8\t", "\t3\t", 1))
    with pytest.raises(LogError, match=r"jpscore_split(_1)?\.txt:15: part starts at frame "):
        jpscore.read(tmp_path / "jpscore_split.txt")


def test_jpscore_fps_option_and_missing_framerate():
    tracks = jpscore.read(DATA / "jpscore_no_framerate.txt", fps=16)
    np.testing.assert_allclose(tracks.times, np.arange(4) / 16)
    with pytest.raises(
        LogError,
        match=r"^jpscore_no_framerate\.txt: no '#framerate: <frames "
        r"per second>' line in the header; add one or pass fps=",
    ):
        jpscore.read(DATA / "jpscore_no_framerate.txt")


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "jpscore_bad_number.txt",
            r"^jpscore_bad_number\.txt:18: expected a number for X, "
            r"got '0\.6S'$",
        ),
        (
            "jpscore_backwards.txt",
            r"^jpscore_backwards\.txt:21: frame 0 comes after frame "
            r"2 for agent 1; expected frames in increasing order$",
        ),
        (
            "jpscore_duplicate.txt",
            r"^jpscore_duplicate\.txt:19: agent 2 appears twice at tick 1 "
            r"\(also at line 18\)",
        ),
        (
            "jpscore_missing_column.txt",
            r"^jpscore_missing_column\.txt: no column Y in the column "
            r"header \(id fr x z a b angle color\)",
        ),
        (
            "jpscore_short_line.txt",
            r"^jpscore_short_line\.txt:17: expected at least 4 fields, "
            r"got 3",
        ),
    ],
)
def test_jpscore_bad_files(name, message):
    with pytest.raises(LogError, match=message):
        jpscore.read(DATA / name)


def test_jpscore_truncated_reads_whole_lines_and_warns():
    with pytest.warns(
        LogWarning,
        match=r"^jpscore_truncated\.txt:22: file ends mid-line "
        r"\(expected 9 fields, got 6\); read the 7 whole rows before it$",
    ):
        tracks = jpscore.read(DATA / "jpscore_truncated.txt")
    assert tracks.dense().valid.sum() == 7 and tracks.n_ticks == 4


def test_jpscore_unknown_unit():
    with pytest.raises(LogError, match="unknown unit 'ft'; expected one of m, cm, mm"):
        jpscore.read(DATA / "jpscore_corridor.txt", unit="ft")


# --- PedPy-style tables --------------------------------------------------------------


@pytest.mark.parametrize(
    "name", ["pedpy_corridor.csv", "pedpy_cm_spaces.txt", "pedpy_semicolon.csv"]
)
def test_pedpy_layouts(name):
    tracks = pedpy.read(DATA / name, fps=8 if name == "pedpy_semicolon.csv" else None)
    _check_corridor(tracks)
    assert tracks.format == "pedpy" and tracks.metadata["fps"] == 8.0


def test_pedpy_unit_from_header():
    assert pedpy.read(DATA / "pedpy_cm_spaces.txt").metadata["unit"] == "cm"


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "pedpy_no_fps.csv",
            r"^pedpy_no_fps\.csv: no frame rate; add a comment line "
            r"'# fps: <frames per second>' or give the fps option \(fps=25\)$",
        ),
        (
            "pedpy_missing_column.csv",
            r"^pedpy_missing_column\.csv:2: no column 'y' in the "
            r"header; expected id, frame, x, y \(found id, frame, x, z\)$",
        ),
        (
            "pedpy_bad_number.csv",
            r"^pedpy_bad_number\.csv:5: expected a number for y, "
            r"got 'NA\?'$",
        ),
        (
            "pedpy_duplicate.csv",
            r"^pedpy_duplicate\.csv:9: agent 1 appears twice at tick 1 "
            r"\(also at line 4\)",
        ),
    ],
)
def test_pedpy_bad_files(name, message):
    with pytest.raises(LogError, match=message):
        pedpy.read(DATA / name)


def test_pedpy_truncated():
    with pytest.warns(
        LogWarning,
        match=r"^pedpy_truncated\.csv:8: file ends mid-line "
        r"\(expected 4 fields, got 3\); read the 5 whole rows before it$",
    ):
        tracks = pedpy.read(DATA / "pedpy_truncated.csv")
    assert tracks.dense().valid.sum() == 5


def test_pedpy_bad_fps_option():
    with pytest.raises(LogError, match=r"frame rate -1 is not a positive number"):
        pedpy.read(DATA / "pedpy_corridor.csv", fps=-1)


# --- Vadere --------------------------------------------------------------------------


def test_vadere_footsteps_on_a_frame_grid():
    tracks = vadere.read(DATA / "vadere_corridor" / "postvis.traj")
    assert tracks.format == "vadere" and tracks.agent_ids.tolist() == [1, 2, 3]
    np.testing.assert_allclose(np.diff(tracks.times), 0.1)
    t = tracks.times
    # Agent 1: 10 footsteps of 0.65 m in 0.5 s from (1, 2): 1.3 m/s, valid 0 .. 5 s.
    on = tracks.dense().valid[:, 0]
    assert t[on][0] == 0 and t[on][-1] == pytest.approx(5.0)
    np.testing.assert_allclose(tracks.dense().positions[on, 0, 0], 1.0 + 1.3 * t[on], atol=1e-9)
    # Agent 3 appears at 0.8 s (its first footstep).
    assert t[tracks.dense().valid[:, 2]][0] == pytest.approx(0.8)
    assert not tracks.dense().valid[t > 5.0 + 1e-9, 0].any()


def test_vadere_agent_stands_still_between_footsteps():
    tracks = vadere.read(DATA / "vadere_corridor" / "postvis.traj")
    # Agent 2: 3 steps of 0.6 m in 0.6 s, then waits 0.6 s at x = 2.8, then walks on.
    waiting = (tracks.times >= 1.8 - 1e-9) & (tracks.times <= 2.4 + 1e-9)
    np.testing.assert_allclose(tracks.dense().positions[waiting, 1, 0], 2.8, atol=1e-9)
    assert tracks.dense().positions[tracks.times == pytest.approx(3.0), 1, 0] == pytest.approx(3.4)


def test_vadere_fps_option():
    tracks = vadere.read(DATA / "vadere_corridor" / "postvis.traj", fps=25)
    np.testing.assert_allclose(np.diff(tracks.times), 0.04)
    coarse = vadere.read(DATA / "vadere_corridor" / "postvis.traj", fps=5)
    fine_at_coarse = tracks.dense().positions[
        np.isin(np.round(tracks.times, 6), np.round(coarse.times, 6))
    ]
    np.testing.assert_allclose(fine_at_coarse, coarse.dense().positions, atol=1e-9)


def test_vadere_geometry_from_the_scenario_beside_it():
    geometry = vadere.read(DATA / "vadere_corridor" / "postvis.traj").geometry
    assert geometry.walkable.equals(shapely.box(0, 0, 10, 4))
    kinds = sorted(g.geom_type for g in geometry.obstacles)
    assert kinds == ["Polygon", "Polygon", "Polygon"] and len(geometry.obstacles) == 3
    assert geometry.obstacles[0].equals(shapely.box(4, 3.6, 5, 4))
    assert geometry.obstacles[2].area == pytest.approx(np.pi * 0.04, rel=0.02)


def test_vadere_without_scenario(tmp_path):
    shutil.copy(DATA / "vadere_corridor" / "postvis.traj", tmp_path / "postvis.traj")
    tracks = vadere.read(tmp_path / "postvis.traj")
    assert tracks.geometry is None and tracks.metadata["targets"] == []
    given = vadere.read(
        tmp_path / "postvis.traj", scenario=DATA / "vadere_corridor" / "corridor.scenario"
    )
    assert len(given.metadata["targets"]) == 1


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "vadere_missing_column.traj",
            r"^vadere_missing_column\.traj:1: no column endX; expected "
            r"pedestrianId simTime endTime startX startY endX endY \(suffixes like -PID1 allowed\)",
        ),
        (
            "vadere_bad_number.traj",
            r"^vadere_bad_number\.traj:4: expected a number for startY, "
            r"got 'two'$",
        ),
        (
            "vadere_overlap.traj",
            r"^vadere_overlap\.traj:7: footstep of agent 1 starts at 0\.2 s, "
            r"before its previous footstep ends \(0\.5 s\)$",
        ),
        (
            "vadere_backwards_step.traj",
            r"^vadere_backwards_step\.traj:7: footstep ends at 2\.9 s, "
            r"before it starts \(3 s\)",
        ),
    ],
)
def test_vadere_bad_files(name, message, tmp_path):
    shutil.copy(DATA / name, tmp_path / name)  # alone: no scenario beside it
    with pytest.raises(LogError, match=message):
        vadere.read(tmp_path / name)


def test_vadere_truncated(tmp_path):
    shutil.copy(DATA / "vadere_truncated.traj", tmp_path / "postvis.traj")
    with pytest.warns(
        LogWarning,
        match=r"postvis\.traj:8: file ends mid-line \(expected 8 "
        r"fields, got 5\); read the 6 whole rows before it",
    ):
        tracks = vadere.read(tmp_path / "postvis.traj")
    assert tracks.n_agents == 3


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "vadere_bad_shape.scenario",
            r"^vadere_bad_shape\.scenario: obstacle 1: shape type "
            r"'ELLIPSE'; expected POLYGON, RECTANGLE or CIRCLE$",
        ),
        ("vadere_bad_json.scenario", r"^vadere_bad_json\.scenario:\d+: not valid JSON"),
    ],
)
def test_vadere_bad_scenarios(name, message):
    with pytest.raises(LogError, match=message):
        vadere.read(DATA / "vadere_corridor" / "postvis.traj", scenario=DATA / name)


def test_readers_do_not_modify_files():
    before = {p: p.read_bytes() for p in DATA.rglob("*") if p.is_file()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        jpscore.read(DATA / "jpscore_split.txt")
        pedpy.read(DATA / "pedpy_truncated.csv")
        vadere.read(DATA / "vadere_corridor" / "postvis.traj")
    assert {p: p.read_bytes() for p in DATA.rglob("*") if p.is_file()} == before


def test_jpscore_reads_petrack_style_text():
    # PeTrack / PedPy text layout: '# framerate: 25fps', lower-case names with '/cm'.
    path = DATA / "jpscore_petrack.txt"
    assert jpscore.sniff(path, _head(path)) and not pedpy.sniff(path, _head(path))
    tracks = jpscore.read(path)
    assert tracks.metadata["unit"] == "cm" and tracks.metadata["fps"] == 25.0
    np.testing.assert_allclose(tracks.times, [0, 0.04, 0.08])
    np.testing.assert_allclose(tracks.dense().positions[1], [[1.235, 0.4], [3.0, -0.2]])
    assert tracks.dense().valid.tolist() == [[True, False], [True, True], [True, True]]


def test_pedpy_quoted_numbers(tmp_path):
    path = tmp_path / "quoted.csv"
    path.write_text('# fps: 10\n"id","frame","x","y"\n"1","0","0.5","1.5"\n"1","1","0.6","1.5"\n')
    tracks = pedpy.read(path)
    np.testing.assert_allclose(tracks.dense().positions[:, 0], [[0.5, 1.5], [0.6, 1.5]])


def test_pedpy_spreadsheet_export_with_bom_and_crlf(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbfid;frame;x;y\r\n1;0;0.5;1.5\r\n1;1;0.6;1.5\r\n2;1;3.0;1.0\r\n")
    assert pedpy.sniff(path, _head(path))
    tracks = pedpy.read(path, fps=10)
    assert tracks.dense().valid.tolist() == [[True, False], [True, True]]
    np.testing.assert_allclose(tracks.dense().positions[1], [[0.6, 1.5], [3.0, 1.0]])


def test_jpscore_lone_cr_line_ends(tmp_path):
    # Old Mac line ends: the byte scan sees one line, the parser falls back to text lines.
    path = tmp_path / "cr.txt"
    text = (DATA / "jpscore_corridor.txt").read_text().replace("\n", "\r")
    path.write_bytes(text.encode())
    _check_corridor(jpscore.read(path))


def test_jpscore_geometry_named_in_the_header():
    geometry = jpscore.read(DATA / "jpscore_corridor.txt").geometry
    table = shapely.box(3.3, 0.2, 3.6, 0.5)
    assert geometry.walkable.equals(shapely.box(0, 0, 4, 4).difference(table))
    assert len(geometry.obstacles) == 1 and geometry.obstacles[0].equals(table)


def test_jpscore_geometry_missing_or_given(tmp_path):
    shutil.copy(DATA / "jpscore_corridor.txt", tmp_path / "run.txt")
    tracks = jpscore.read(tmp_path / "run.txt")
    assert tracks.geometry is None
    assert tracks.metadata["geometry_file"] == "corridor_geometry.xml"
    given = jpscore.read(tmp_path / "run.txt", geometry=DATA / "corridor_geometry.xml")
    assert given.geometry.walkable.area == pytest.approx(16 - 0.09)


def test_jpscore_bad_geometry():
    with pytest.raises(
        LogError,
        match=r"^jpscore_bad_geometry\.xml: expected vertices with "
        r"numeric px and py",
    ):
        jpscore.read(DATA / "jpscore_corridor.txt", geometry=DATA / "jpscore_bad_geometry.xml")
    with pytest.raises(LogError, match=r"^jpscore_corridor\.txt:1: not valid XML"):
        jpscore.read_geometry(DATA / "jpscore_corridor.txt")


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0, 5),
            st.lists(
                st.tuples(
                    st.floats(0.05, 1.0), st.floats(0, 0.8), st.floats(-1, 1), st.floats(-1, 1)
                ),
                min_size=1,
                max_size=6,
            ),
        ),
        min_size=1,
        max_size=5,
    ),
    st.sampled_from([2.0, 10.0, 25.0]),
)
def test_vadere_batched_interpolation_equals_per_agent(agents, fps):
    # Footsteps (duration, pause before, dx, dy) per agent; one np.interp per agent is the
    # reference for the single batched call.
    rows, expected = [], {}
    for pid, (t, steps) in enumerate(agents):
        x = y = 0.0
        knots_t, knots_x, knots_y = [], [], []
        for duration, pause, dx, dy in steps:
            t += pause
            rows.append((pid, t, t + duration, x, y, x + dx, y + dy))
            knots_t += [t, t + duration]
            knots_x += [x, x + dx]
            knots_y += [y, y + dy]
            t += duration
            x, y = x + dx, y + dy
        k = np.arange(np.ceil(knots_t[0] * fps - 1e-6), np.floor(knots_t[-1] * fps + 1e-6) + 1)
        q = np.clip(k / fps, knots_t[0], knots_t[-1])
        expected[pid] = (
            k,
            np.stack([np.interp(q, knots_t, knots_x), np.interp(q, knots_t, knots_y)], axis=1),
        )
    data = np.array(rows)
    order = np.lexsort((data[:, 1], data[:, 0]))
    data = data[order]
    ticks, ids, xy = vadere._grid_samples(
        data[:, 0], data[:, 1], data[:, 2], data[:, 3:5], data[:, 5:7], fps
    )
    for pid, (k, want) in expected.items():
        mine = ids == pid
        np.testing.assert_array_equal(ticks[mine], k)
        np.testing.assert_allclose(xy[mine], want, atol=1e-9)


@pytest.mark.parametrize(
    ("lines", "unit"),
    [
        ("#X,Y,Z: the agents coordinates (in metres)\n#V: speed (in m/s)\n", "m"),
        ("#X,Y,Z: the agents coordinates (in cm)\n#V: speed of the pedestrian (in m/s)\n", "cm"),
        ("#V: speed of the pedestrian (in m/s)\n", "m"),
        ("#unit: mm\n", "mm"),
        ("# id frame x/cm y/cm\n", "cm"),
    ],
)
def test_jpscore_unit_from_header(tmp_path, lines, unit):
    path = tmp_path / "u.txt"
    path.write_text(f"#framerate: 10\n{lines}1 0 100 200 0\n")
    tracks = jpscore.read(path)
    assert tracks.metadata["unit"] == unit
    assert tracks.dense().positions[0, 0, 0] == pytest.approx(100 * jpscore.UNITS[unit])


def test_jpscore_duplicate_in_second_part_names_that_file(tmp_path):
    shutil.copy(DATA / "jpscore_split.txt", tmp_path / "run.txt")
    lines = (DATA / "jpscore_split_1.txt").read_text().splitlines(keepends=True)
    lines.insert(16, lines[15])  # repeat the second data row (line 16) as line 17
    (tmp_path / "run_1.txt").write_text("".join(lines))
    with pytest.raises(
        LogError,
        match=r"^run_1\.txt:17: agent \d appears twice at tick 8 "
        r"\(also at line 16\)",
    ):
        jpscore.read(tmp_path / "run.txt")


@pytest.mark.parametrize(
    ("name", "format"),
    [
        ("jpscore_corridor.txt", "jpscore"),
        ("jpscore_petrack.txt", "jpscore"),
        ("vadere_corridor/postvis.traj", "vadere"),
        ("pedpy_corridor.csv", "pedpy"),
        ("pedpy_cm_spaces.txt", "pedpy"),
    ],
)
def test_read_log_detects_and_derives_actions(name, format):
    from replay.simlog import detect_format, read_log

    assert detect_format(DATA / name) == format
    tracks = read_log(DATA / name)
    assert tracks.format == format and tracks.actions_derived
    assert set(tracks.vocabulary) == {"idle", "walk", "run"}
    assert (tracks.dense().actions[tracks.dense().valid] >= 0).all()
    assert (tracks.dense().actions[~tracks.dense().valid] == -1).all()
