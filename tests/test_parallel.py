"""replay.parallel: a render split into frame ranges on worker processes, one output.

Real spawned workers with their own OSMesa contexts, real MP4 and PNG files read back.
"""

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace

import imageio.v2 as imageio
import numpy as np
import psutil
import pytest
from conftest import ROOT, default_sigint, running_in_group

from replay.cli import main
from replay.errors import RenderError
from replay.parallel import plan_render, render
from replay.pipeline import SceneRenderer, with_overrides
from replay.render.segments import MIN_FRAMES
from replay.scene import load_scene

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"
# Every test but the first renders (GL); those that start processes of their own are slow.
SMALL = dict(width_px=160, height_px=90, antialias=1, backend="osmesa")


def scene(**values):
    return with_overrides(load_scene(EXAMPLE), **{**SMALL, **values})


def read_mp4(path):
    with imageio.get_reader(path, format="FFMPEG") as reader:
        return np.stack(list(reader.iter_data())), reader.get_meta_data()


def folder_bytes(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


class Frames:
    """A frame writer that keeps the frames."""

    def __init__(self):
        self.frames = []

    def write(self, frame):
        self.frames.append(frame.copy())


@pytest.mark.parametrize(("n", "segment"), [(1, 15), (2, 15), (14, 15), (15, 15), (29, 15)])
def test_ranges_cover_the_frames_in_whole_segments(n, segment):
    plan, _, _ = plan_render(
        scene(start_s=1.0, end_s=1.0 + (n - 1) / 30), "png", seconds=segment / 30
    )
    ranges = plan.ranges
    assert [f for r in ranges for f in r] == list(plan.frames) and len(plan.frames) == n
    assert all(len(r) == segment for r in ranges[:-1])
    # The tail joins the range before it: no segment shorter than x264's decoding delay.
    assert len(ranges) == 1 or segment <= len(ranges[-1]) < 2 * segment
    assert len(ranges[-1]) >= min(n, MIN_FRAMES)


@pytest.mark.gl
def test_a_frame_is_the_same_whatever_range_renders_it():
    s = scene(end_s=3.0)
    with SceneRenderer(s) as whole:
        reference = Frames()
        whole.render_to(reference, range(0, 60))
    with SceneRenderer(s) as part:  # a fresh worker, given ranges out of order
        for first, last in [(37, 52), (5, 20), (51, 60)]:
            got = Frames()
            part.render_to(got, range(first, last))
            for index, image in zip(range(first, last), got.frames, strict=True):
                assert np.array_equal(image, reference.frames[index]), f"frame {index}"


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """The single-process renders: an MP4 and a PNG folder of 2.5 s, ranges of 0.5 s."""
    out = tmp_path_factory.mktemp("single")
    s = scene(start_s=2.0, end_s=4.5)
    for kind, path in [("mp4", out / "one.mp4"), ("png", out / "one")]:
        plan, tracks, _ = plan_render(s, kind, seconds=0.5)
        assert render(plan, path, jobs=1, tracks=tracks) == 76
    return out


@pytest.mark.gl
@pytest.mark.slow
def test_two_jobs_write_what_one_job_writes(single, tmp_path):
    s = scene(start_s=2.0, end_s=4.5)
    plan, _, _ = plan_render(s, "mp4", seconds=0.5)
    assert len(plan.ranges) == 5
    assert render(plan, tmp_path / "two.mp4", jobs=2) == 76
    one, meta = read_mp4(single / "one.mp4")
    two, _ = read_mp4(tmp_path / "two.mp4")
    assert one.shape == (76, 90, 160, 3) and meta["fps"] == pytest.approx(30)
    assert np.array_equal(one, two), "MP4 frames identical after decoding"
    assert (single / "one.mp4").read_bytes() == (tmp_path / "two.mp4").read_bytes()

    plan, _, _ = plan_render(s, "png", seconds=0.5)
    assert render(plan, tmp_path / "two", jobs=2) == 76
    assert folder_bytes(single / "one") == folder_bytes(tmp_path / "two"), "PNG bytes identical"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two", "two.mp4"]


@pytest.mark.gl
@pytest.mark.slow
def test_the_video_holds_the_rendered_frames_in_order(single):
    """Lossy, so not equal: each decoded frame is nearest to its own rendered frame."""
    video, _ = read_mp4(single / "one.mp4")
    pngs = sorted((single / "one").iterdir())
    rendered = np.stack([imageio.imread(p) for p in pngs]).astype(np.float64)
    for i in range(0, 76, 5):
        error = np.abs(rendered - video[i]).mean(axis=(1, 2, 3))
        assert int(np.argmin(error)) == i and error[i] < 3.0, f"frame {i}"


@pytest.mark.gl
@pytest.mark.slow
def test_progress_counts_every_frame(tmp_path):
    plan, _, _ = plan_render(scene(end_s=1.0), "png", seconds=0.2)
    counted = []

    class Bar:
        def update(self, n):
            counted.append(n)

    assert render(plan, tmp_path / "frames", jobs=2, progress=Bar()) == 31
    assert sum(counted) == 31 and len(counted) > 5, "frame by frame, not range by range"


@pytest.mark.gl
@pytest.mark.slow
def test_a_worker_error_is_one_line_naming_the_range(tmp_path):
    broken = tmp_path / "building.obj"
    broken.write_text("v 0 0 0\nf 1 2 3\n")  # faces on vertices that do not exist
    s = scene(end_s=1.0)
    s = replace(s, building=replace(s.building, mesh=broken))
    out = tmp_path / "out"
    out.mkdir()
    plan, _, _ = plan_render(s, "mp4", seconds=0.2)
    with pytest.raises(RenderError, match=r"^frames \d+-\d+ \(\d+\.\d\d-\d+\.\d\d s\): ") as err:
        render(plan, out / "v.mp4", jobs=2)
    assert "\n" not in str(err.value) and "building.obj" in str(err.value)
    assert list(out.iterdir()) == [], "no output, no temporaries"


def _workers():
    """This process's spawned workers (not their ffmpeg, nor the resource tracker)."""
    return [p for p in psutil.Process().children() if "spawn_main" in " ".join(p.cmdline())]


@pytest.mark.gl
@pytest.mark.slow
def test_a_killed_worker_stops_the_render_cleanly(tmp_path):
    plan, _, _ = plan_render(scene(end_s=4.0), "mp4", seconds=0.2)
    killed = []

    class KillOne:
        def update(self, n):
            if not killed:
                victim = _workers()[-1]
                killed.append(victim.pid)
                os.kill(victim.pid, signal.SIGKILL)

    with pytest.raises(RenderError, match=r"^frames \d+-\d+ .*: a worker process stopped"):
        render(plan, tmp_path / "v.mp4", jobs=2, progress=KillOne())
    assert killed and list(tmp_path.iterdir()) == []
    _no_workers_left()


@pytest.mark.gl
@pytest.mark.slow
def test_ctrl_c_ends_the_workers_and_leaves_nothing(tmp_path):
    plan, _, _ = plan_render(scene(end_s=4.0), "png", seconds=0.2)
    sent = []

    class CtrlC:  # the signal reaches the main thread, wherever it waits
        def update(self, n):
            if not sent:
                sent.append(n)
                os.kill(os.getpid(), signal.SIGINT)

    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        render(plan, tmp_path / "frames", jobs=2, progress=CtrlC())
    assert sent and time.perf_counter() - start < 60
    assert list(tmp_path.iterdir()) == [], "the PNG folder it created is gone again"
    _no_workers_left()


@pytest.mark.gl
@pytest.mark.slow
def test_ctrl_c_in_a_terminal(tmp_path):
    """Ctrl-C signals the whole process group: client, workers and their ffmpeg."""
    out = tmp_path / "v.mp4"
    args = [sys.executable, "-m", "replay", "render", str(EXAMPLE), "-o", str(out)]
    args += ["--jobs", "2", "--width", "160", "--height", "90", "--antialias", "1"]
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + 120
        while not any(tmp_path.glob(".v.mp4.*.segments/0*.mp4")):  # segments arriving
            assert proc.poll() is None and time.monotonic() < deadline, "the render never began"
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    lines = err.decode().replace("\r", "\n").strip().splitlines()
    assert (
        proc.returncode == 130
        and lines[-1] == "replay: interrupted (SIGINT); no output was written"
    ), err.decode()
    assert "Traceback" not in err.decode()
    assert list(tmp_path.iterdir()) == []
    deadline = time.monotonic() + 10
    while left := [p.pid for p in psutil.process_iter() if running_in_group(p, proc.pid)]:
        assert time.monotonic() < deadline, f"left behind: {left}"
        time.sleep(0.1)


def _no_workers_left():
    deadline = time.monotonic() + 10
    while _workers():
        assert time.monotonic() < deadline, "worker processes left running"
        time.sleep(0.1)


@pytest.mark.gl
@pytest.mark.slow
def test_cli_jobs(tmp_path, capsys):
    out = tmp_path / "clip.mp4"
    args = ["render", str(EXAMPLE), "-o", str(out), "--end", "2.5", "--width", "160"]
    args += ["--height", "90", "--antialias", "1"]
    assert main([*args, "--jobs", "2"]) == 0
    assert "76 frames at 30 fps, 160x90" in capsys.readouterr().out
    assert read_mp4(out)[0].shape == (76, 90, 160, 3)
    with pytest.raises(SystemExit):
        main([*args, "--jobs", "0"])
    assert "--jobs: expected a whole number >= 1, got '0'" in capsys.readouterr().err


@pytest.mark.gl
@pytest.mark.slow
def test_the_progress_thread_does_not_outlive_the_render(tmp_path):
    before = threading.active_count()
    plan, _, _ = plan_render(scene(end_s=0.5), "png", seconds=0.2)

    class Bar:
        def update(self, n):
            pass

    render(plan, tmp_path / "f", jobs=2, progress=Bar())
    assert threading.active_count() <= before + 1  # concurrent.futures may keep one


@pytest.mark.gl
@pytest.mark.slow
def test_overlays_are_drawn_by_the_workers_too(tmp_path):
    """The scene's [overlay] travels with the plan: two workers draw the trails and
    labels a single `replay frame` draws at the same times (PNG frames compared)."""
    from replay.render.overlay import OverlayOptions
    from replay.render.snapshot import read_png

    s = replace(scene(start_s=5.0, end_s=6.0), overlay=OverlayOptions(show=("ids", "trails")))
    plan, _, _ = plan_render(s, "png", seconds=0.5)
    assert len(plan.ranges) == 2
    assert render(plan, tmp_path / "two", jobs=2) == 31
    with SceneRenderer(s) as r:
        for k in (0, 15, 30):  # the first frame of each range, and the last
            index = r.frame_index(5.0 + k / 30)
            frame = read_png(tmp_path / "two" / f"frame_{k:05d}.png")
            assert np.array_equal(frame, r.frame(index)), k
            r.overlay = OverlayOptions()
            assert not np.array_equal(frame, r.frame(index)), "the overlays were drawn"
            r.overlay = s.overlay
