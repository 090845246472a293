"""Column aliases, the ``columns=`` option and the id/frame swap check
(replay.simlog.columns), through the text readers on files written here: ETH/UCY-style
``frame ped x y`` tables (frame first, with and without a header), PedPy exports with
other names, and a frame-first file forced through the jpscore reader."""

import numpy as np
import pytest

from replay.errors import LogError
from replay.simlog import LogWarning, detect_format, jpscore, pedpy, read_log
from replay.simlog.columns import parse_columns, role

FPS = 25.0


def _eth_rows(n_peds=6, n_samples=12, every=10):
    """(frame, ped, x, y) rows as ETH/UCY annotations hold them: frame first, a sample
    every ``every`` frames (2.5 Hz at 25 fps), sorted by frame; people spread over a
    plaza, walking +x at 1.2 m/s, ped k entering at sample k."""
    rows = []
    for sample in range(n_samples):
        frame = 780 + every * sample
        for ped in range(1, n_peds + 1):
            t = (sample - (ped - 1)) * every / FPS
            if t >= 0:
                rows.append((frame, ped, 2.0 + 1.2 * t + 3.1 * (ped % 3), 1.5 * ped))
    return rows


def _write(path, rows, header=""):
    body = "".join(f"{f:.1f}\t{p:.1f}\t{x:.4f}\t{y:.4f}\n" for f, p, x, y in rows)
    path.write_text(header + body)
    return path


def test_role_of_header_words():
    assert role("ID") == ("id", None) and role("FR") == ("frame", None)
    assert role("x/cm") == ("x", "cm") and role('"y [mm]"') == ("y", "mm")
    assert role("pedestrianId") == ("id", None) and role("timeStep") == ("frame", None)
    assert role("x-PID1") == ("x", None) and role("ped") == ("id", None)
    assert role("speed") == (None, None) and role("id:") == (None, None)


def test_parse_columns():
    assert parse_columns("frame,id,x,y", where="f") == {"frame": 0, "id": 1, "x": 2, "y": 3}
    assert parse_columns(["frame", "ped", "x", "", "y"], where="f") == {
        "frame": 0,
        "id": 1,
        "x": 2,
        "y": 4,
    }
    assert parse_columns("id,frame,x,y,z,speed", where="f")["z"] == 4
    with pytest.raises(LogError, match=r"^f: columns='frame,x,y' names no id; expected one name"):
        parse_columns("frame,x,y", where="f")
    with pytest.raises(LogError, match=r"^f: columns='id,frame,x,x,y' names x twice"):
        parse_columns("id,frame,x,x,y", where="f")
    with pytest.raises(LogError, match=r"^f: columns must name the fields in file order"):
        parse_columns(7, where="f")


def test_headerless_frame_first_file_is_refused_not_misread(tmp_path):
    # Detected as a bare table of numbers (read ID FR X Y by default): the motion says the
    # first two fields are the other way round, and the message says what to pass.
    path = _write(tmp_path / "eth.txt", _eth_rows())
    assert detect_format(path) == "jpscore"
    with pytest.raises(
        LogError,
        match=r"^eth\.txt: the first two fields do not read as ID FR: agents would jump "
        r"[0-9.]+ units a frame, against [0-9.]+ with the two swapped \(frame first, as "
        r"ETH/UCY files are\); if so, give the reader option columns "
        r"\(-O columns=frame,id,x,y;.*, or columns=id,frame,x,y to read it as it is$",
    ):
        read_log(path, fps=FPS, format="jpscore")


def test_frame_first_file_with_the_columns_option(tmp_path):
    rows = _eth_rows()
    path = _write(tmp_path / "eth.txt", rows)
    tracks = read_log(path, fps=FPS, columns="frame,id,x,y")
    assert tracks.agent_ids.tolist() == [1, 2, 3, 4, 5, 6]
    np.testing.assert_allclose(tracks.times, (780 + 10 * np.arange(12)) / FPS)
    first = tracks.dense().positions[0, 0]
    np.testing.assert_allclose(first, [2.0 + 3.1, 1.5])
    assert tracks.metadata["layout"] == "columns"
    # Read as it is on request: 12 "agents" (the frames), 6 "ticks" (the people), whose
    # "motion" the unit check then calls implausible.
    with pytest.warns(LogWarning, match=r"^eth\.txt: agents move at a median 75\.5 m/s"):
        as_is = read_log(path, fps=FPS, columns="id,frame,x,y")
    assert (as_is.n_agents, as_is.n_ticks) == (12, 6)


def test_frame_first_file_with_a_header_reads_by_its_names(tmp_path):
    # 'frame ped x y' (ETH/UCY conversions): a named header line, so a PedPy-style table.
    path = _write(tmp_path / "eth.csv", _eth_rows(), header="frame\tped\tx\ty\n")
    assert detect_format(path) == "pedpy"
    tracks = read_log(path, fps=FPS)
    assert tracks.agent_ids.tolist() == [1, 2, 3, 4, 5, 6] and tracks.n_ticks == 12
    # ... and as a '#' column line in front of numbers: the jpscore reader's aliases.
    path = _write(tmp_path / "eth.txt", _eth_rows(), header="#framerate: 25\n#frame ped x y\n")
    assert detect_format(path) == "jpscore"
    assert read_log(path).agent_ids.tolist() == [1, 2, 3, 4, 5, 6]


def test_pedpy_header_in_other_words_with_the_columns_option(tmp_path):
    path = tmp_path / "export.csv"
    path.write_text("# fps: 10\nwho,t,px,py\n7,0,0.5,1.0\n7,1,0.6,1.0\n8,1,2.0,2.0\n")
    with pytest.raises(LogError, match=r"^export\.csv:2: no column 'id' in the header"):
        pedpy.read(path)
    assert not pedpy.sniff(path, path.read_bytes())
    tracks = pedpy.read(path, columns="id,frame,x,y")
    assert tracks.agent_ids.tolist() == [7, 8]
    np.testing.assert_allclose(tracks.dense().positions[1], [[0.6, 1.0], [2.0, 2.0]])
    # A headerless CSV: the columns option says the first line is data.
    bare = tmp_path / "bare.csv"
    bare.write_text("0,7,0.5,1.0\n1,7,0.6,1.0\n1,8,2.0,2.0\n")
    tracks = read_log(bare, format="pedpy", fps=10, columns="frame,id,x,y")
    assert tracks.agent_ids.tolist() == [7, 8] and tracks.n_rows == 3


def test_pedpy_aliases(tmp_path):
    path = tmp_path / "aliases.csv"
    path.write_text("# fps: 10\nPedestrianId;Frame_Number;X [cm];Y [cm]\n1;0;50;100\n1;1;62;100\n")
    tracks = pedpy.read(path)
    assert tracks.metadata["unit"] == "cm"
    np.testing.assert_allclose(tracks.rows.xy, [[0.5, 1.0], [0.62, 1.0]])


def test_forcing_jpscore_with_named_columns_trusts_the_names(tmp_path):
    # A '#ID FR X Y' header is the file's own word: no swap check on it.
    path = tmp_path / "named.txt"
    path.write_text("#framerate: 10\n#ID FR X Y\n1 0 0.0 0.0\n1 1 0.1 0.0\n2 0 5.0 5.0\n")
    tracks = jpscore.read(path)
    assert tracks.metadata["layout"] == "header" and tracks.agent_ids.tolist() == [1, 2]
