"""End to end: a scene to frames, video and golden-image snapshots (OSMesa, headless)."""

import os

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import ROOT

from replay.cli import main
from replay.pipeline import HIDDEN, SceneRenderer, with_overrides
from replay.render.snapshot import check, golden_name, read_png
from replay.scene import load_scene

pytestmark = pytest.mark.gl  # every test here draws with a headless GL context

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"
GOLDEN = ROOT / "tests" / "golden"
SMALL = ["--width", "320", "--height", "180", "--antialias", "1"]


@pytest.fixture(scope="module")
def renderer():
    scene = with_overrides(
        load_scene(EXAMPLE), width_px=320, height_px=180, antialias=1, backend="osmesa"
    )
    with SceneRenderer(scene) as r:
        yield r


def test_frames_show_moving_people(renderer):
    a = renderer.frame(renderer.frame_index(4.0))
    b = renderer.frame(renderer.frame_index(6.0))
    assert a.shape == (180, 320, 3) and a.dtype == np.uint8
    changed = np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 40
    # People moved between the frames; the building did not.
    assert 0.0005 < changed.mean() < 0.05
    # Rendering a frame again gives the same pixels (on one backend).
    assert np.array_equal(a, renderer.frame(renderer.frame_index(4.0)))


def test_absent_agents_are_not_drawn(renderer):
    anim = renderer.animation
    valid = anim.window().valid  # a small log: every frame at once
    index = int(np.flatnonzero((~valid).any(axis=1) & valid.any(axis=1))[0])
    vertices, _, slots = renderer.skinned(index)
    present = anim.window([index]).agents[anim.window([index]).valid[0]]
    shown = np.isin(slots, present)
    assert shown.sum() == present.size and present.size < anim.agent_ids.size
    assert np.all(vertices[~shown] == HIDDEN)  # collapsed to a point below the floor
    assert np.all(vertices[shown][..., 1] > HIDDEN[1] + 10)
    assert renderer.capacity <= anim.agent_ids.size  # slots for those present at once


@pytest.mark.parametrize("kind", ["top_down", "orbit", "follow", "first_person"])
def test_cameras(kind):
    scene = with_overrides(
        load_scene(EXAMPLE), width_px=160, height_px=90, antialias=1, kind=kind, agent=1
    )
    with SceneRenderer(scene) as r:
        image = r.frame(r.frame_index(5.0))
    assert image.std() > 3  # something is in view, not a blank image


@pytest.mark.slow
def test_render_cli_writes_a_real_mp4(tmp_path, capsys):
    out = tmp_path / "clip.mp4"
    assert main(["render", str(EXAMPLE), "-o", str(out), "--end", "1.0", *SMALL]) == 0
    frames = iio.imread(out, index=None)
    assert frames.shape == (31, 180, 320, 3)  # 0 .. 1 s at 30 fps
    assert "31 frames at 30 fps" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]


@pytest.mark.slow
def test_render_cli_png_folder_and_frame(tmp_path):
    assert (
        main(
            [
                "render",
                str(EXAMPLE),
                "-o",
                f"{tmp_path}/frames/",
                "--start",
                "2",
                "--end",
                "2.2",
                *SMALL,
            ]
        )
        == 0
    )
    assert len(list((tmp_path / "frames").glob("*.png"))) == 7
    assert main(["frame", str(EXAMPLE), "--time", "3", "-o", str(tmp_path / "f.png"), *SMALL]) == 0
    assert read_png(tmp_path / "f.png").shape == (180, 320, 3)


@pytest.mark.slow
def test_snapshot_catches_a_moved_agent(tmp_path, capsys):
    golden = tmp_path / "golden"
    args = ["snapshot", str(EXAMPLE), "--golden", str(golden), *SMALL]
    assert main([*args, "--times", "4,6", "--update"]) == 0
    assert main([*args, "--times", "4,6"]) == 0
    assert capsys.readouterr().out.count(": ok") == 2
    # The frame 0.5 s later has every agent elsewhere: it must not pass as t = 4.
    (golden / golden_name(4.5)).write_bytes((golden / golden_name(4.0)).read_bytes())
    assert main([*args, "--times", "4.5"]) == 1
    out = capsys.readouterr().out
    assert "MISMATCH" in out and (golden / (golden_name(4.5)[:-4] + ".diff.png")).is_file()
    assert main([*args, "--times", "9"]) == 1
    assert "no golden image" in capsys.readouterr().out


@pytest.mark.parametrize("time", [3.0, 7.5])
def test_golden_frames(renderer, time):
    """The project's own golden images (OSMesa, Mesa llvmpipe); REPLAY_UPDATE_GOLDEN=1
    rewrites them. A mismatch leaves a .diff.png beside the golden file."""
    path = GOLDEN / f"continuous_{golden_name(time)}"
    image = renderer.frame(renderer.frame_index(time))
    verdict = check(image, path, update=bool(os.environ.get("REPLAY_UPDATE_GOLDEN")))
    assert verdict.ok, verdict.message


@pytest.mark.slow
def test_cli_output_errors_are_one_line(tmp_path, capsys):
    missing = tmp_path / "no" / "such"
    assert main(["frame", str(EXAMPLE), "--time", "3", "-o", str(missing / "f.png"), *SMALL]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("replay: error: OutputError: f.png: folder") and "does not exist" in err
    assert len(err.splitlines()) == 1
    assert main(["render", str(EXAMPLE), "-o", str(missing / "v.mp4"), *SMALL]) == 1
    assert "v.mp4: folder" in capsys.readouterr().err
    assert main(["render", str(EXAMPLE), "-o", str(tmp_path / "v.avi"), *SMALL]) == 1
    assert "unknown output type '.avi'" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_refuses_to_replace_files_and_checks_times(tmp_path, capsys):
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"not yours")
    assert main(["frame", str(EXAMPLE), "--time", "3", "-o", str(mine), *SMALL]) == 1
    assert "exists; pass --force" in capsys.readouterr().err
    assert mine.read_bytes() == b"not yours"
    assert main(["frame", str(EXAMPLE), "--time", "3", "-o", str(mine), "--force", *SMALL]) == 0
    assert (
        main(["frame", str(EXAMPLE), "--time", "100", "-o", str(tmp_path / "f.png"), *SMALL]) == 1
    )
    assert "outside the log, which runs from 0 to" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: "expected a finite number, got 'nan'"
        main(["frame", str(EXAMPLE), "--time", "nan", "-o", str(tmp_path / "f.png"), *SMALL])
    assert "--time: expected a finite number, got 'nan'" in capsys.readouterr().err
    assert (
        main(
            [
                "frame",
                str(EXAMPLE),
                "--time",
                "3",
                "--fps",
                "0",
                "-o",
                str(tmp_path / "f.png"),
                *SMALL,
            ]
        )
        == 1
    )
    assert "SceneError: --fps: expected a number > 0, got 0.0" in capsys.readouterr().err
    assert (
        main(
            [
                "frame",
                str(EXAMPLE),
                "--time",
                "3",
                "-o",
                str(tmp_path / "f.png"),
                *SMALL,
                "--width",
                "161",
            ]
        )
        == 1
    )
    assert "SceneError: --width: expected an even number of pixels >= 2" in capsys.readouterr().err
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "notes.txt").write_text("keep")
    assert main(["render", str(EXAMPLE), "-o", f"{frames}/", "--end", "0.1", *SMALL]) == 1
    assert "folder is not empty" in capsys.readouterr().err
    assert main(["export", str(EXAMPLE), "--agent", "2", "-o", str(mine)]) == 1
    assert "exists; pass --force" in capsys.readouterr().err


def test_snapshot_options_are_checked(tmp_path, capsys):
    args = ["snapshot", str(EXAMPLE), "--times", "3", *SMALL]
    assert main([*args, "--golden", str(tmp_path / "g"), "--tolerance", "2"]) == 1
    assert "--tolerance: expected a share of pixels in 0..1" in capsys.readouterr().err
    assert main([*args, "--golden", str(tmp_path / "none")]) == 1
    assert not (tmp_path / "none").exists()  # comparing creates nothing


@pytest.mark.parametrize(
    ("color", "skinning"), [("action", "linear"), ("speed", "linear"), ("id", "dual_quaternion")]
)
def test_colour_modes_and_dual_quaternion_skinning(color, skinning):
    base = with_overrides(load_scene(EXAMPLE), width_px=160, height_px=90, antialias=1)
    scene = with_overrides(base, color=color, skinning=skinning)
    with SceneRenderer(base) as r:
        plain = r.frame(r.frame_index(5.0))
    with SceneRenderer(scene) as r:
        image = r.frame(r.frame_index(5.0))
    assert image.shape == plain.shape and image.std() > 3
    if color != "id":  # other shirt colours: the same people, other pixels
        assert np.abs(image.astype(int) - plain.astype(int)).max() > 40
