"""One MP4 from segments encoded on their own: the output of a render split into ranges.

A render split over processes or machines (replay.parallel, replay.cluster) encodes each
range of frames as its own MP4 segment and joins them with ffmpeg's concat demuxer,
copying the packets without re-encoding. That is lossless only because every segment
starts on a key frame (a new encoder starts with one) and all share the encoder settings
(:func:`segment_writer` pins them, the thread count included: x264's output depends on
it). A render on one process writes the same segments, so the video does not depend on
how many processes or machines made it.

:class:`JoinedMP4` is a writer like :class:`~replay.render.video.MP4Writer`: segments go to
a hidden folder beside the output (``.NAME.replay-PID-*.segments``), the joined file to a
hidden name, and only a complete,
verified video is moved to the final name; an error or Ctrl-C removes all of it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from replay import files
from replay.errors import RenderError, place
from replay.render.video import FrameWriter, MP4Writer, count_frames

SEGMENT_SECONDS = 1.0  # of video per segment (one key frame each)
ENCODER_THREADS = 1  # fixed, so a segment's bytes do not depend on the machine


MIN_FRAMES = 3  # x264 (B-frames, pyramid) delays decoding by 2 frames from 3 frames on


def segment_frames(fps: float, *, seconds: float = SEGMENT_SECONDS) -> int:
    """Frames per segment at ``fps``: ``seconds`` of video, at least ``MIN_FRAMES``.

    Segments of a joined video must share the decoding delay, or the joined timestamps
    have a gap at the seam (players cope; the stream's frame rate reads wrong): keep every
    segment at least ``MIN_FRAMES`` long (a video shorter than that is one segment).
    """
    return max(MIN_FRAMES, round(seconds * fps))


def segment_writer(path, *, fps: float, quality: float) -> MP4Writer:
    """An MP4 writer with the encoder settings every segment of one video shares."""
    return MP4Writer(path, fps=fps, quality=quality, threads=ENCODER_THREADS)


class JoinedMP4(FrameWriter):
    """Collect ``segments`` MP4 segments (any order), then join them into ``path``.

    Parameters
    ----------
    path : path-like
        Final file name (``.mp4``); its folder must exist.
    segments : int
        How many segments the video has; closing with one missing is an error.
    fps : float
        The segments' frame rate: each segment lasts exactly its frames / fps (the MP4
        header rounds a duration to milliseconds, which at 30 fps would shift every seam).
    overwrite : bool
        Whether an existing file at ``path`` may be replaced (replay.files' rules).
    """

    def __init__(
        self, path: str | os.PathLike[str], *, segments: int, fps: float, overwrite: bool = True
    ):
        super().__init__(path, overwrite)
        if not fps > 0:
            raise RenderError(f"{place(path)}: fps must be > 0, got {fps}")
        self.fps = float(fps)
        if not self.path.parent.is_dir():
            raise RenderError(f"{place(path)}: output folder {self.path.parent} does not exist")
        if segments < 1:
            raise RenderError(f"{place(path)}: expected at least one segment, got {segments}")
        self.n_segments = int(segments)
        # Temporaries by replay.files' rules: stale ones of a killed run are found again.
        self._folder = files.temporary_name(self.path, ".segments")
        self._folder.mkdir()
        self._tmp = files.temporary_name(self.path, ".partial.mp4")
        self._frames: dict[int, int] = {}  # segment index -> its frame count

    def segment_path(self, index: int) -> Path:
        """Where segment ``index`` goes (for a writer on this machine; then :meth:`add`)."""
        if not 0 <= index < self.n_segments:
            raise RenderError(
                f"{place(self.path)}: segment {index} is not one of 0..{self.n_segments - 1}"
            )
        return self._folder / f"{index:06d}.mp4"

    def add(self, index: int, frames: int, data: bytes | None = None) -> None:
        """Record segment ``index`` of ``frames`` frames: its file's bytes (``data``, e.g.
        from another machine), or None when it was written at :meth:`segment_path`."""
        files.check_interrupt()
        path = self.segment_path(index)
        if data is not None:
            path.write_bytes(data)
        elif not path.is_file():
            raise RenderError(f"{place(self.path)}: segment {index} was not written")
        self._frames[index] = int(frames)
        self.count = sum(self._frames.values())

    def _finish(self) -> None:
        missing = sorted(set(range(self.n_segments)) - set(self._frames))
        if missing:
            raise RenderError(
                f"{place(self.path)}: {len(missing)} of {self.n_segments} segments missing "
                f"(first: {missing[0]})"
            )
        listing = self._folder / "segments.txt"
        # Names relative to the list file: no quoting of the user's folder names needed.
        listing.write_text(
            "".join(
                f"file '{self.segment_path(i).name}'\nduration {self._frames[i] / self.fps!r}\n"
                for i in range(self.n_segments)
            )
        )
        _concat(listing, self._tmp, place(self.path))
        found, problem = count_frames(self._tmp)
        if problem or found != self.count:
            raise RenderError(
                f"{place(self.path)}: joining {self.n_segments} segments gave {found} of "
                f"{self.count} frames ({problem or 'frames missing'})"
            )
        shutil.rmtree(self._folder, ignore_errors=True)
        files.commit(self._tmp, self.path, overwrite=self.overwrite)

    def _discard(self) -> None:
        shutil.rmtree(self._folder, ignore_errors=True)
        self._tmp.unlink(missing_ok=True)


def _concat(listing: Path, out: Path, where: str) -> None:
    import imageio_ffmpeg

    run = subprocess.run(
        [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-hide_banner",
            "-nostdin",
            "-loglevel",
            "error",
            "-f",
            "concat",
            "-safe",
            "0",
            "-i",
            str(listing),
            "-map",
            "0:v:0",
            "-c",
            "copy",
            "-f",
            "mp4",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=3600,
    )
    if run.returncode != 0:
        last = (run.stderr.strip().splitlines() or ["no output"])[-1]
        raise RenderError(f"{where}: ffmpeg could not join the segments ({last})")
