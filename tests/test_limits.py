import math

import pytest

from replay import limits
from replay.cli import build_parser, main
from replay.errors import LimitError
from replay.limits import Limits


def test_check_passes_under_and_says_what_was_asked_over():
    limits.check("frames", 1_000_000, where="walk.bvh")
    with pytest.raises(
        LimitError,
        match=r"^walk\.bvh: 93,312,000,000 frames \(31,104 s at 3,000,000 fps\); the limit is "
        r"1,000,000 frames \(raise it with --limit frames=N\)$",
    ):
        limits.check("frames", 93_312_000_000, where="walk.bvh", asked="31,104 s at 3,000,000 fps")


@pytest.mark.parametrize("size", [math.inf, math.nan, 1e300])
def test_non_finite_and_huge_sizes_are_over(size):
    with pytest.raises(LimitError, match="the limit is 10,000 fps"):
        limits.check("fps", size, where="x")


def test_using_nests_and_restores():
    assert limits.current() == Limits()
    with limits.using(frames=10):
        assert limits.value("frames") == 10
        with limits.using({"frames": "2e3"}):
            assert limits.value("frames") == 2000 and isinstance(limits.value("frames"), int)
        assert limits.value("frames") == 10
    assert limits.value("frames") == Limits().frames


def test_the_command_line_wins_over_a_scene():
    with (
        limits.command_line(["fps=50"]),
        limits.using(fps=500, origin="s.toml [limits]", weak=True),
    ):
        assert limits.value("fps") == 50
    with limits.using(fps=500, origin="s.toml [limits]", weak=True):
        assert limits.value("fps") == 500
        with pytest.raises(LimitError, match=r"the limit is 500 fps \(set by s\.toml \[limits\]\)"):
            limits.check("fps", 501, where="x")


@pytest.mark.parametrize(
    "text, message",
    [
        ("frame=5", r"expected NAME=VALUE with NAME one of frames, fps,"),
        ("frames", r"expected NAME=VALUE"),
        ("frames=-1", r"--limit frames: expected a positive number, got '-1'"),
        ("frames=inf", r"expected a positive number, got 'inf'"),
        ("fps=lots", r"expected a positive number, got 'lots'"),
    ],
)
def test_bad_overrides(text, message):
    with pytest.raises(LimitError, match=message):
        limits.parse(text)


def test_unknown_names_in_a_table():
    with pytest.raises(
        LimitError, match=r"s\.toml \[limits\]: unknown limit 'frame'; known: frames"
    ):
        with limits.using({"frame": 3}, origin="s.toml [limits]"):
            pass


def test_counts_read_well():
    assert limits.count(93_312_000_000) == "93,312,000,000"
    assert limits.count(31_104.2) == "31,104"
    assert limits.count(0.25) == "0.25"
    assert limits.count(1e300) == "1e+300"
    assert limits.count(0) == "0"


def test_every_command_takes_limit():
    parser = build_parser()
    for argv in (
        ["bvh", "info", "x"],
        ["bvh", "join", "a", "b", "-o", "c"],
        ["log", "info", "x"],
        ["log", "convert", "x", "-o", "y"],
        ["metrics", "x"],
        ["export", "x", "--all", "-o", "d"],
        ["render", "x", "-o", "v.mp4"],
        ["frame", "x", "--time", "1", "-o", "f.png"],
        ["snapshot", "x", "--times", "1", "--golden", "g"],
    ):
        args = parser.parse_args([*argv, "--limit", "frames=5", "--limit", "fps=7"])
        assert args.limit == ["frames=5", "fps=7"], argv


def bvh(frame_time: str) -> str:
    return (
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 2\n"
        f"Frame Time: {frame_time}\n0 0 0\n1 1 1\n"
    )


def test_a_limit_raised_on_the_command_line_lets_the_input_through(tmp_path, capsys):
    path = tmp_path / "fast.bvh"
    path.write_text(bvh("0.00001"))  # 100,000 fps
    assert main(["bvh", "info", str(path)]) == 1
    err = capsys.readouterr().err
    assert "LimitError: fast.bvh:13: 100,000 fps (Frame Time: 0.00001 s); the limit is" in err
    assert main(["bvh", "info", str(path), "--limit", "fps=1e5"]) == 0
    assert "frames: 2 at 100000 fps" in capsys.readouterr().out
    assert main(["bvh", "info", str(path), "--limit", "fps=none"]) == 1
    assert "--limit fps: expected a positive number, got 'none'" in capsys.readouterr().err
