import json

import pytest
from conftest import ROOT

from replay.animation.schedule import AnimationOptions
from replay.cli import main
from replay.errors import LimitError, OptionError, ReplayError, SceneError
from replay.scene import (
    ASSETS,
    BuildingOptions,
    CameraOptions,
    RenderOptions,
    load_scene,
    scene_animation,
)

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_bare_log_uses_the_defaults():
    scene = load_scene(EXAMPLE)
    assert scene.log == EXAMPLE
    assert scene.catalog == ASSETS / "catalog.toml"
    assert scene.animation == AnimationOptions()


def test_scene_file_settings(tmp_path):
    path = write(
        tmp_path,
        f"""
log = "{EXAMPLE}"
catalog = "default"
[animation]
fps = 24
seed = 3
[actions]
hurry = "run"
""",
    )
    scene = load_scene(path)
    assert scene.animation.fps == 24 and scene.animation.seed == 3
    _tracks, catalog, anim = scene_animation(scene)
    assert catalog.resolve("hurry") == "run"
    assert anim.options.fps == 24


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("logg = 'x'", "unknown key\\(s\\) logg; known:"),
        ("catalog = 'x.toml'", 'expected log = "path/to/log", found no log key'),
        ("log = 'a'\nversion = 2", "scene version 2 unknown; this reader knows 1"),
        ("log = 'a'\n[animation]\nfsp = 3", "\\[animation\\] unknown key 'fsp'; known: fps"),
        ("log = 'a'\n[animation]\nfps = 'fast'", "\\[animation\\] fps must be a finite number"),
        ("log = 'a'\ncatalog = 3", "catalog must be a name \\(default, cmu\\) or a path"),
        ("log = 'a'\n[animation]\nfps = 0", "\\[animation\\] fps: expected a number > 0, got 0"),
        ("log = 'a'\n[camera]\nkind = 'drone'", "\\[camera\\] kind: expected one of overview"),
        (
            "log = 'a'\n[camera]\nyfov_deg = 0",
            "\\[camera\\] yfov_deg: expected degrees in \\(0, 180\\)",
        ),
        (
            "log = 'a'\n[camera]\nkind = 'orbit'\norbit_period_s = 0",
            "orbit_period_s: expected a number > 0, got 0",
        ),
        (
            "log = 'a'\n[camera]\nworld_eye_m = [1, 2]\nworld_target_m = [0, 0, 0]\nkind = 'fixed'",
            "world_eye_m: expected \\[x, y, z\\] in metres, got \\(1, 2\\)",
        ),
        ("log = 'a'\n[render]\nbackground = 'white'", "background: expected 3 numbers in 0..1"),
        (
            "log = 'a'\n[render]\nquality = 11",
            "^s.toml: \\[render\\] quality: expected a number in 1..10, got 11$",
        ),
        ("log = 'a'\n[building]\nup = 'x'", '\\[building\\] up: expected "y" or "z", got \'x\''),
        (
            "log = 'a'\n[building]\nopenings_from = 'all'",
            "\\[building\\] openings_from: expected one of auto",
        ),
        (
            "log = 'a'\n[building]\ncutaway_height_m = -1",
            "\\[building\\] cutaway_height_m: expected a number of metres >= 0, got -1",
        ),
        (
            "log = 'a'\n[[building.openings]]\nline = [[0, 0]]",
            "openings\\]\\] 1: line: expected 2 or more \\[x, y\\] points in metres, "
            "got \\[\\[0, 0\\]\\]",
        ),
        (
            "log = 'a'\n[[building.openings]]\npolygon = [[0, 0], [1, 0], [inf, 1]]",
            "openings\\]\\] 1: polygon: expected 3 or more \\[x, y\\] points in metres, got",
        ),
        (
            "log = 'a'\n[[building.openings]]\nwkt = 'LINESTRING (0 0, 1e309 1)'",
            "openings\\]\\] 1: wkt: expected finite coordinates, got 'LINESTRING",
        ),
        (
            "log = 'a'\n[[building.openings]]\nline = [[0, 0], [1, 0]]\n"
            "[[building.openings]]\nline = [[0, 0], [1, 0]]\nwkt = 'POINT (0 0)'",
            "openings\\]\\] 2: expected exactly one of line, polygon or wkt, got line, wkt",
        ),
        (
            "log = 'a'\n[[building.openings]]\nwkt = 'LINE (0 0'",
            "openings\\]\\] 1: expected WKT such as",
        ),
        ("log = 'a'\n[building]\nopenings = 3", "building.openings\\]\\]: expected tables"),
        ("log = 5", 'expected log = "path/to/log", found 5'),
        # Numbers are refused where they are read, naming the key.
        (
            "log = 'a'\n[animation]\nfps = inf",
            r"\[animation\] fps must be a finite number, got inf",
        ),
        (
            "log = 'a'\n[animation]\nsmoothing_s = nan",
            r"smoothing_s must be a finite number, got nan",
        ),
        (
            "log = 'a'\n[render]\nheight_px = 1e308",
            r"\[render\] height_px must be a whole number, got 1e\+308",
        ),
        ("log = 'a'\n[render]\nwidth_px = 641.5", r"\[render\] width_px must be a whole number"),
        (
            "log = 'a'\n[camera]\nkind = 'fixed'\n"
            "world_eye_m = [1, inf, 2]\nworld_target_m = [0, 0, 0]",
            "world_eye_m must be",
        ),
        (
            "log = 'a'\n[building]\nobstacle_height_m = 1e-300",
            r"\[building\] obstacle_height_m: expected at least 0\.001 m, got 1e-300",
        ),
        ("log = 'a'\n[building]\nunit_m = inf", r"\[building\] unit_m must be a finite number"),
        ("log = 'a'\nlimits = 3", r"\[limits\] must be a table"),
        ("log = [", "not valid TOML"),
    ],
)
def test_bad_scenes(tmp_path, text, message):
    with pytest.raises(SceneError, match=message):
        load_scene(write(tmp_path, text))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[animation]\nfps = 1e9",
            r"^s\.toml: \[animation\] fps: 1,000,000,000 fps; the limit is 10,000 fps "
            r"\(raise it with --limit fps=N\)$",
        ),
        (
            "[animation]\nsmoothing_s = 1e6",
            r"\[animation\] smoothing_s: 240,000,001 frames of smoothing kernel \(8 x 1,000,000 s "
            r"at 30 fps\); the limit is 1,000,000 frames",
        ),
        (
            "[render]\nwidth_px = 100000\nheight_px = 100000",
            r"\[render\] width_px x height_px: 40,000,000,000 pixels "
            r"\(100000 x 100000 at antialias 2\)",
        ),
        (
            "[building]\nwall_height_m = 1e300",
            r"\[building\] wall_height_m: 1e\+300 m; the limit is",
        ),
        ("[limits]\nframe = 3", r"s\.toml \[limits\]: unknown limit 'frame'; known: frames"),
        ("[limits]\nfps = -3", r"s\.toml \[limits\]: fps: expected a positive number, got -3"),
    ],
)
def test_sizes_past_the_limits_are_refused_where_read(tmp_path, text, message):
    with pytest.raises(LimitError, match=message):
        load_scene(write(tmp_path, f"log = 'a'\n{text}"))


def test_a_whole_float_is_taken_for_a_whole_number(tmp_path):
    scene = load_scene(write(tmp_path, "log = 'a'\n[render]\nwidth_px = 640.0\nheight_px = 360"))
    assert scene.render.width_px == 640 and isinstance(scene.render.width_px, int)


def test_a_scene_raises_its_own_limits_and_the_command_line_wins(tmp_path, capsys):
    text = f"log = '{EXAMPLE}'\n[animation]\nfps = 20000\n[limits]\nfps = 30000\nframes = 3e6\n"
    path = write(tmp_path, text)
    scene = load_scene(path)
    assert scene.animation.fps == 20000 and scene.limits == {"fps": 30000, "frames": 3e6}
    assert main(["metrics", str(path), "--limit", "fps=100"]) == 1
    err = capsys.readouterr().err
    assert "LimitError: s.toml: [animation] fps: 20,000 fps; the limit is 100 fps" in err


def test_building_mesh_path(tmp_path):
    path = write(tmp_path, f'log = "{EXAMPLE}"\n[building]\nmesh = "office.glb"\nunit_m = 0.01\n')
    scene = load_scene(path)
    assert scene.building.mesh == tmp_path / "office.glb" and scene.building.unit_m == 0.01


def test_scene_openings_add_to_or_replace_the_logs(tmp_path):
    import shapely

    text = f'''log = "{EXAMPLE}"
[building]
openings_from = "OPENINGS_FROM"
[[building.openings]]
line = [[0, 2], [0, 3]]
[[building.openings]]
polygon = [[4, 0], [5, 0], [5, 1]]
'''
    scene = load_scene(write(tmp_path, text.replace("OPENINGS_FROM", "none")))
    assert [g.geom_type for g in scene.building.openings] == ["LineString", "Polygon"]
    _tracks, _catalog, anim = scene_animation(scene)
    assert anim.openings.origin == ("scene", "scene")
    assert anim.openings.shapes[0].equals(shapely.LineString([(0, 2), (0, 3)]))
    scene = load_scene(write(tmp_path, text.replace("OPENINGS_FROM", "auto")))
    # The example records no exits: the door its agents leave by is inferred.
    assert scene_animation(scene)[2].openings.origin == ("inferred", "scene", "scene")


def test_unknown_motion_in_actions(tmp_path):
    path = write(tmp_path, f'log = "{EXAMPLE}"\n[actions]\nhurry = "sprint"\n')
    with pytest.raises(SceneError, match="hurry = 'sprint' names no motion; motions: walk"):
        scene_animation(load_scene(path))


@pytest.mark.slow
def test_cli_metrics_json_and_export(tmp_path, capsys):
    assert main(["metrics", str(EXAMPLE), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["agents"] == 5 and report["root_rms_m"] < 0.1
    assert main(["export", str(EXAMPLE), "--agent", "2", "-o", str(tmp_path / "a.bvh")]) == 0
    assert (tmp_path / "a.bvh").is_file()
    assert main(["export", str(EXAMPLE), "--all", "-o", str(tmp_path / "all")]) == 0
    assert len(list((tmp_path / "all").glob("agent_*.bvh"))) == 5


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["export", str(EXAMPLE), "--agent", "999", "-o", str(tmp_path / "a.bvh")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("replay: error: SceneError: no agent with id 999; the log has 5")
    assert len(err.strip().splitlines()) == 1
    assert main(["metrics", str(tmp_path / "missing.toml")]) == 1
    assert "no such file" in capsys.readouterr().err


@pytest.mark.parametrize(
    "name",
    ["grid.rlog", "network.rlog", "continuous.rlog", "jupedsim_bottleneck.sqlite", "../demo.rlog"],
)
def test_log_info_on_every_shipped_example(name, capsys):
    assert main(["log", "info", str(EXAMPLE.parent / name), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["agents"] > 0 and info["ticks"] > 1


# --- [log_options]: paths are the scene's, the command line's are the current folder's --

LOGS = ROOT / "tests" / "data" / "logs"


@pytest.fixture
def bus_station(tmp_path, monkeypatch):
    """A Vadere output whose scenario lives in another folder, named by a scene in a
    third; the current folder is a fourth."""
    import shutil

    (tmp_path / "files" / "output").mkdir(parents=True)
    (tmp_path / "files" / "scenarios").mkdir()
    (tmp_path / "scenes").mkdir()
    (tmp_path / "elsewhere").mkdir()
    shutil.copy(LOGS / "vadere_corridor" / "postvis.traj", tmp_path / "files" / "output")
    shutil.copy(
        LOGS / "vadere_corridor" / "corridor.scenario",
        tmp_path / "files" / "scenarios" / "bus_station.scenario",
    )
    monkeypatch.chdir(tmp_path / "elsewhere")
    return tmp_path


def test_log_option_paths_resolve_against_the_scene(bus_station):
    from replay.scene import load_tracks

    scene = write(
        bus_station / "scenes",
        'log = "../files/output/postvis.traj"\n[log_options]\n'
        'scenario = "../files/scenarios/bus_station.scenario"\nfps = 5\n',
    )
    tracks = load_tracks(load_scene(scene))
    assert len(tracks.geometry.obstacles) == 3 and tracks.metadata["fps"] == 5
    assert tracks.metadata["scenario"] == str(
        bus_station / "scenes" / "../files/scenarios/bus_station.scenario"
    )


def test_a_missing_scene_path_is_named_in_full(bus_station, capsys):
    scene = write(
        bus_station / "scenes",
        'log = "../files/output/postvis.traj"\n[log_options]\nscenario = "../files/bus.scenario"\n',
    )
    assert main(["metrics", str(scene)]) == 1
    full = (bus_station / "files" / "bus.scenario").resolve()
    assert capsys.readouterr().err == (
        f"replay: error: LogError: bus.scenario: cannot read the scenario file {full} "
        "(No such file or directory)\n"
    )


def test_command_line_paths_are_the_current_folders(bus_station, capsys):
    # -O overrides the scene's option, relative to where the command runs.
    import shutil

    shutil.copy(
        bus_station / "files" / "scenarios" / "bus_station.scenario", bus_station / "elsewhere"
    )
    scene = write(
        bus_station / "scenes",
        'log = "../files/output/postvis.traj"\n[log_options]\nscenario = "../files/bus.scenario"\n',
    )
    assert (
        main(
            [
                "log",
                "info",
                "--json",
                str(bus_station / "files" / "output" / "postvis.traj"),
                "-O",
                "scenario=bus_station.scenario",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["geometry"]["obstacles"] == 3
    # The scene's own scenario does not exist: only the override lets it read.
    assert main(["metrics", str(scene)]) == 1
    assert main(["metrics", str(scene), "-O", "scenario=bus_station.scenario", "--json"]) == 0


def test_only_path_options_are_resolved(tmp_path):
    from replay.simlog import path_options

    assert path_options("vadere") == {"scenario"} and path_options("jpscore") == {"geometry"}
    assert path_options() == {"scenario", "geometry"}
    scene = write(
        tmp_path,
        'log = "run.txt"\nlog_format = "jpscore"\n[log_options]\n'
        'geometry = "geo/corridor.xml"\nunit = "cm"\nparts = "run_*.txt"\n',
    )
    (tmp_path / "run.txt").write_text("")
    options = load_scene(scene).log_options
    assert options == {
        "geometry": tmp_path / "geo/corridor.xml",
        "unit": "cm",
        "parts": "run_*.txt",
    }


def test_overlay_table(tmp_path):
    text = (
        f'log = "{EXAMPLE}"\n[overlay]\nshow = ["time", "ids", "exits"]\nagents = [3, 5]\n'
        "trail_s = 2.5\ndensity = 'voronoi'\nfont_px = 14.0\n"
        "[overlay.plane_areas_m]\nqueue = [[0, 0], [1, 0], [1, 1], [0, 1]]\n"
    )
    overlay = load_scene(write(tmp_path, text)).overlay
    assert overlay.show == ("time", "ids", "exits") and overlay.agents == (3, 5)
    assert overlay.trail_s == 2.5 and overlay.density == "voronoi" and overlay.font_px == 14
    assert overlay.plane_areas_m == (("queue", ((0, 0), (1, 0), (1, 1), (0, 1))),)
    assert load_scene(EXAMPLE).overlay.show == ()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("show = ['idz']", r"\[overlay\] show: expected names from time, ids.*, got 'idz'$"),
        ("show = 'time'", r"\[overlay\] show: expected a list of names, got 'time'$"),
        ("agents = ['a']", r"\[overlay\] agents: expected a list of agent ids"),
        ("trail_s = 'long'", r"\[overlay\] trail_s must be a finite number, got 'long'$"),
        ("trail_s = -1", r"\[overlay\] trail_s: expected a number > 0, got -1$"),
        ("density_max_per_m2 = 0", r"\[overlay\] density_max_per_m2: expected a number > 0"),
        ("density = 'kde'", r"\[overlay\] density: expected one of classic, voronoi, got 'kde'"),
        (
            "plane_exits_m = [[[0, 0], [1, 0], [1, 1]]]",
            r"\[overlay\] plane_exits_m: exits are the scene's openings; declare each as "
            r"\[\[building.openings\]\] with polygon",
        ),
        (
            "plane_areas_m = [1]",
            r"\[overlay\] plane_areas_m: expected a table of name = \[\[x, y\], ...\]",
        ),
        (
            "plane_areas_m = {q = [[0, 0], [1, 'a'], [1, 1]]}",
            r"\[overlay\] plane_areas_m: area 'q': expected a polygon",
        ),
        ("colour = 1", r"\[overlay\] unknown key 'colour'; known: show, agents"),
        ("trail_seconds = 5", r"\[overlay\] unknown key 'trail_seconds'; known: .*trail_s"),
    ],
)
def test_bad_overlay_tables(tmp_path, text, message):
    with pytest.raises(SceneError, match=message):
        load_scene(write(tmp_path, f'log = "{EXAMPLE}"\n[overlay]\n{text}\n'))


@pytest.mark.parametrize(
    ("record", "kwargs", "message"),
    [
        (RenderOptions, {"width_px": 641}, r"^RenderOptions\.width_px: expected an even number"),
        (RenderOptions, {"quality": 0}, r"^RenderOptions\.quality: expected a number in 1\.\.10"),
        (RenderOptions, {"start_s": float("inf")}, r"^RenderOptions\.start_s: expected a finite"),
        (RenderOptions, {"backend": "vulkan"}, r"^RenderOptions\.backend: expected osmesa or egl"),
        (
            CameraOptions,
            {"kind": "follow"},
            r"^CameraOptions\.agent: a follow camera needs an agent id, got none$",
        ),
        (CameraOptions, {"kind": "fixed"}, r"^CameraOptions\.world_eye_m: a fixed camera needs"),
        (CameraOptions, {"distance_m": 0}, r"^CameraOptions\.distance_m: expected a number > 0"),
        (
            BuildingOptions,
            {"unit_m": -1},
            r"^BuildingOptions\.unit_m: expected a positive number, got -1$",
        ),
        (
            BuildingOptions,
            {"obstacle_height_m": 0},
            r"^BuildingOptions\.obstacle_height_m: expected",
        ),
    ],
)
def test_option_records_name_the_bad_field(record, kwargs, message):
    with pytest.raises(OptionError, match=message) as info:
        record(**kwargs)
    assert isinstance(info.value, ReplayError)
    assert info.value.record == record.__name__ and info.value.key in str(info.value)


def test_a_bad_threshold_in_a_scene_names_the_file_and_key(tmp_path):
    path = write(tmp_path, "log = 'a'\n[thresholds]\nrun_exit_m_s = 0.1\n")
    with pytest.raises(
        SceneError, match=r"^s\.toml: \[thresholds\] run_exit_m_s: expected more than walk_enter"
    ):
        load_scene(path)
