"""``replay log info`` and ``replay log convert``, through replay.cli.main and the script."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from replay.cli import main
from replay.simlog import LogWarning, read_log

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenes" / "examples"
DATA = ROOT / "tests" / "data" / "logs"
REQUIRED_KEYS = {
    "format",
    "agents",
    "ticks",
    "tick_seconds",
    "duration_seconds",
    "bounds",
    "actions",
}


def _info_json(capsys, path, *extra) -> dict:
    assert main(["log", "info", "--json", str(path), *extra]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def jupedsim_run(tmp_path_factory):
    from jupedsim_runs import run_scenario

    return run_scenario("room", tmp_path_factory.mktemp("jps"))


@pytest.mark.parametrize("name", ["grid", "network", "continuous"])
def test_info_json_on_each_example(capsys, name):
    info = _info_json(capsys, EXAMPLES / f"{name}.rlog")
    with warnings.catch_warnings():  # the network example's two levels: said by info
        warnings.simplefilter("ignore", LogWarning)
        tracks = read_log(EXAMPLES / f"{name}.rlog")
    assert REQUIRED_KEYS <= info.keys()
    assert info["format"] == "native"
    assert info["agents"] == tracks.n_agents and info["ticks"] == tracks.n_ticks
    assert info["tick_seconds"] == pytest.approx(np.diff(tracks.times).mean())
    assert info["duration_seconds"] == pytest.approx(tracks.times[-1] - tracks.times[0])
    pos = tracks.dense().positions[tracks.dense().valid]
    assert info["bounds"] == pytest.approx([*pos.min(0), *pos.max(0)])
    assert sum(info["actions"].values()) == tracks.dense().valid.sum()
    assert info["actions_derived"] == (name == "continuous")
    assert info["geometry"] is not None


def test_info_text_flags_derived_actions(capsys):
    assert main(["log", "info", str(EXAMPLES / "continuous.rlog")]) == 0
    out = capsys.readouterr().out
    assert "format:     native" in out and "agents:     5" in out
    assert "actions (derived from speed; the log has none):" in out
    assert "walkable area, 1 obstacle(s)" in out
    assert main(["log", "info", str(EXAMPLES / "grid.rlog")]) == 0
    out = capsys.readouterr().out
    assert "grid 16 x 10 cells of 0.4 m" in out and "derived" not in out


def test_info_on_a_real_jupedsim_run(capsys, jupedsim_run):
    info = _info_json(capsys, jupedsim_run.path)
    assert info["format"] == "jupedsim" and info["agents"] == jupedsim_run.agents
    assert info["tick_seconds"] == pytest.approx(1 / jupedsim_run.fps)
    assert info["geometry"]["walkable"] is True
    assert info["actions_derived"] and set(info["actions"]) <= {"idle", "walk", "run"}
    xmin, ymin, xmax, ymax = info["bounds"]
    assert 0 <= xmin < xmax <= 8 and 0 <= ymin < ymax <= 6


def test_convert_jupedsim_to_native_reads_back_equal(capsys, tmp_path, jupedsim_run):
    out = tmp_path / "room.rlog"
    assert main(["log", "convert", str(jupedsim_run.path), "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    original, again = read_log(jupedsim_run.path), read_log(out)
    assert again.format == "native" and again.actions_derived
    np.testing.assert_array_equal(again.times, original.times)
    np.testing.assert_array_equal(again.dense().positions, original.dense().positions)
    np.testing.assert_array_equal(again.dense().actions, original.dense().actions)
    assert again.geometry.walkable.equals(original.geometry.walkable)
    info = _info_json(capsys, out)
    assert info["agents"] == jupedsim_run.agents


def test_convert_refuses_to_overwrite(capsys, tmp_path):
    out = tmp_path / "out.rlog"
    out.write_text("keep me")
    assert main(["log", "convert", str(EXAMPLES / "grid.rlog"), "-o", str(out)]) == 1
    assert "out.rlog: exists; pass --force to replace it" in capsys.readouterr().err
    assert out.read_text() == "keep me"
    assert main(["log", "convert", str(EXAMPLES / "grid.rlog"), "-o", str(out), "--force"]) == 0
    assert out.read_text().startswith("# replay-log 1")
    assert main(["log", "convert", str(out), "-o", str(out), "--force"]) == 1
    assert "the output is an input file" in capsys.readouterr().err


def test_bad_log_is_one_line_and_exit_1(capsys):
    assert main(["log", "info", str(DATA / "native_unknown_node.rlog")]) == 1
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "Traceback" not in err
    assert err.startswith("replay: error: LogError: native_unknown_node.rlog:11: node 'kitchen'")


def test_warnings_are_printed_as_one_line_each(capsys):
    assert main(["log", "info", str(DATA / "native_truncated.rlog")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("replay: warning: native_truncated.rlog:10: file ends mid-line")
    assert len(err.strip().splitlines()) == 1


def test_format_override(capsys):
    assert main(["log", "info", "--format", "pedpy", str(EXAMPLES / "grid.rlog")]) == 1
    assert "replay: error: LogError: grid.rlog" in capsys.readouterr().err


@pytest.mark.slow
def test_installed_console_script(tmp_path):
    script = Path(sys.executable).parent / "replay"
    assert script.exists(), f"console script missing at {script}: run `pip install -e .`"
    done = subprocess.run(
        [str(script), "log", "info", "--json", str(EXAMPLES / "network.rlog")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info["agents"] == 3 and info["levels"] == [0, 1]
    done = subprocess.run(
        [str(script), "log", "info", str(tmp_path / "nope.rlog")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1 and "nope.rlog: no such file" in done.stderr


def test_reader_options_and_max_speed(capsys):
    no_fps = DATA / "pedpy_no_fps.csv"
    assert main(["log", "info", str(no_fps)]) == 1
    assert "no frame rate" in capsys.readouterr().err
    info = _info_json(capsys, no_fps, "-O", "fps=10")
    assert info["format"] == "pedpy" and info["tick_seconds"] == pytest.approx(0.1)
    assert main(["log", "info", str(no_fps), "-O", "fps"]) == 1
    assert "reader option 'fps': expected KEY=VALUE" in capsys.readouterr().err
    assert main(["log", "info", str(DATA / "native_teleport.rlog")]) == 0
    assert "replay: warning: native_teleport.rlog: 1 jump(s)" in capsys.readouterr().err
    assert main(["log", "info", str(DATA / "native_teleport.rlog"), "--max-speed", "60"]) == 0
    assert capsys.readouterr().err == ""
