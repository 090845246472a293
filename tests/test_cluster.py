"""replay.cluster: a render's ranges on a real Dask LocalCluster of 2 worker processes."""

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import psutil
import pytest
from conftest import ROOT, default_sigint, running_in_group
from distributed import Client, LocalCluster

from replay import cluster as cluster_module
from replay.cli import main
from replay.cluster import render_on_dask, shipped_inputs
from replay.errors import RenderError
from replay.parallel import plan_render, render
from replay.pipeline import with_overrides
from replay.scene import load_scene

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"
# Dask clusters of worker processes that render: every test is gl and slow.
pytestmark = [pytest.mark.gl, pytest.mark.slow]
SMALL = dict(width_px=160, height_px=90, antialias=1, backend="osmesa")


def scene(**values):
    return with_overrides(load_scene(EXAMPLE), **{**SMALL, **values})


@pytest.fixture(scope="module")
def dask():
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        yield cluster, client


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One process's render of 3 s (ranges of 0.25 s) and of its first second as PNGs."""
    out = tmp_path_factory.mktemp("reference")
    plan, tracks, _ = plan_render(scene(end_s=3.0), "mp4", seconds=0.25)
    render(plan, out / "one.mp4", jobs=1, tracks=tracks)
    plan, tracks, _ = plan_render(scene(end_s=1.0), "png", seconds=0.25)
    render(plan, out / "one", jobs=1, tracks=tracks)
    return out


def folder_bytes(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


@pytest.mark.parametrize("ship", [True, False], ids=["shipped inputs", "paths"])
def test_dask_writes_what_one_process_writes(dask, reference, tmp_path, ship):
    cluster, _ = dask
    counted = []

    class Bar:
        def update(self, n):
            counted.append(n)

    plan, tracks, catalog = plan_render(scene(end_s=3.0), "mp4", seconds=0.25)
    inputs = shipped_inputs(plan, tracks, catalog) if ship else None
    n = render_on_dask(
        plan, tmp_path / "v.mp4", address=cluster.scheduler_address, inputs=inputs, progress=Bar()
    )
    assert n == 91 and sum(counted) == 91 and len(counted) == len(plan.ranges)
    assert (tmp_path / "v.mp4").read_bytes() == (reference / "one.mp4").read_bytes()

    plan, tracks, catalog = plan_render(scene(end_s=1.0), "png", seconds=0.25)
    inputs = shipped_inputs(plan, tracks, catalog) if ship else None
    render_on_dask(plan, tmp_path / "f", address=cluster.scheduler_address, inputs=inputs)
    assert folder_bytes(tmp_path / "f") == folder_bytes(reference / "one")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "v.mp4"]


def test_a_killed_worker_has_its_range_run_again(dask, reference, tmp_path):
    cluster, client = dask
    plan, tracks, catalog = plan_render(scene(end_s=3.0), "mp4", seconds=0.25)
    pids = client.run(os.getpid)
    killed = []

    class KillABusyWorker:
        def update(self, n):
            if killed:
                return
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:  # a worker in the middle of a range: the range it loses runs again
                killed.append(busy[0])
                os.kill(pids[busy[0]], signal.SIGKILL)

    render_on_dask(
        plan,
        tmp_path / "v.mp4",
        address=cluster.scheduler_address,
        inputs=shipped_inputs(plan, tracks, catalog),
        progress=KillABusyWorker(),
    )
    assert killed, "no worker was busy when a range completed"
    assert (tmp_path / "v.mp4").read_bytes() == (reference / "one.mp4").read_bytes()
    client.wait_for_workers(2, timeout=60)  # the nanny started a new one
    assert pids[killed[0]] not in client.run(os.getpid).values()


def test_a_worker_error_is_one_line_naming_the_range(dask, tmp_path):
    cluster, _ = dask
    broken = tmp_path / "building.obj"
    broken.write_text("v 0 0 0\nf 1 2 3\n")  # a face on vertices that do not exist
    s = scene(end_s=1.0)
    plan, _, _ = plan_render(replace(s, building=replace(s.building, mesh=broken)), "mp4")
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(RenderError, match=r"^frames \d+-\d+ \(\d+\.\d\d-\d+\.\d\d s\): ") as err:
        render_on_dask(plan, out / "v.mp4", address=cluster.scheduler_address)  # paths
    assert "\n" not in str(err.value) and "building.obj" in str(err.value)
    assert list(out.iterdir()) == []


def test_cli_dask_local(tmp_path, capsys):
    out = tmp_path / "v.mp4"
    args = ["render", str(EXAMPLE), "-o", str(out), "--end", "1.5", "--width", "160"]
    assert (
        main([*args, "--height", "90", "--antialias", "1", "--dask", "local", "--jobs", "2"]) == 0
    )
    assert "46 frames at 30 fps, 160x90" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]


def test_no_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cluster_module, "CONNECT_SECONDS", 2)
    out = tmp_path / "v.mp4"
    args = ["render", str(EXAMPLE), "-o", str(out), "--end", "0.5", "--dask", "tcp://127.0.0.1:9"]
    assert main(args) == 1
    errors = [x for x in capsys.readouterr().err.splitlines() if x.startswith("replay:")]
    assert len(errors) == 1, errors  # one line, after the progress bar
    assert errors[0].startswith("replay: error: RenderError: --dask tcp://127.0.0.1:9: cannot")
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_with_dask_local(tmp_path):
    """Ctrl-C in a terminal reaches the client and the LocalCluster's processes alike."""
    out = tmp_path / "v.mp4"
    args = [sys.executable, "-m", "replay", "render", str(EXAMPLE), "-o", str(out), "--dask"]
    args += ["local", "--jobs", "2", "--width", "160", "--height", "90", "--antialias", "1"]
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + 180
        while not any(tmp_path.glob(".v.mp4.*.segments/0*.mp4")):  # segments arriving
            assert proc.poll() is None and time.monotonic() < deadline, "the render never began"
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = err.decode()
    lines = text.replace("\r", "\n").strip().splitlines()
    assert (
        proc.returncode == 130
        and lines[-1] == "replay: interrupted (SIGINT); no output was written"
    ), text
    assert "Traceback" not in text
    assert list(tmp_path.iterdir()) == []
    deadline = time.monotonic() + 20
    while left := [p.pid for p in psutil.process_iter() if running_in_group(p, proc.pid)]:
        assert time.monotonic() < deadline, f"left behind: {left}"
        time.sleep(0.2)
