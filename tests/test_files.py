import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from replay import files
from replay.errors import OutputError
from replay.files import atomic_output


def test_atomic_output_renames_with_ordinary_permissions(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_output(target) as tmp:
        tmp.write_text("done")
        assert not target.exists()
    assert target.read_text() == "done"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert os.listdir(tmp_path) == ["out.txt"]


def test_failure_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_output(target) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.txt"]


# ------------------------------------------------- never replace what must not be
def test_a_file_that_appears_meanwhile_is_not_replaced(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(OutputError, match=r"^out\.txt: appeared while this output was being"):
        with atomic_output(target, overwrite=False) as tmp:
            tmp.write_text("mine")
            target.write_text("someone else's")
    assert target.read_text() == "someone else's"
    assert os.listdir(tmp_path) == ["out.txt"]


@pytest.mark.parametrize("fallback", ["renameat2", "link", "placeholder"])
def test_every_no_replace_path_refuses_an_existing_file(tmp_path, monkeypatch, fallback):
    # Where renameat2 is missing (old kernels, some file systems) the link path runs;
    # where hard links are missing too (FAT, some FUSE mounts), the placeholder path.
    if fallback != "renameat2":
        monkeypatch.setattr(files, "_rename_noreplace", lambda src, dst: False)
    if fallback == "placeholder":
        monkeypatch.setattr(files, "_link_noreplace", lambda src, dst: False)
    new, old = tmp_path / "new.txt", tmp_path / "old.txt"
    old.write_text("old")
    for target, expect in ((new, "fresh"), (old, "old")):
        tmp = files.temporary_file(target)
        tmp.write_text("fresh")
        if target.exists():
            with pytest.raises(OutputError, match="appeared while"):
                files.move(tmp, target, overwrite=False)
            tmp.unlink()
        else:
            files.move(tmp, target, overwrite=False)
        assert target.read_text() == expect
    assert sorted(os.listdir(tmp_path)) == ["new.txt", "old.txt"]


def test_overwrite_replaces_only_regular_files(tmp_path):
    fifo, link = tmp_path / "pipe", tmp_path / "link"
    os.mkfifo(fifo)
    link.symlink_to(tmp_path / "elsewhere")
    for path, kind in (
        (fifo, "a FIFO"),
        (link, "a symbolic link"),
        (Path("/dev/null"), "a character device"),
    ):
        with pytest.raises(
            OutputError, match=rf"is {kind}; replay only ever replaces regular files"
        ):
            files.prepare_output(path, overwrite=True)
    with pytest.raises(OutputError, match=r"pipe: is a FIFO"), atomic_output(fifo) as tmp:
        tmp.write_text("x")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and link.is_symlink()
    assert sorted(os.listdir(tmp_path)) == ["link", "pipe"]


def test_output_folders_follow_one_rule(tmp_path):
    with pytest.raises(OutputError, match=r"f\.png: folder .*missing does not exist; create it"):
        files.prepare_output(tmp_path / "missing" / "f.png", overwrite=False)
    with pytest.raises(OutputError, match=r"frames: folder .*missing does not exist"):
        files.prepare_output(tmp_path / "missing" / "frames", overwrite=False, folder=True)
    files.prepare_output(tmp_path / "frames", overwrite=False, folder=True)  # made later
    assert files.make_folder(tmp_path / "frames") and not files.make_folder(tmp_path / "frames")
    (tmp_path / "frames" / "x.png").write_text("")
    with pytest.raises(OutputError, match=r"folder is not empty; pass --force"):
        files.prepare_output(tmp_path / "frames", overwrite=False, folder=True)
    with pytest.raises(OutputError, match=r"is a folder; expected a file name"):
        files.prepare_output(tmp_path / "frames", overwrite=True)


def dead_pid() -> int:
    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True
    )
    return int(child.stdout)


def test_stale_temporaries_of_the_output_are_removed_live_ones_kept(tmp_path):
    target = tmp_path / "out.mp4"
    pid = dead_pid()
    stale = tmp_path / f".out.mp4.replay-{pid}-0123abcd.partial.mp4"
    live = tmp_path / f".out.mp4.replay-{os.getpid()}-0123abcd.partial.mp4"
    other = tmp_path / f".other.mp4.replay-{pid}-0123abcd.tmp"
    frames = tmp_path / "frames"
    frames.mkdir()
    stale_folder = frames / f".partial.replay-{pid}-89abcdef"
    stale_folder.mkdir()
    (stale_folder / "frame_00000.png").write_text("")
    for path in (stale, live, other):
        path.write_text("")
    assert files.prepare_output(target, overwrite=False) == [stale]
    assert files.prepare_output(frames, overwrite=True, folder=True) == [stale_folder]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, other.name, "frames"])
    assert list(frames.iterdir()) == []


def test_commit_all_moves_all_or_none(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    pairs = []
    for name in ("a", "b", "c"):
        (src / name).write_text(name)
        pairs.append((src / name, tmp_path / name))
    (tmp_path / "c").write_text("theirs")
    with pytest.raises(OutputError, match=r"^c: appeared while"):
        files.commit_all(pairs, overwrite=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c", "src"]
    assert (tmp_path / "c").read_text() == "theirs"
    for name in ("a", "b"):  # moved, then removed again: write them anew
        (src / name).write_text(name)
    assert files.commit_all(pairs, overwrite=True) == [tmp_path / n for n in "abc"]
    assert (tmp_path / "c").read_text() == "c"


def test_signals_before_the_commit_interrupt_and_after_it_are_held(tmp_path):
    target = tmp_path / "out.txt"
    with files.handling_signals():
        with pytest.raises(files.Interrupted) as err, atomic_output(target) as tmp:
            tmp.write_text("half")
            os.kill(os.getpid(), signal.SIGTERM)
        assert err.value.signum == signal.SIGTERM and os.listdir(tmp_path) == []
    with files.handling_signals():
        with files.commit_section():
            os.kill(os.getpid(), signal.SIGINT)  # held: the commit runs to its end
        files.check_interrupt()  # and stays held afterwards: the output is complete
        assert files.interrupt_pending() == signal.SIGINT and files.committed()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_signals_in_a_deferred_step_are_raised_when_it_ends():
    with files.handling_signals():
        steps = []
        with pytest.raises(files.Interrupted) as err:
            with files.signals_deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                steps.append("finished")  # the step runs to its end
        assert steps == ["finished"] and err.value.signum == signal.SIGTERM
    with files.handling_signals():
        with files.commit_section(), files.signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)  # within a commit: held, not raised after
        assert files.committed()


def test_an_interrupt_a_library_swallowed_stops_the_commit(tmp_path):
    with files.handling_signals():
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except BaseException:  # as trimesh does around its optional imports
            pass
        with pytest.raises(files.Interrupted), atomic_output(tmp_path / "out.txt") as tmp:
            tmp.write_text("done, but interrupted")
    assert os.listdir(tmp_path) == []
