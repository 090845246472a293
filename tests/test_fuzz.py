"""Fuzz tests: mutated BVH files, native logs, JuPedSim files and scene files.

Each property feeds the reader (and what a command does next with its result: resample
a clip, schedule a log) an input made from a valid one by Hypothesis-chosen mutations:
extreme and malformed numbers in place of tokens, bytes replaced, lines dropped or
repeated, line breaks changed. It must succeed, or raise a ``ReplayError`` whose message
is one line, of bounded length, naming the file. Anything else (another exception, a
``MemoryError``, a traceback) fails.

``make test`` runs a bounded budget (``REPLAY_FUZZ_EXAMPLES``, default 30 per property);
``make fuzz`` runs thousands under an address-space cap and writes the counts of what
happened to ``REPLAY_FUZZ_REPORT`` (docs/reliability.md records the last long run).
"""

from __future__ import annotations

import collections
import json
import os
import sqlite3
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replay import limits
from replay.animation.catalog import load_catalog
from replay.animation.schedule import animate
from replay.errors import ReplayError
from replay.motion import clips, kinematics
from replay.motion.bvh import parse_bvh
from replay.scene import load_scene
from replay.simlog import read_log

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::RuntimeWarning")
ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenes" / "examples"
BUDGET = int(os.environ.get("REPLAY_FUZZ_EXAMPLES", "30"))
FUZZ = settings(
    max_examples=BUDGET,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
#: Longest message allowed: a place, an expectation and a few echoed 80-character bits.
MAX_MESSAGE = 600
OUTCOMES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)

# Tokens a file might hold in place of a number or a word.
EXTREME = st.sampled_from(
    [
        "0",
        "-0",
        "1e308",
        "-1e308",
        "1e-300",
        "1e309",
        "nan",
        "inf",
        "-inf",
        "99999999999999999999",
        "-99999999999999999999",
        "4611686018427387904",
        "1000000000",
        "1e9",
        "1e-9",
        "0x10",
        "1_000",
        "",
        "{",
        "}",
        ",",
        "x" * 5000,
        "é",
        "\x00",
        "\t",
        "#",
    ]
)


def outcome(target: str, name: str, run) -> None:
    """Run ``run()``; a ReplayError must be one line of bounded length naming ``name``."""
    try:
        run()
    except ReplayError as err:
        message = str(err)
        assert "\n" not in message and "\r" not in message, message[:300]
        assert len(message) <= MAX_MESSAGE, message[:300]
        assert name in message, message[:300]
        OUTCOMES[target][type(err).__name__] += 1
    else:
        OUTCOMES[target]["ok"] += 1


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    path = os.environ.get("REPLAY_FUZZ_REPORT")
    if path:
        counts = {t: dict(c) for t, c in sorted(OUTCOMES.items())}
        Path(path).write_text(json.dumps({"examples": BUDGET, "outcomes": counts}, indent=2))


@st.composite
def mutated(draw, text: str) -> str:
    """``text`` with a few tokens, bytes or lines changed."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["token", "token", "token", "line", "byte", "eol", "cut"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "token":
            words = lines[i].replace(",", " , ").split(" ")
            j = draw(st.integers(0, max(len(words) - 1, 0)))
            words[j] = draw(EXTREME)
            lines[i] = " ".join(words).replace(" , ", ",")
        elif kind == "line":
            action = draw(st.sampled_from(["drop", "repeat", "swap"]))
            if action == "drop" and len(lines) > 1:
                del lines[i]
            elif action == "repeat":
                lines.insert(i, lines[i])
            else:
                k = draw(st.integers(0, len(lines) - 1))
                lines[i], lines[k] = lines[k], lines[i]
        elif kind == "byte" and lines[i]:
            j = draw(st.integers(0, len(lines[i]) - 1))
            lines[i] = lines[i][:j] + draw(st.characters(codec="utf-8")) + lines[i][j + 1 :]
        elif kind == "eol":
            lines[i] = lines[i] + draw(st.sampled_from(["\r", "\r\n", ""]))
        elif kind == "cut":
            lines = lines[: i + 1]
            lines[i] = lines[i][: draw(st.integers(0, len(lines[i])))]
    return "\n".join(lines)


# ------------------------------------------------------------------------- BVH
BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftLeg
  {
    OFFSET 0.1 -0.5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
  JOINT RightLeg
  {
    OFFSET -0.1 -0.5 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0.9 0 0 0 0 10 0 0 -10 0 0
0 0.9 0.1 1 0 0 12 0 0 -12 0 0
0 0.9 0.2 2 0 0 14 0 0 -14 0 0
"""


@FUZZ
@given(text=mutated(BVH))
def test_fuzz_bvh(text):
    def run():
        clip = parse_bvh(text.encode("utf-8", "surrogatepass"), source="fuzz.bvh")
        clips.resample(clip, 30.0, source="fuzz.bvh")
        kinematics.rest_height(clip.skeleton)

    outcome("bvh", "fuzz.bvh", run)


# ----------------------------------------------------------------- native logs
def _small(path: Path, rows: int) -> str:
    lines = path.read_text().split("\n")
    header = [line for line in lines if line.startswith("#")]
    data = [line for line in lines if line and not line.startswith("#")]
    return "\n".join(header[:12] + data[: rows + 1]) + "\n"


NATIVE = {name: _small(EXAMPLES / f"{name}.rlog", 12) for name in ("grid", "network", "continuous")}


@pytest.fixture(scope="module")
def catalog():
    return load_catalog(ROOT / "assets" / "catalog.toml")


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory() as name:
        yield Path(name)


@FUZZ
@given(data=st.data(), kind=st.sampled_from(sorted(NATIVE)))
def test_fuzz_native_log(data, kind, folder, catalog):
    path = folder / "fuzz.rlog"
    path.write_bytes(data.draw(mutated(NATIVE[kind])).encode("utf-8", "surrogatepass"))

    def run():
        tracks = read_log(path, format="native")
        with limits.using(frames=20_000):  # a mutated tick may stretch the log: keep it quick
            animate(tracks, catalog)

    outcome(f"native {kind}", "fuzz.rlog", run)


# ------------------------------------------------------------------ JuPedSim
NUMBER = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["abc", "", "1e-9", "nan", b"\x00"]),
)


@FUZZ
@given(
    rows=st.lists(
        st.tuples(st.integers(0, 40), st.integers(1, 4), st.floats(-20, 20), st.floats(-20, 20)),
        min_size=1,
        max_size=30,
    ),
    edits=st.lists(
        st.tuples(st.integers(0, 29), st.integers(0, 3), NUMBER), min_size=0, max_size=3
    ),
    fps=st.sampled_from(["10", "25.0", "1e-9", "1e9", "0", "-1", "inf", "nan", "ten", ""]),
    version=st.sampled_from(["1", "2", "3", "4", "x"]),
    wkt=st.sampled_from(
        [
            "POLYGON ((-5 -5, 25 -5, 25 25, -5 25, -5 -5))",
            "POLYGON ((0 0, 1e300 0, 1e300 1e300, 0 0))",
            "POLYGON ((0 0, 1",
            "POINT (1 1)",
            "",
        ]
    ),
)
def test_fuzz_jupedsim(rows, edits, fps, version, wkt, folder, catalog):
    path = folder / "fuzz.sqlite"
    path.unlink(missing_ok=True)
    rows = [list(r) for r in rows]
    for i, col, value in edits:
        rows[i % len(rows)][col] = value
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE metadata(key TEXT, value TEXT)")
    con.executemany("INSERT INTO metadata VALUES (?, ?)", [("version", version), ("fps", fps)])
    con.execute("CREATE TABLE trajectory_data(frame, id, pos_x, pos_y)")
    con.executemany("INSERT INTO trajectory_data VALUES (?, ?, ?, ?)", rows)
    con.execute("CREATE TABLE geometry(hash INTEGER, wkt TEXT)")
    con.execute("INSERT INTO geometry VALUES (1, ?)", (wkt,))
    con.commit()
    con.close()

    def run():
        tracks = read_log(path, format="jupedsim")
        with limits.using(frames=20_000):
            animate(tracks, catalog)

    outcome("jupedsim", "fuzz.sqlite", run)


# --------------------------------------------------------------------- scenes
TABLES = {
    "animation": [
        "fps",
        "seed",
        "smoothing_s",
        "transition_s",
        "level_height_m",
        "variety",
        "foot_lock",
    ],
    "render": [
        "width_px",
        "height_px",
        "antialias",
        "quality",
        "start_s",
        "end_s",
        "background",
        "color",
    ],
    "camera": [
        "kind",
        "world_eye_m",
        "world_target_m",
        "agent",
        "yfov_deg",
        "distance_m",
        "orbit_period_s",
    ],
    "building": ["unit_m", "up", "wall_height_m", "obstacle_height_m", "mesh"],
    "thresholds": ["window_s", "walk_enter_m_s", "run_enter_m_s", "min_dwell_s"],
    "limits": ["frames", "fps", "pixels", "cells", "extent"],
}
TOML_VALUE = st.sampled_from(
    [
        "0",
        "-1",
        "1e9",
        "1e308",
        "1e-300",
        "inf",
        "-inf",
        "nan",
        "720.0",
        "641.5",
        "9223372036854775807",
        "true",
        '"fixed"',
        '"follow"',
        '"x"',
        '"' + "y" * 3000 + '"',
        "[1, 2, 3]",
        "[1, inf, 3]",
        "[]",
        "{}",
    ]
)


@FUZZ
@given(
    entries=st.lists(
        st.tuples(
            st.sampled_from(sorted(TABLES)),
            st.integers(0, 6),
            TOML_VALUE,
        ),
        max_size=6,
    ),
    top=st.sampled_from(["", "version = 2\n", "log_format = 3\n", "catalog = 'x.toml'\n"]),
)
def test_fuzz_scene(entries, top, folder):
    tables: dict = collections.defaultdict(dict)
    for table, key, value in entries:
        keys = TABLES[table]
        tables[table][keys[key % len(keys)]] = value
    text = f"log = '{EXAMPLES / 'continuous.rlog'}'\n{top}"
    text += "".join(
        f"[{t}]\n" + "".join(f"{k} = {v}\n" for k, v in kv.items()) for t, kv in tables.items()
    )
    path = folder / "fuzz.toml"
    path.write_text(text)
    outcome("scene", "fuzz.toml", lambda: load_scene(path))
