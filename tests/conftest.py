"""Shared test set-up: where the real CMU motion capture is, and how to require it; the
catalogs, JuPedSim runs and synthetic tracks the animation-stage tests share; the
markers (pyproject.toml) and the check that keeps them true.

The clips are read in place from $REPLAY_MOCAP_DIR (the Makefile sets it to
../shared/mocap); they are never copied into the repository. A test that needs them
fails with a clear message in CI and is skipped elsewhere when they are missing.

Markers: ``mocap`` (reads the CMU clips), ``jupedsim`` (runs JuPedSim), ``gl`` (opens a
headless GL context), ``slow`` (seconds or more; ``make test-fast`` skips them). The
helpers that reach the real thing (:func:`require_mocap`, ``jupedsim_runs.run_scenario``,
the renderer's GL context) fail a test that uses them without the matching marker, so
``-m`` selections stay true.
"""

import os
import signal
from pathlib import Path

import numpy as np
import psutil
import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("REPLAY_MOCAP_DIR", str(ROOT.parent / "shared" / "mocap"))
MOCAP = Path(os.environ["REPLAY_MOCAP_DIR"])


_running = None  # the test being set up or run, for require_marker


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    global _running
    _running = item


def require_marker(kind: str, what: str) -> None:
    """Fail the running test if it uses ``what`` without ``@pytest.mark.<kind>``."""
    if _running is not None and _running.get_closest_marker(kind) is None:
        pytest.fail(
            f"{_running.nodeid} uses {what} but is not marked {kind}: add "
            f"@pytest.mark.{kind} (or use a fixture that carries it)",
            pytrace=False,
        )


@pytest.fixture(autouse=True, scope="session")
def _gl_contexts_need_the_gl_marker():
    """Every headless GL context a test opens in this process goes through the renderer:
    watch it (the renderer itself runs unchanged) so an unmarked test fails by name."""
    from replay.render.renderer import Renderer

    original = Renderer._open_context

    def checked(self):
        require_marker("gl", "a headless GL context")
        return original(self)

    Renderer._open_context = checked
    yield
    Renderer._open_context = original


# Fixtures that bring a marker to every test using them.
FIXTURE_MARKERS = {
    "jupedsim_logs": "jupedsim",
    "jupedsim_run": "jupedsim",  # test_cli_log
    "jupedsim_sims": "jupedsim",  # test_simlog_jupedsim
    "cmu_clips": "mocap",  # test_bvh
    "cmu_catalog": "mocap",  # test_catalog
}


def pytest_collection_modifyitems(items):
    for item in items:
        for fixture, marker in FIXTURE_MARKERS.items():
            if fixture in item.fixturenames:
                item.add_marker(marker)


def require_mocap(name: str = "") -> Path:
    """Path of a CMU clip (or the folder); fail in CI, skip elsewhere, when missing."""
    require_marker("mocap", "the CMU motion capture")
    path = MOCAP / name
    if not path.exists():
        message = (
            f"CMU motion capture {path} not found: set REPLAY_MOCAP_DIR to the "
            f"folder with the clips (../shared/mocap from the repository root)"
        )
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


# ------------------------------------------------------------------ animation stage
CATALOGS = {
    "cmu": ROOT / "assets" / "cmu_catalog.toml",
    "default": ROOT / "assets" / "catalog.toml",
}


@pytest.fixture(scope="session", params=[pytest.param("cmu", marks=pytest.mark.mocap), "default"])
def catalog(request):
    """Each shipped motion catalog in turn (the CMU one reads the real capture)."""
    from replay.animation.catalog import load_catalog

    if request.param == "cmu":
        require_mocap()
    return load_catalog(CATALOGS[request.param])


@pytest.fixture(scope="session")
def jupedsim_logs(tmp_path_factory):
    """The two small real JuPedSim runs of jupedsim_runs, read as Tracks."""
    from jupedsim_runs import run_scenario

    from replay.simlog import read_log

    folder = tmp_path_factory.mktemp("jupedsim")
    return {name: read_log(run_scenario(name, folder).path) for name in ("room", "bottleneck")}


def synthetic(actions, speeds, *, dt=0.1, vocabulary=("idle", "walk", "run", "crouch", "jump")):
    """One agent walking along +x with the given per-tick speeds and action codes."""
    from replay.simlog.tracks import Tracks

    speeds = np.asarray(speeds, dtype=float)
    x = np.concatenate([[0.0], np.cumsum(speeds[:-1] * dt)])
    positions = np.stack([x, np.zeros_like(x)], axis=-1)[:, None, :]
    t = np.arange(len(speeds)) * dt
    return Tracks.from_dense(
        np.array([7]),
        t,
        positions,
        np.ones((len(t), 1), bool),
        np.asarray(actions, dtype=np.int16)[:, None],
        vocabulary,
        source="synthetic",
    )


def default_sigint() -> None:
    """For a child started as a terminal would: a shell job that ignores SIGINT passes
    SIG_IGN on, and Python then never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def running_in_group(process, group: int) -> bool:
    """Whether ``process`` runs in process group ``group`` (an exited one that nobody
    reaped yet, a zombie, does not count: a container's init may never reap orphans)."""
    try:
        return os.getpgid(process.pid) == group and process.status() != psutil.STATUS_ZOMBIE
    except (OSError, psutil.Error):
        return False
