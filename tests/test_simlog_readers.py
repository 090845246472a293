"""jpscore TXT, Vadere postvis.traj and PedPy-style CSV readers, on hand-made fixtures
in each simulator's documented format (tests/data/logs/, see docs/readers.md)."""

import re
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
        r"per second>' line in the header; add one or give the reader option fps "
        r"\(-O fps=16; fps = 16 under a scene's \[log_options\]\)$",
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
            r"^jpscore_missing_column\.txt: no column 'y' in the header; expected id, "
            r"frame, x, y \(found ID FR X Z A B ANGLE COLOR\); to name the fields in "
            r"file order, give the reader option columns",
        ),
        (
            "jpscore_short_line.txt",
            r"^jpscore_short_line\.txt:17: expected at least 5 fields, "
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
            r"'# fps: <frames per second>' or give the reader option fps \(-O fps=25; "
            r"fps = 25 under a scene's \[log_options\]\)$",
        ),
        (
            "pedpy_missing_column.csv",
            r"^pedpy_missing_column\.csv:2: no column 'y' in the "
            r"header; expected id, frame, x, y \(found id, frame, x, z\); to name the fields "
            r"in file order, give the reader option columns \(-O columns=id,frame,x,y",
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
    with pytest.warns(
        LogWarning,
        match=r"^postvis\.traj: no \.scenario file beside it in .+; drawn without obstacles; "
        r"give the reader option scenario \(-O scenario=PATH; scenario = \"PATH\" under a "
        r"scene's \[log_options\]\)$",
    ):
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
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        tracks = vadere.read(tmp_path / "postvis.traj")
    assert [str(w.message).split(";")[0] for w in caught] == [
        "postvis.traj:8: file ends mid-line (expected 8 fields, got 5)",
        f"postvis.traj: no .scenario file beside it in {tmp_path.resolve()}",
    ]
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
    _check_corridor(jpscore.read(path, geometry=DATA / "corridor_geometry.xml"))


def test_jpscore_geometry_named_in_the_header():
    geometry = jpscore.read(DATA / "jpscore_corridor.txt").geometry
    table = shapely.box(3.3, 0.2, 3.6, 0.5)
    assert geometry.walkable.equals(shapely.box(0, 0, 4, 4).difference(table))
    assert len(geometry.obstacles) == 1 and geometry.obstacles[0].equals(table)


def test_jpscore_geometry_missing_or_given(tmp_path):
    shutil.copy(DATA / "jpscore_corridor.txt", tmp_path / "run.txt")
    with pytest.warns(
        LogWarning,
        match=r"^run\.txt: the header names the geometry 'corridor_geometry\.xml', found "
        r"neither as given nor in the trajectory's folder .+; drawn without walls; give the "
        r"reader option geometry \(-O geometry=PATH; geometry = \"PATH\" under a scene's "
        r"\[log_options\]\)$",
    ):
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


# --- real-world layouts: headerless PeTrack text, glued headers, Vadere time steps ---


def _petrack_rows(n_agents=4, n_frames=40, fps=16.0, speed=1.3):
    """(id, frame, x, y, z) in centimetres, agent by agent as PeTrack exports: agents
    walking +x at ``speed`` m/s across a 6 m room, head height in z."""
    rows = []
    for a in range(1, n_agents + 1):
        for frame in range(n_frames):
            x = -300.0 + 100.0 * speed * frame / fps + 10.0 * a
            rows.append((a, frame, x, -150.0 + 80.0 * a, 170.0 + a))
    return rows


def _write_rows(path, rows, header=""):
    body = "".join(" ".join(f"{v:g}" for v in row) + "\n" for row in rows)
    path.write_text(header + body)
    return path


def test_headerless_petrack_text_needs_fps_and_says_cm(tmp_path):
    # PedPy's own notebook loads such a file with frame rate 16 and unit cm.
    path = _write_rows(tmp_path / "bottleneck.txt", _petrack_rows())
    assert jpscore.sniff(path, _head(path)) and not pedpy.sniff(path, _head(path))
    from replay.simlog import detect_format, read_log

    assert detect_format(path) == "jpscore"
    with pytest.raises(
        LogError,
        match=r"^bottleneck\.txt: no frame rate: neither a '#framerate:' line nor a column "
        r"header \(a bare id frame x y z table, as PeTrack and PedPy export\); give the "
        r"reader option fps \(-O fps=25; fps = 25 under a scene's \[log_options\]\)$",
    ):
        read_log(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        tracks = read_log(path, fps=16)
    assert [str(w.message) for w in caught] == [
        "bottleneck.txt: agents move at a median 130 m/s, 8.12 m between samples, over a "
        "site 346.9 m across, read as m: implausible for people; the unit is probably cm "
        "(1.3 m/s, 0.081 m a sample, a site 3.47 m across); give the reader option unit "
        '(-O unit=cm; unit = "cm" under a scene\'s [log_options]); jump check skipped'
    ]
    assert tracks.metadata["layout"] == "positional" and tracks.n_agents == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        metres = read_log(path, fps=16, unit="cm")
    np.testing.assert_allclose(metres.rows.xy, tracks.rows.xy / 100)
    assert metres.metadata["z_range"] == pytest.approx((1.71, 1.74))


def test_cm_read_as_metres_with_a_wrong_frame_rate_says_cm_from_the_steps(tmp_path):
    # fps far too low hides the speed (8 "m/s"), not the centimetre steps over a site of
    # hundreds of "metres".
    path = _write_rows(tmp_path / "slow.txt", _petrack_rows())
    from replay.simlog import read_log

    with pytest.warns(
        LogWarning, match=r"read as m: implausible for people; the unit is probably cm "
    ):
        read_log(path, fps=1)


def test_glued_header_line_is_read_as_the_file_it_names(tmp_path):
    shutil.copy(DATA / "corridor_geometry.xml", tmp_path / "corridor_geometry.xml")
    text = (DATA / "jpscore_corridor.txt").read_text()
    glued = text.replace("#geometry: corridor_geometry.xml\n", "#geometry: corridor_geometry.xml")
    assert "corridor_geometry.xml#sources:" in glued
    (tmp_path / "run.txt").write_text(glued)
    with pytest.warns(
        LogWarning,
        match=r"^run\.txt:4: two header lines glued into one \(no line break before the "
        r"second '#'\), read as two; read the geometry as 'corridor_geometry\.xml'$",
    ):
        tracks = jpscore.read(tmp_path / "run.txt")
    assert tracks.geometry is not None and tracks.metadata["geometry_read"].endswith(
        "corridor_geometry.xml"
    )
    _check_corridor(tracks)


def test_glued_column_header(tmp_path):
    path = tmp_path / "run.txt"
    path.write_text("#framerate: 10\n#X,Y,Z: coordinates in cm#ID\tFR\tX\tY\n1\t0\t50\t100\n")
    with pytest.warns(LogWarning, match=r"^run\.txt:2: two header lines glued"):
        tracks = jpscore.read(path)
    assert tracks.metadata["layout"] == "header" and tracks.metadata["unit"] == "cm"


def test_jpscore_several_storeys_warns_once(tmp_path):
    from replay.simlog import read_log

    path = tmp_path / "subway.txt"
    rows = "".join(
        f"{a}\t{f}\t{1 + 0.1 * f}\t{a}\t{0.0 if a < 3 else 6.0}\n"
        for f in range(10)
        for a in (1, 2, 3)
    )
    path.write_text(f"#framerate: 10\n#ID\tFR\tX\tY\tZ\n{rows}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        read_log(path)
    assert [str(w.message) for w in caught] == [
        "subway.txt: z runs from 0 to 6 m, more than a storey (2.5 m): a multi-storey log; "
        "multi-storey buildings are not drawn yet: it is drawn flattened onto one floor at "
        "ground level (z is not used), every floor's people and geometry on the one plan"
    ]
    flat = tmp_path / "ramp.txt"
    flat.write_text(path.read_text().replace("\t6.0\n", "\t1.2\n"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        assert read_log(flat).metadata["z_range"] == (0.0, 1.2)


def _vadere_steps(folder, *, sep=" ", scenario_step=0.4):
    """A Vadere per-time-step file (older output) beside a copy of the corridor scenario
    with ``simTimeStepLength`` set (None: without attributesSimulation)."""
    import json

    folder.mkdir(exist_ok=True)
    doc = json.loads((DATA / "vadere_corridor" / "corridor.scenario").read_text())
    if scenario_step is not None:
        doc["scenario"]["attributesSimulation"] = {"simTimeStepLength": scenario_step}
    (folder / "corridor.scenario").write_text(json.dumps(doc))
    names = ["timeStep", "pedestrianId", "x", "y", "targetId"]
    lines = [sep.join(names)]
    for step in range(1, 11):
        for ped in (1, 2):
            lines.append(sep.join(f"{v:g}" for v in (step, ped, 1 + 0.5 * step, 1.0 + ped, 4)))
    path = folder / "postvis.trajectories"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("sep", [" ", ";"])
def test_vadere_time_step_output(tmp_path, sep):
    path = _vadere_steps(tmp_path / "out", sep=sep)
    from replay.simlog import detect_format

    assert vadere.sniff(path, _head(path)) and detect_format(path) == "vadere"
    tracks = vadere.read(path)
    np.testing.assert_allclose(tracks.times, 0.4 * np.arange(1, 11))
    assert tracks.metadata["layout"] == "time steps" and tracks.metadata["fps"] == 2.5
    np.testing.assert_allclose(tracks.dense().positions[:, 0, 0], 1 + 0.5 * np.arange(1, 11))
    assert len(tracks.geometry.obstacles) == 3
    np.testing.assert_allclose(vadere.read(path, fps=10).times, 0.1 * np.arange(1, 11))


def test_vadere_time_step_output_without_a_step_length(tmp_path):
    path = _vadere_steps(tmp_path / "out", scenario_step=None)
    with pytest.raises(
        LogError,
        match=r"^postvis\.trajectories: no time step: per-time-step output needs the "
        r"scenario's attributesSimulation\.simTimeStepLength \(none found\) or the steps per "
        r"second; give the reader option fps \(-O fps=2\.5;",
    ):
        vadere.read(path)


def test_vadere_several_scenarios_beside_it(tmp_path):
    folder = tmp_path / "out"
    path = _vadere_steps(folder)
    shutil.copy(folder / "corridor.scenario", folder / "other.scenario")
    with pytest.warns(
        LogWarning,
        match=r"^postvis\.trajectories: 2 \.scenario files beside it \(corridor\.scenario, "
        r"other\.scenario\) in .+; drawn without obstacles; give the reader option scenario",
    ):
        tracks = vadere.read(path, fps=2.5)
    assert tracks.geometry is None
    picked = vadere.read(path, scenario=folder / "other.scenario")
    assert picked.metadata["scenario"].endswith("other.scenario")


def test_missing_scenario_or_geometry_names_the_full_path(tmp_path):
    missing = tmp_path / "nowhere" / "bus_station.scenario"
    with pytest.raises(
        LogError,
        match=rf"^bus_station\.scenario: cannot read the scenario file {re.escape(str(missing))} "
        r"\(No such file or directory\)$",
    ):
        vadere.read(DATA / "vadere_corridor" / "postvis.traj", scenario=missing)
    with pytest.raises(
        LogError,
        match=rf"^geo\.xml: cannot read the geometry file {re.escape(str(tmp_path / 'geo.xml'))}",
    ):
        jpscore.read(DATA / "jpscore_corridor.txt", geometry=tmp_path / "geo.xml")
