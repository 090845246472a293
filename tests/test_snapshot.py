"""Snapshot comparison: one agent missing or a metre out of place fails, the same frame
from another GL backend passes, at 640x360 and 1280x720 (OSMesa; EGL in a subprocess,
as a backend is chosen before OpenGL is imported)."""

import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import ROOT

from replay.pipeline import SceneRenderer, with_overrides
from replay.render.snapshot import MIN_REGION_PX, check, compare, golden_name, region_limit
from replay.scene import load_scene, load_tracks

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"
TIME = 4.0


def test_scattered_pixels_pass_and_a_solid_region_fails():
    golden = np.full((360, 640, 3), 200, np.uint8)
    noisy = golden.copy()
    rng = np.random.default_rng(0)
    noisy[rng.integers(0, 360, 60), rng.integers(0, 640, 60)] = 0  # 60 lone pixels
    d = compare(noisy, golden)
    assert d.region <= 2 and d.share > 0
    blob = golden.copy()
    blob[100:106, 200:205] = 0  # 30 pixels in one place
    d = compare(blob, golden)
    assert d.region == 30 and d.largest[103, 202] and not d.largest[0, 0]
    assert region_limit(640 * 360) == 23 and region_limit(10) == MIN_REGION_PX


def edited(tracks, agent, *, shift=None):
    rows = tracks.rows
    mine = rows.agent == agent
    if shift is None:
        return replace(tracks, rows=rows.take(~mine))
    xy = rows.xy.copy()
    xy[mine] += shift
    return replace(tracks, rows=replace(rows, xy=xy))


def frame(scene, tracks=None):
    with SceneRenderer(scene, tracks=tracks) as r:
        return r.frame(r.frame_index(TIME))


def egl_golden(folder, width, height):
    """The golden image written by ``replay snapshot --backend egl`` in a subprocess."""
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    args = ["snapshot", str(EXAMPLE), "--times", str(TIME), "--golden", str(folder), "--update"]
    size = ["--width", str(width), "--height", str(height), "--backend", "egl"]
    run = subprocess.run(
        [sys.executable, "-m", "replay", *args, *size], env=env, capture_output=True, text=True
    )
    if run.returncode != 0:
        message = f"EGL backend unavailable: {run.stderr.strip()[-300:]}"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return folder / golden_name(TIME)


@pytest.mark.gl  # renders, in this process and in the replay snapshot it starts
@pytest.mark.slow
@pytest.mark.parametrize(("width", "height"), [(640, 360), (1280, 720)])
def test_the_four_cases(tmp_path, width, height):
    scene = with_overrides(load_scene(EXAMPLE), width_px=width, height_px=height, backend="osmesa")
    tracks = load_tracks(scene)
    golden = tmp_path / golden_name(TIME)
    image = frame(scene)
    assert check(image, golden, update=True).ok
    # Identical: the same frame again.
    verdict = check(frame(scene), golden)
    assert verdict.ok and verdict.share == 0 and "largest region 0 px" in verdict.message
    # One agent missing, or moved 1 m: the agent present at TIME nearest the crowd's middle.
    tick = int(np.argmin(np.abs(tracks.times - TIME)))
    lo, hi = tracks.tick_starts[tick], tracks.tick_starts[tick + 1]
    xy, who = tracks.rows.xy[lo:hi], tracks.rows.agent[lo:hi]
    agent = int(who[np.argmin(np.linalg.norm(xy - xy.mean(axis=0), axis=1))])
    for case in (edited(tracks, agent), edited(tracks, agent, shift=(1.0, 0.0))):
        verdict = check(frame(scene, case), golden)
        assert not verdict.ok and "MISMATCH" in verdict.message, verdict.message
        assert verdict.region > region_limit(width * height)
        assert golden.with_name(golden.stem + ".diff.png").is_file()
    # Another backend's golden image of the same frame passes.
    egl = egl_golden(tmp_path / "egl", width, height)
    verdict = check(image, egl)
    assert verdict.ok, verdict.message
