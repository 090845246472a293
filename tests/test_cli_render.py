"""``replay render``, ``frame``, ``snapshot`` and ``export`` as a user runs them: outputs
that are complete or absent, never clobbered, whatever signal arrives when; ``frame`` and
``snapshot`` time specs (series in one process, times checked against the log before the
catalog, the animation or GL are touched)."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import ROOT

from replay.cli import main
from replay.cli.render import parse_times
from replay.render.snapshot import read_png

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"
SMALL = ["--width", "64", "--height", "64", "--antialias", "1"]
VIEW = ["--width", "160", "--height", "90", "--antialias", "1"]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")


def default_signals() -> None:
    """As a terminal starts a program, whatever started the tests (a shell job ignoring
    SIGINT would pass SIG_IGN on)."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_DFL)


def start(*argv, preexec=default_signals, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "replay", *map(str, argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=ENV,
        preexec_fn=preexec,
        **kw,
    )


def wait_for(predicate, proc, timeout=120.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "timed out"
        time.sleep(0.02)


def partial(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if ".replay-" in p.name]


def complete_png(path: Path) -> bool:
    return path.is_file() and iio.imread(path).shape == (64, 64, 3)


# --------------------------------------------------------------------- signals
@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_ctrl_c_at_any_moment_of_start_up_ends_clean(tmp_path):
    # Eight runs at once, each interrupted at another moment: while importing, reading,
    # animating, rendering or writing. Every one ends as 130 with nothing written, or
    # as 0 with the whole frame; never with both, never with a traceback.
    delays = [0.4, 0.8, 1.2, 1.8, 2.5, 3.5, 5.0, 8.0]
    procs = []
    for i, delay in enumerate(delays):
        out = tmp_path / f"f{i}.png"
        procs.append((delay, out, start("frame", EXAMPLE, "--time", "3", "-o", out, *SMALL)))
    began = time.monotonic()
    for delay, _, proc in procs:
        time.sleep(max(0.0, began + delay - time.monotonic()))
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes = set()
    for delay, out, proc in procs:
        _, err = proc.communicate(timeout=180)
        text = err.decode()
        assert "Traceback" not in text, (delay, text)
        assert proc.returncode in (0, 130), (delay, proc.returncode, text)
        if proc.returncode == 130:
            assert not out.exists() and text.strip().endswith("no output was written"), text
        else:
            assert complete_png(out), delay
        codes.add(proc.returncode)
    assert partial(tmp_path) == []
    assert 130 in codes, "no run was interrupted: the delays missed the start-up"


CTRL_C_IN_AN_OPTIONAL_IMPORT = """
import os, signal, sys

class CtrlC:
    # Ctrl-C arrives while trimesh imports networkx, inside trimesh's
    # `try: ... except BaseException`, which swallows the KeyboardInterrupt.
    def find_spec(self, name, path=None, target=None):
        if name == "networkx":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, CtrlC())
from replay.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_ctrl_c_a_library_swallows_still_ends_as_interrupted(tmp_path):
    out = tmp_path / "f.png"
    proc = subprocess.run(
        [sys.executable, "-c", CTRL_C_IN_AN_OPTIONAL_IMPORT, "frame", str(EXAMPLE)]
        + ["--time", "3", "-o", str(out), *SMALL],
        capture_output=True,
        text=True,
        env=ENV,
        preexec_fn=default_signals,
        timeout=180,
    )
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "replay: interrupted (SIGINT); no output was written"
    ]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_sigterm_cleans_up_like_ctrl_c_and_sigkill_leftovers_go_next_time(tmp_path):
    out = tmp_path / "v.mp4"
    args = ("render", EXAMPLE, "-o", out, "--end", "4", *SMALL)
    proc = start(*args)
    wait_for(lambda: partial(tmp_path), proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM
    assert err.decode().strip().splitlines()[-1] == (
        "replay: terminated (SIGTERM); no output was written"
    )
    assert list(tmp_path.iterdir()) == []
    proc = start(*args)
    wait_for(lambda: partial(tmp_path), proc)
    proc.kill()  # SIGKILL: nothing can clean up
    proc.communicate(timeout=60)
    (left,) = partial(tmp_path)
    again = subprocess.run(
        [sys.executable, "-m", "replay", *map(str, args), "--end", "1"],  # the last --end wins
        capture_output=True,
        text=True,
        env=ENV,
        timeout=180,
    )
    assert again.returncode == 0, again.stderr
    assert f"replay: removed {left.name}, left beside {out} by an interrupted replay run" in (
        again.stderr
    )
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_an_ignored_sigint_stays_ignored(tmp_path):
    # A background job of a non-interactive shell (`replay render ... &`) starts with
    # SIGINT ignored, so that the terminal's Ctrl-C reaches the foreground only.
    def ignore_sigint():
        default_signals()
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    out = tmp_path / "v.mp4"
    proc = start("render", EXAMPLE, "-o", out, "--end", "2", *SMALL, preexec=ignore_sigint)
    wait_for(lambda: partial(tmp_path), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    assert out.stat().st_size > 0 and partial(tmp_path) == []


# --------------------------------------------------------------------- outputs
@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_two_renders_to_one_new_name_never_both_succeed(tmp_path):
    out = tmp_path / "f.png"
    procs = [start("frame", EXAMPLE, "--time", str(t), "-o", out, *SMALL) for t in (2, 9)]
    results = [(p.wait(timeout=180), p.stderr.read().decode()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 1], results
    (loser,) = [err for code, err in results if code == 1]
    assert (
        "appeared while this output was being written" in loser or "exists; pass --force" in loser
    )
    assert complete_png(out) and [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_force_replaces_regular_files_only(tmp_path, capsys):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    assert main(["frame", str(EXAMPLE), "--time", "3", "-o", str(fifo), "--force", *SMALL]) == 1
    assert "pipe.png: is a FIFO; replay only ever replaces regular files" in capsys.readouterr().err
    assert os.path.exists(fifo) and not os.path.isfile(fifo)


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_one_folder_rule_for_every_command(tmp_path, capsys):
    missing = tmp_path / "no" / "such"
    for argv in (
        ["render", str(EXAMPLE), "-o", str(tmp_path / "noext"), *SMALL],
        ["render", str(EXAMPLE), "-o", f"{missing}/", *SMALL],
        ["export", str(EXAMPLE), "--all", "-o", str(missing)],
        ["snapshot", str(EXAMPLE), "--times", "3", "--golden", str(missing), "--update", *SMALL],
        ["frame", str(EXAMPLE), "--time", "3", "-o", str(missing / "f.png"), *SMALL],
        ["export", str(EXAMPLE), "--agent", "1", "-o", str(missing / "a.bvh")],
    ):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert "does not exist; create it first" in err or "unknown output type (no suffix)" in err
    assert list(tmp_path.iterdir()) == []
    # The last folder of a folder output is created, as for render's DIR/.
    assert main(["export", str(EXAMPLE), "--all", "-o", str(tmp_path / "agents")]) == 0
    golden = tmp_path / "golden"
    assert (
        main(
            ["snapshot", str(EXAMPLE), "--times", "3", "--golden", str(golden), "--update", *SMALL]
        )
        == 0
    )
    assert sorted(p.name for p in golden.iterdir()) == ["t0003_000.png"]
    assert len(list((tmp_path / "agents").glob("agent_*.bvh"))) == 5


def test_rates_past_the_limit_on_the_command_line(tmp_path, capsys):
    assert (
        main(["frame", str(EXAMPLE), "--time", "3", "--fps", "1e9", "-o", str(tmp_path / "f.png")])
        == 1
    )
    err = capsys.readouterr().err
    assert "LimitError: --fps: 1,000,000,000 fps; the limit is 10,000 fps" in err


# ------------------------------------------------------------------ pipes
PIPED = textwrap.dedent(
    """
    import os, subprocess, sys
    read, write = os.pipe()
    os.close(read)  # the reader has gone, as `| head` does after its lines
    proc = subprocess.run(
        [sys.executable, "-m", "replay", *sys.argv[1:]], stdout=write, stderr=subprocess.PIPE
    )
    print(proc.returncode, repr(proc.stderr.decode()))
    """
)


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_output_into_a_closed_pipe_is_no_error():
    proc = subprocess.run(
        [sys.executable, "-c", PIPED, "log", "info", str(EXAMPLE), "--json"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )
    assert proc.stdout.strip() == "0 ''", proc.stdout


# ------------------------------------------------------------------ time specs
def test_parse_times_single_list_and_ranges():
    assert parse_times("3") == [3.0]
    assert parse_times("5,10, 20") == [5.0, 10.0, 20.0]
    assert parse_times("10:11:0.5") == [10.0, 10.5, 11.0]  # END included
    assert parse_times("0:0.3:0.1") == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert parse_times("1,4:5:1") == [1.0, 4.0, 5.0]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("abc", "expected seconds, T1,T2,... or START:END:STEP, got 'abc'"),
        ("1:2", "expected START:END:STEP, got '1:2'"),
        ("2:1:0.5", r"expected START <= END and STEP > 0"),
        ("1:2:0", r"expected START <= END and STEP > 0"),
        ("nan", "expected a finite number, got 'nan'"),
        (",", "expected at least one time"),
        ("0:1e9:0.001", "more than 100,000 frames"),
    ],
)
def test_parse_times_errors(text, message):
    with pytest.raises(ValueError, match=message):
        parse_times(text)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["frame", "missing.rlog", "--time", "abc", "-o", "f.png"], "argument --time: expected"),
        (["frame", "missing.rlog", "--time", "1:2", "-o", "d/"], "expected START:END:STEP"),
        (["snapshot", "missing.rlog", "--times", "nan", "--golden", "g"], "argument --times"),
    ],
)
def test_a_bad_time_spec_is_a_usage_error_before_any_file_is_read(args, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(args)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and message in err and "missing.rlog" not in err


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_series_writes_numbered_frames_in_one_process(tmp_path, capsys):
    out = tmp_path / "series"
    assert main(["frame", str(EXAMPLE), "--time", "2:3:0.5,7", "-o", f"{out}/", *VIEW]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"frame_{k:05d}.png" for k in range(4)]
    assert "4 frames" in capsys.readouterr().out
    # Each frame of the series is the frame a single `replay frame` renders at its time.
    single = tmp_path / "single.png"
    assert main(["frame", str(EXAMPLE), "--time", "7", "-o", str(single), *VIEW]) == 0
    assert np.array_equal(read_png(single), read_png(out / "frame_00003.png"))
    assert not np.array_equal(read_png(out / "frame_00000.png"), read_png(single))


def test_series_needs_a_folder(tmp_path, capsys):
    assert main(["frame", str(EXAMPLE), "--time", "2,3", "-o", str(tmp_path / "a.png")]) == 1
    assert "make a numbered series; expected a folder" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_time_outside_the_log_is_refused_before_any_animation(tmp_path, capsys, monkeypatch):
    import replay.pipeline
    import replay.scene

    def fail(*args, **kwargs):
        raise AssertionError("touched after a bad --time")

    # Reading the log is all a wrong time may cost: no catalog, animation or renderer.
    monkeypatch.setattr(replay.scene, "load_scene_catalog", fail)
    monkeypatch.setattr(replay.pipeline, "SceneRenderer", fail)
    for spec, out in (("999", "f.png"), ("1,999", "series/")):
        assert main(["frame", str(EXAMPLE), "--time", spec, "-o", f"{tmp_path}/{out}"]) == 1
        err = capsys.readouterr().err
        assert "time 999 s is outside the log, which runs from 0 to 11.9 s" in err
        assert list(tmp_path.iterdir()) == []


def test_start_up_imports_no_scipy_or_gl():
    """`replay --help` builds every parser without the heavy stages (start-up time:
    benchmarks/bench_startup.py)."""
    import subprocess

    code = (
        "import sys, replay.cli as c; c.build_parser(); "
        "print(sorted(m for m in ('scipy', 'pyrender', 'OpenGL', 'trimesh', 'shapely', "
        "'PIL', 'imageio', 'matplotlib', 'pandas') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--overlay", "time,bogus"], "unknown overlay 'bogus'; known: time, ids, trails"),
        (["--agent", "3,x"], "expected agent ids like 12 or 3,17, got '3,x'"),
        (["--agent", ","], "expected at least one agent id"),
    ],
)
def test_overlay_options_are_checked_by_the_parser(args, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["frame", str(EXAMPLE), "--time", "3", "-o", str(tmp_path / "f.png"), *args])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trail", "0"], "error: SceneError: --trail: expected a number > 0, got 0.0"),
        (["--trail", "-2"], "error: SceneError: --trail: expected a number > 0, got -2.0"),
    ],
)
def test_overlay_settings_the_record_refuses_name_the_flag(args, message, tmp_path, capsys):
    """OverlayOptions' own checks (an OptionError) come back under the flag's name,
    before the catalog, the animation or GL."""
    assert main(["frame", str(EXAMPLE), "--time", "3", "-o", str(tmp_path / "f.png"), *args]) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.gl  # renders, in this process or in the replay it starts
@pytest.mark.slow
def test_frame_with_overlays_and_a_highlighted_agent(tmp_path):
    plain, marked = tmp_path / "plain.png", tmp_path / "marked.png"
    assert main(["frame", str(EXAMPLE), "--time", "6", "-o", str(plain), *SMALL]) == 0
    args = ["--overlay", "time,ids,trails", "--agent", "3", "--trail", "2"]
    assert main(["frame", str(EXAMPLE), "--time", "6", "-o", str(marked), *SMALL, *args]) == 0
    a, b = read_png(plain), read_png(marked)
    assert (
        a.shape == b.shape
        and (np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 40).mean() > 0.01
    )
    assert (
        main(
            [
                "frame",
                str(EXAMPLE),
                "--time",
                "6",
                "-o",
                str(tmp_path / "n.png"),
                *SMALL,
                "--overlay",
                "none",
            ]
        )
        == 0
    )
    assert np.array_equal(read_png(tmp_path / "n.png"), a)
