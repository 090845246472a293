"""replay.explain and ``replay explain``: a stopped agent next to another, with an exit."""

import json

import imageio.v3 as iio
import numpy as np
import pytest
import shapely

from replay.animation.catalog import load_catalog
from replay.animation.schedule import animate
from replay.cli import main
from replay.errors import SceneError
from replay.explain import agent_timeline, as_text, explain, plot_timeline
from replay.scene import ASSETS
from replay.simlog import read_log, write_native
from replay.simlog.exits import openings
from replay.simlog.tracks import Tracks

DT = 0.1
EXIT = np.array([[10.0, -1.0], [11.0, -1.0], [11.0, 1.0], [10.0, 1.0]])


def stop_and_wait() -> Tracks:
    """Agent 7 walks +x at 1.2 m/s for 3 s, then stands at x = 3.6 for 4 s; agent 8
    stands 0.5 m beside where 7 stops; agent 9 stands far away."""
    t = np.arange(71) * DT
    x = np.minimum(t, 3.0) * 1.2
    seven = np.stack([x, np.zeros_like(x)], axis=-1)
    eight = np.tile([3.6, 0.5], (t.size, 1))
    nine = np.tile([0.0, 8.0], (t.size, 1))
    positions = np.stack([seven, eight, nine], axis=1)
    return Tracks.from_dense(
        np.array([7, 8, 9]), t, positions, np.ones((t.size, 3), bool), source="stop.rlog"
    )


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("explain") / "stop.rlog"
    write_native(path, stop_and_wait())
    return path


@pytest.fixture(scope="module")
def anim(log):
    return animate(read_log(log), load_catalog(ASSETS / "catalog.toml"))


@pytest.fixture(scope="module")
def anim_with_exit(log):
    """The same log with one opening, the exit area: the exits the walls open at are
    the animation's own (``Animation.openings``), and explain measures to them."""
    tracks = read_log(log)
    door = openings(tracks, source="none", extra=[shapely.Polygon(EXIT)])
    return animate(tracks, load_catalog(ASSETS / "catalog.toml"), openings=door)


def test_a_stopped_agent_is_idle_for_the_reason_the_rule_gives(anim_with_exit):
    report = explain(anim_with_exit, 7, 6.0)
    log, an = report["log"], report["animator"]
    assert log["action"] == "idle" and log["action_derived"]
    assert log["speed_m_s"] < 0.05
    assert log["why"].startswith("idle: speed 0.00 m/s below walk_enter_m_s = 0.3 for ")
    # Idle from when the window speed fell below walk_exit, about 3 s in: held ~2.5-3 s.
    assert 2.3 <= log["action_held_s"] <= 3.1
    assert log["neighbours"] == [{"agent": 8, "distance_m": 0.5}]
    assert log["nearest_exit_m"] == pytest.approx(10.0 - 3.6)
    assert log["nearest_exit_origin"] == "scene"
    assert an["state"] == "locomotion" and "100% idle" in an["why"]
    assert an["clips"][0]["clip"] == "idle" and an["clips"][0]["weight"] == pytest.approx(1.0)
    assert an["path_error_m"] < 0.1 and an["ground_penetration_m"] < 0.02
    assert {f["joint"] for f in an["feet"]} == {"LeftToeBase", "RightToeBase"}
    text = as_text(report)
    assert "agent 7 at t = 6 s" in text and "1 within 1 m: 8 (0.50 m)" in text
    assert "6.40 m to the nearest (scene)" in text
    assert len(text.splitlines()) <= 24  # one screen


def test_a_walking_agent_walks_with_its_gait_weights(anim):
    report = explain(anim, 7, 1.5)
    assert report["log"]["action"] == "walk"
    assert report["log"]["why"].startswith("walk: speed 1.20 m/s between walk_exit_m_s = 0.15")
    assert report["log"]["nearest_exit_m"] is None and report["log"]["neighbours"] == []
    clips = {c["clip"]: c["weight"] for c in report["animator"]["clips"]}
    assert clips.get("walk", 0) > 0.5 and sum(clips.values()) == pytest.approx(1.0, abs=0.01)
    assert 0 <= report["animator"]["gait_phase"] < 1
    assert report["animator"]["heading_deg"] == pytest.approx(90.0, abs=3)  # +x


def test_timeline_covers_the_life_and_plots(anim, tmp_path):
    tl = agent_timeline(anim, 7)
    assert tl["times"][0] <= 0.0 + 1e-9 and tl["times"][-1] >= 7.0 - 1e-9
    assert set(tl["action"]) == {"walk", "idle"} and set(tl["state"]) == {"locomotion"}
    late = tl["row_times"] > 4.0
    early = tl["row_times"] < 2.0
    assert (tl["neighbours"][late] == 1).all() and (tl["neighbours"][early] == 0).all()
    assert np.nanmax(tl["path_error"]) < 0.15
    out = tmp_path / "tl.png"
    plot_timeline(tl, 6.0, out)
    image = iio.imread(out)
    assert image.shape[0] > 300 and image.shape[1] > 500 and image.std() > 10


def test_unknown_agent_and_time_are_one_line_errors(anim, log, capsys):
    with pytest.raises(SceneError, match=r"no agent with id 99; the log has 3 agents: 7, 8, 9$"):
        explain(anim, 99, 1.0)
    assert main(["explain", str(log), "--agent", "7", "--time", "99"]) == 1
    err = capsys.readouterr().err
    assert "time 99 s is outside the log" in err and len(err.strip().splitlines()) == 1


def test_cli_json_and_plot(log, tmp_path, capsys):
    out = tmp_path / "timeline.png"
    assert main(["explain", str(log), "--agent", "7", "--time", "6", "--json", "-o", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["log"]["action"] == "idle" and report["timeline_png"] == str(out)
    assert out.is_file()
    assert main(["explain", str(log), "--agent", "7", "--time", "6", "-o", str(out)]) == 1
    assert "exists; pass --force" in capsys.readouterr().err


def test_cli_measures_to_the_scenes_openings(log, tmp_path, capsys):
    """The nearest exit of ``replay explain`` is one of the openings the scene's walls
    are opened at: its [[building.openings]] here (the log records none)."""
    scene = tmp_path / "stop.toml"
    polygon = ", ".join(f"[{x}, {y}]" for x, y in EXIT)
    scene.write_text(
        f'log = "{log}"\n[[building.openings]]\npolygon = [{polygon}]\n', encoding="utf-8"
    )
    assert main(["explain", str(scene), "--agent", "7", "--time", "6", "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)["log"]
    assert facts["nearest_exit_m"] == pytest.approx(6.4) and facts["nearest_exit_origin"] == "scene"
