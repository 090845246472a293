"""replay.render.video: real MP4 and PNG files written, read back, and never left half done."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import imageio.v2 as imageio
import imageio.v3 as iio
import numpy as np
import pytest

from replay.errors import RenderError
from replay.render.video import MP4Writer, PNGWriter, open_writer

ROOT = Path(__file__).resolve().parents[1]
W, H = 64, 48


def frame(i: int) -> np.ndarray:
    """A tinted background with a white 16x16 square moving 4 px right per frame."""
    img = np.full((H, W, 3), 60, dtype=np.uint8)
    img[:, :, 0] += np.uint8(10 * i)  # a per-frame tint, to tell frames apart
    img[16:32, 4 * i : 4 * i + 16] = 255
    return img


def read_mp4(path):
    with imageio.get_reader(path, format="FFMPEG") as reader:
        meta = reader.get_meta_data()
        return np.stack([f for f in reader.iter_data()]), meta


def test_mp4_round_trip(tmp_path):
    out = tmp_path / "clip.mp4"
    with MP4Writer(out, fps=12, quality=8) as writer:
        for i in range(10):
            writer.write(frame(i))
    frames, meta = read_mp4(out)
    assert frames.shape == (10, H, W, 3)
    assert meta["fps"] == pytest.approx(12)
    for i, got in enumerate(frames):
        assert np.abs(got.astype(int) - frame(i)).mean() < 4, f"frame {i} differs"
        assert got[24, 4 * i + 8].min() > 200, f"frame {i}: the square is not where drawn"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"], "temporary left behind"
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask, "usual file permissions"


def test_odd_size_is_refused_not_resized(tmp_path):
    with (
        pytest.raises(
            RenderError,
            match=r"odd.mp4: MP4 \(yuv420p\) needs an even width "
            r"and height, got 63x48",
        ),
        MP4Writer(tmp_path / "odd.mp4") as writer,
    ):
        writer.write(np.zeros((48, 63, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((H, W), np.uint8), r"expected an \(H, W, 3\) uint8 frame, got \(48, 64\) uint8"),
        (np.zeros((H, W, 3)), r"expected an \(H, W, 3\) uint8 frame, got \(48, 64, 3\) float64"),
        (np.zeros((H + 2, W, 3), np.uint8), r"frame size changed from 64x48 to 64x50"),
    ],
)
@pytest.mark.parametrize("kind", ["mp4", "png"])
def test_bad_frames_are_named(tmp_path, bad, message, kind):
    target = tmp_path / "v.mp4" if kind == "mp4" else f"{tmp_path / 'frames'}/"
    with pytest.raises(RenderError, match=message), open_writer(target) as writer:
        writer.write(frame(0))
        writer.write(bad)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_interrupted_mp4_keeps_the_old_file(tmp_path, error):
    out = tmp_path / "render.mp4"
    out.write_bytes(b"previous render")
    with pytest.raises(error), MP4Writer(out) as writer:
        for i in range(3):
            writer.write(frame(i))
        raise error()
    assert out.read_bytes() == b"previous render"
    assert [p.name for p in tmp_path.iterdir()] == ["render.mp4"]


def test_a_failing_encoder_leaves_no_file(tmp_path):
    # ffmpeg rejects the codec after imageio has accepted the frames: caught on close.
    with pytest.raises(RenderError, match=r"bad.mp4: ffmpeg wrote 0 of 2 frames \(nope: "):
        with MP4Writer(tmp_path / "bad.mp4", codec="nope") as writer:
            writer.write(frame(0))
            writer.write(frame(1))
    assert list(tmp_path.iterdir()) == []


def test_no_frames_is_an_error(tmp_path):
    with pytest.raises(RenderError, match=r"empty.mp4: no frames were written"):
        with MP4Writer(tmp_path / "empty.mp4"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_settings_are_checked(tmp_path):
    with pytest.raises(RenderError, match=r"x.mp4: fps must be > 0, got 0"):
        MP4Writer(tmp_path / "x.mp4", fps=0)
    with pytest.raises(RenderError, match=r"x.mp4: quality must be in 1..10, got 11"):
        MP4Writer(tmp_path / "x.mp4", quality=11)
    with pytest.raises(RenderError, match=r"x.mp4: output folder .*nowhere does not exist"):
        MP4Writer(tmp_path / "nowhere" / "x.mp4")
    with pytest.raises(RenderError, match=r"x.gif: unknown output type '.gif'"):
        open_writer(tmp_path / "x.gif")


def test_png_folder_round_trip(tmp_path):
    folder = tmp_path / "frames"
    with open_writer(f"{folder}/") as writer:
        assert isinstance(writer, PNGWriter)
        assert list(folder.glob("*.png")) == [], "frames must not appear before close"
        for i in range(4):
            writer.write(frame(i))
    names = sorted(p.name for p in folder.iterdir())
    assert names == [f"frame_{i:05d}.png" for i in range(4)]
    for i, name in enumerate(names):
        np.testing.assert_array_equal(iio.imread(folder / name), frame(i))


def test_interrupted_png_folder_leaves_user_files_alone(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(KeyboardInterrupt), PNGWriter(folder, prefix="f") as writer:
        writer.write(frame(0))
        raise KeyboardInterrupt
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]
    with pytest.raises(KeyboardInterrupt), PNGWriter(tmp_path / "new") as writer:
        writer.write(frame(0))
        raise KeyboardInterrupt
    assert not (tmp_path / "new").exists(), "a folder the writer made is removed again"


def test_open_writer_picks_by_destination(tmp_path):
    with open_writer(tmp_path / "a.MP4") as writer:
        assert isinstance(writer, MP4Writer)
        writer.write(frame(0))
    assert (tmp_path / "a.MP4").stat().st_size > 0
    with open_writer(f"{tmp_path / 'pngs'}/") as writer:
        assert isinstance(writer, PNGWriter)
        writer.write(frame(0))


CTRL_C = """
import sys, time, numpy as np
from replay.render.video import MP4Writer
with MP4Writer(sys.argv[1], fps=25) as writer:
    for i in range(100000):
        writer.write(np.full((48, 64, 3), i % 256, np.uint8))
        if i == 20:
            print("writing", flush=True)
        time.sleep(0.01)
"""


def default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_ctrl_c_in_a_terminal_leaves_no_file(tmp_path):
    # Ctrl-C signals the whole foreground process group: Python and its ffmpeg child.
    out = tmp_path / "demo.mp4"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # As a terminal would start it, whoever started the tests: a shell job that ignores
    # SIGINT passes SIG_IGN on, and Python then never raises KeyboardInterrupt.
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(CTRL_C), str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    try:
        assert proc.stdout.readline().strip() == b"writing"
        assert len(list(tmp_path.iterdir())) == 1, "the temporary file exists meanwhile"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert b"KeyboardInterrupt" in err
    time.sleep(0.2)
    assert list(tmp_path.iterdir()) == []
