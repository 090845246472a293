"""replay.render.segments: MP4 segments encoded apart, joined without re-encoding."""

import imageio.v2 as imageio
import numpy as np
import pytest

from replay.errors import RenderError
from replay.render.segments import MIN_FRAMES, JoinedMP4, segment_frames, segment_writer
from replay.render.video import count_frames

W, H = 64, 48


def frame(i: int) -> np.ndarray:
    """A tinted background with a white square moving 2 px right per frame."""
    img = np.full((H, W, 3), 60, dtype=np.uint8)
    img[:, :, 0] += np.uint8(7 * i)
    img[16:32, (2 * i) % 48 : (2 * i) % 48 + 16] = 255
    return img


def read_mp4(path):
    with imageio.get_reader(path, format="FFMPEG") as reader:
        return np.stack(list(reader.iter_data())), reader.get_meta_data()


def encode(path, frames, fps=25.0):
    with segment_writer(path, fps=fps, quality=7) as w:
        for i in frames:
            w.write(frame(i))
    return path


@pytest.mark.parametrize("fps", [25.0, 30.0, 7.5, 29.97])
def test_joined_segments_decode_to_the_segments_frames(tmp_path, fps):
    ranges = [range(0, 10), range(10, 20), range(20, 33)]  # a longer tail, as plans make
    alone = [encode(tmp_path / f"alone{k}.mp4", r, fps) for k, r in enumerate(ranges)]
    out = tmp_path / "out" / "joined.mp4"
    out.parent.mkdir()
    with JoinedMP4(out, segments=3, fps=fps) as joined:
        # Out of order, as workers finish: one written in place, two as bytes.
        encode(joined.segment_path(2), ranges[2], fps)
        joined.add(2, len(ranges[2]))
        joined.add(0, 10, alone[0].read_bytes())
        joined.add(1, 10, alone[1].read_bytes())
    got, meta = read_mp4(out)
    expected = np.concatenate([read_mp4(p)[0] for p in alone])
    assert got.shape == (33, H, W, 3)
    assert np.array_equal(got, expected), "packets copied, not re-encoded"
    assert meta["fps"] == pytest.approx(fps), "no gap in the timestamps at the seams"
    assert count_frames(out) == (33, "")
    assert sorted(p.name for p in out.parent.iterdir()) == ["joined.mp4"], "temporaries left"


def test_segments_do_not_depend_on_when_they_are_encoded(tmp_path):
    a = encode(tmp_path / "a.mp4", range(5, 20))
    b = encode(tmp_path / "b.mp4", range(5, 20))
    assert a.read_bytes() == b.read_bytes()


def test_a_missing_segment_leaves_nothing(tmp_path):
    out = tmp_path / "v.mp4"
    with (
        pytest.raises(RenderError, match=r"v.mp4: 1 of 2 segments missing \(first: 1\)"),
        JoinedMP4(out, segments=2, fps=25) as joined,
    ):
        joined.add(0, 10, encode(tmp_path / "s.mp4", range(10)).read_bytes())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.mp4"]


def test_a_broken_segment_is_an_error_not_a_video(tmp_path):
    out = tmp_path / "v.mp4"
    with (
        pytest.raises(RenderError, match=r"v.mp4: (ffmpeg could not join|joining 2 segments)"),
        JoinedMP4(out, segments=2, fps=25) as joined,
    ):
        joined.add(0, 10, encode(tmp_path / "s.mp4", range(10)).read_bytes())
        joined.add(1, 10, b"not a video")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.mp4"]


def test_an_error_while_collecting_removes_the_segments(tmp_path):
    out = tmp_path / "v.mp4"
    with pytest.raises(KeyboardInterrupt), JoinedMP4(out, segments=2, fps=25) as joined:
        joined.add(0, 10, encode(tmp_path / "s.mp4", range(10)).read_bytes())
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.mp4"]


def test_segment_indices_and_lengths_are_checked(tmp_path):
    with pytest.raises(RenderError, match="expected at least one segment, got 0"):
        JoinedMP4(tmp_path / "v.mp4", segments=0, fps=25)
    with pytest.raises(RenderError, match=r"segment 2 is not one of 0..1"):
        JoinedMP4(tmp_path / "v.mp4", segments=2, fps=25).segment_path(2)
    with pytest.raises(RenderError, match=r"output folder .* does not exist"):
        JoinedMP4(tmp_path / "no" / "v.mp4", segments=1, fps=25)
    assert segment_frames(30) == 30 and segment_frames(30, seconds=0.5) == 15
    assert segment_frames(1) == MIN_FRAMES
