"""Every command that reads a log takes the same reader options (replay.cli.reading), and
every hint a command prints names an option that command has.

The log is a bare PeTrack-style ``id frame x y z`` table in centimetres, written here:
without ``-O fps=...`` it cannot be read at all, and read as metres it draws a unit
warning, so both an error's and a warning's hints are printed by each command."""

from __future__ import annotations

import re

import pytest

from replay.cli import build_parser, main
from replay.simlog import reader_options

# (command words, extra arguments before the log, after it); {out} is a fresh path.
COMMANDS = {
    "log info": (["log", "info"], []),
    "log convert": (["log", "convert"], ["-o", "{out}.rlog"]),
    "metrics": (["metrics"], []),
    "export": (["export"], ["--agent", "1", "-o", "{out}.bvh"]),
    "render": (["render"], ["-o", "{out}.mp4", "--width", "64", "--height", "36"]),
    "frame": (["frame"], ["--time", "0.5", "-o", "{out}.png", "--width", "64", "--height", "36"]),
    "snapshot": (["snapshot"], ["--times", "0.5", "--golden", "{out}", "--width", "64"]),
    "explain": (["explain"], ["--agent", "1", "--time", "0.5"]),
    "view": (["view"], ["--no-browser"]),  # every run here fails reading: nothing served
}
# A flag in a message: '-O' or '--format', not the '-of' inside 'pytest-of-root'.
_FLAG = re.compile(r"(?<![\w/.-])(--?[A-Za-z][\w-]*)")
_KEY = re.compile(r"-O ([A-Za-z_]\w*)=")


def _leaves(parser, words=()):
    """(command words, parser) of every runnable command."""
    subs = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    if not subs:
        yield words, parser
        return
    for name, sub in subs[0].choices.items():
        yield from _leaves(sub, (*words, name))


def _command_parser(words):
    return dict(_leaves(build_parser()))[tuple(words)]


def _flags(parser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


@pytest.fixture
def bare_cm(tmp_path):
    """Four people walking +x at 1.3 m/s, 16 frames a second, in cm, no header."""
    rows = []
    for a in range(1, 5):
        rows += [f"{a} {f} {-300 + 130 * f / 16 + 10 * a:g} {80 * a - 150} 170" for f in range(40)]
    path = tmp_path / "bottleneck.txt"
    path.write_text("\n".join(rows) + "\n")
    return path


def _run(name, log, tmp_path, *options):
    words, extra = COMMANDS[name]
    out = str(tmp_path / "out")
    return main([*words, str(log), *(e.format(out=out) for e in extra), *options])


def _check_hints(text: str, parser) -> None:
    """Every flag a message names is one of the command's, and every -O KEY one the
    jpscore reader takes."""
    for flag in _FLAG.findall(text):
        assert flag in _flags(parser), f"{flag} named in {text!r} is no option of this command"
    for key in _KEY.findall(text):
        assert key in reader_options("jpscore"), f"-O {key} names no jpscore option"


def test_every_command_that_reads_a_log_takes_the_reader_options():
    leaves = dict(_leaves(build_parser()))
    reading = {w for w, p in leaves.items() if p.get_default("reads_log")}
    assert {tuple(words) for words, _ in COMMANDS.values()} == reading
    for words, parser in leaves.items():
        positional = {a.dest for a in parser._actions if not a.option_strings}
        if words[0] != "bvh" and positional & {"scene", "file"}:
            assert words in reading, f"replay {' '.join(words)} reads a log without the options"
    for words in reading:
        assert {"--format", "-O", "--option", "--max-speed"} <= _flags(leaves[words])


@pytest.mark.parametrize("name", COMMANDS)
def test_each_command_hints_only_its_own_options(name, bare_cm, tmp_path, capsys):
    parser = _command_parser(COMMANDS[name][0])
    assert _run(name, bare_cm, tmp_path) == 1
    err = capsys.readouterr().err
    assert err.startswith("replay: error: LogError: bottleneck.txt: no frame rate: ")
    assert "give the reader option fps (-O fps=25;" in err and "\n" not in err.rstrip("\n")
    _check_hints(err, parser)
    # -O reaches the reader on this command ...
    assert _run(name, bare_cm, tmp_path, "-O", "fps=16", "-O", "bogus=1") == 1
    assert capsys.readouterr().err == (
        "replay: error: LogError: bottleneck.txt: the jpscore reader does not take the "
        "option(s) bogus; it takes fps, unit, parts, geometry, columns\n"
    )
    # ... and so does --format.
    assert _run(name, bare_cm, tmp_path, "--format", "pedpy", "-O", "fps=16") == 1
    assert "no column 'id' in the header" in capsys.readouterr().err
    # A file no reader knows: the hint to force one names --format, which it has.
    junk = tmp_path / "notes.txt"
    junk.write_text("shopping list\neggs\n")
    assert _run(name, junk, tmp_path) == 1
    err = capsys.readouterr().err
    assert "force one with --format NAME" in err
    _check_hints(err, parser)


@pytest.mark.parametrize("name", ["log info", "metrics"])
def test_warning_hints_and_the_options_that_silence_them(name, bare_cm, tmp_path, capsys):
    parser = _command_parser(COMMANDS[name][0])
    assert _run(name, bare_cm, tmp_path, "-O", "fps=16") == 0
    err = capsys.readouterr().err
    assert "the unit is probably cm" in err and "give the reader option unit (-O unit=cm;" in err
    _check_hints(err, parser)
    assert _run(name, bare_cm, tmp_path, "-O", "fps=16", "-O", "unit=cm") == 0
    assert capsys.readouterr().err == ""


@pytest.mark.gl
@pytest.mark.slow
def test_frame_renders_a_log_read_with_options(bare_cm, tmp_path, capsys):
    out = tmp_path / "f.png"
    argv = ["frame", str(bare_cm), "--time", "1", "-o", str(out), "-O", "fps=16"]
    assert (
        main([*argv, "-O", "unit=cm", "--width", "64", "--height", "36", "--antialias", "1"]) == 0
    )
    assert out.stat().st_size > 0 and "wrote" in capsys.readouterr().out


def test_max_speed_on_a_scene_command(tmp_path, capsys):
    from pathlib import Path

    teleport = Path(__file__).parent / "data" / "logs" / "native_teleport.rlog"
    assert main(["metrics", str(teleport)]) == 0
    assert "1 jump(s) faster than 10 m/s" in capsys.readouterr().err
    assert main(["metrics", str(teleport), "--max-speed", "60"]) == 0
    assert "jump" not in capsys.readouterr().err
    assert main(["log", "info", str(teleport), "--max-speed", "0"]) == 1
    assert capsys.readouterr().err == (
        "replay: error: LogError: native_teleport.rlog: max_speed must be a positive number "
        "of m/s, got 0.0\n"
    )


def test_max_speed_in_a_scene_is_checked_before_reading(tmp_path, capsys):
    (tmp_path / "run.rlog").write_text("not read")
    scene = tmp_path / "s.toml"
    scene.write_text('log = "run.rlog"\n[log_options]\nmax_speed = "fast"\n')
    assert main(["metrics", str(scene)]) == 1
    assert capsys.readouterr().err == (
        "replay: error: LogError: run.rlog: max_speed must be a positive number of m/s, "
        "got 'fast'\n"
    )
