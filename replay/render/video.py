"""Frame writers: an MP4 file or a folder of numbered PNGs.

Both are context managers that write under a temporary name in the destination
folder and move the result to its final name only when the ``with`` block ends
normally (:mod:`replay.files`: without ``overwrite`` that move never replaces a file
that appeared meanwhile; with it, only a regular file). An exception, Ctrl-C or SIGTERM
inside the block removes the temporary output, so a half-written video never sits under
the final name.

Frames are (H, W, 3) uint8 RGB arrays, all of one size.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from replay import files
from replay.errors import RenderError, place


def _check_frame(frame, size, where: str) -> np.ndarray:
    a = np.asarray(frame)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise RenderError(f"{where}: expected an (H, W, 3) uint8 frame, got {a.shape} {a.dtype}")
    if size is not None and a.shape[:2] != size:
        raise RenderError(
            f"{where}: frame size changed from {size[1]}x{size[0]} to {a.shape[1]}x{a.shape[0]}"
        )
    return a


class FrameWriter:
    """Common life cycle: open a temporary target, commit or discard it on exit."""

    def __init__(self, path: str | os.PathLike[str], overwrite: bool):
        self.path = Path(path)
        self.overwrite = bool(overwrite)
        self.count = 0
        self._size: tuple[int, ...] | None = None  # (H, W) of the first frame
        self._done = False

    def __enter__(self):
        return self

    def write(self, frame: ArrayLike) -> None:  # append one (H, W, 3) uint8 frame
        raise NotImplementedError

    def _finish(self) -> None:  # move the finished output to its final name
        raise NotImplementedError

    def _discard(self) -> None:  # remove whatever was written
        raise NotImplementedError

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def close(self) -> None:
        """Finish writing and move the output to its final name."""
        if self._done:
            return
        self._done = True
        try:
            self._finish()
        except BaseException:
            self._discard()
            raise

    def abort(self) -> None:
        """Stop and remove the temporary output; nothing appears under the final name."""
        if self._done:
            return
        self._done = True
        self._discard()


class MP4Writer(FrameWriter):
    """Write frames to an H.264 MP4 with imageio-ffmpeg.

    Parameters
    ----------
    path : path-like
        Final file name (``.mp4``); its folder must exist.
    fps : float
        Frames per second.
    quality : float
        imageio-ffmpeg's 1..10 scale, 10 best; for libx264 it becomes
        ``-crf int((1 - quality / 10) * 51)``, so 7 is CRF 15 and 5 is CRF 25.
    codec : str
        ffmpeg video codec.
    overwrite : bool
        Replace a regular file under ``path`` when done; False: fail if one is there by
        then (``OutputError``), even one that appeared while writing.
    threads : int or None
        Encoder threads (None: ffmpeg's choice by the machine's cores). x264's output
        depends on its thread count: pin it where files encoded on different machines
        must agree (the segments of replay.render.segments).

    Notes
    -----
    ``yuv420p`` (what players expect) needs an even width and height; the frame size
    is never changed behind your back (``macro_block_size=1``).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        fps: float = 25.0,
        quality: float = 7.0,
        codec: str = "libx264",
        overwrite: bool = True,
        threads: int | None = None,
    ):
        super().__init__(path, overwrite)
        if not fps > 0:
            raise RenderError(f"{place(path)}: fps must be > 0, got {fps}")
        if not 1 <= quality <= 10:
            raise RenderError(f"{place(path)}: quality must be in 1..10, got {quality}")
        if not self.path.parent.is_dir():
            raise RenderError(f"{place(path)}: output folder {self.path.parent} does not exist")
        self.fps, self.quality, self.codec = float(fps), float(quality), codec
        self.threads = threads
        # Named, not created: ffmpeg creates it with the user's usual permissions.
        self._tmp = files.temporary_name(self.path, ".partial.mp4")
        self._writer: Any = None  # imageio's ffmpeg writer, opened at the first frame

    def write(self, frame: ArrayLike) -> None:
        """Append one (H, W, 3) uint8 frame."""
        files.check_interrupt()
        a = _check_frame(frame, self._size, place(self.path))
        if self._writer is None:
            self._open(a.shape[:2])
        try:
            self._writer.append_data(a)
        except Exception as err:
            raise RenderError(
                f"{place(self.path)}: ffmpeg failed at frame {self.count} ({err})"
            ) from err
        self.count += 1

    def _open(self, size) -> None:
        height, width = size
        if width % 2 or height % 2:
            raise RenderError(
                f"{place(self.path)}: MP4 (yuv420p) needs an even width and "
                f"height, got {width}x{height}"
            )
        import imageio.v2 as imageio

        self._size = size
        try:
            self._writer = imageio.get_writer(
                self._tmp,
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec=self.codec,
                quality=self.quality,
                macro_block_size=1,
                pixelformat="yuv420p",
                ffmpeg_log_level="error",
                output_params=[] if self.threads is None else ["-threads", str(self.threads)],
            )
        except (ImportError, RuntimeError, ValueError) as err:
            raise RenderError(
                f"{place(self.path)}: cannot start the MP4 writer ({err}); "
                f"pip install imageio imageio-ffmpeg"
            ) from err

    def _finish(self) -> None:
        if self._writer is None:
            raise RenderError(f"{place(self.path)}: no frames were written")
        self._writer.close()
        self._verify()
        files.commit(self._tmp, self.path, overwrite=self.overwrite)

    def _verify(self) -> None:
        # imageio does not report ffmpeg's exit status (a bad codec, a full disk): count
        # the packets of the finished file before calling it done.
        found, problem = count_frames(self._tmp)
        if problem or found != self.count:
            raise RenderError(
                f"{place(self.path)}: ffmpeg wrote {found} of {self.count} "
                f"frames ({self.codec}: {problem or 'frames missing'})"
            )

    def _discard(self) -> None:
        try:
            if self._writer is not None:
                self._writer.close()
        except Exception:  # ffmpeg may already be gone (Ctrl-C reaches it too)
            pass
        finally:
            self._tmp.unlink(missing_ok=True)


class PNGWriter(FrameWriter):
    """Write frames as numbered PNGs into a folder.

    Frames go to a hidden temporary folder inside `path` and are moved to
    ``{prefix}{index:05d}.png`` when the writer closes, all or none. With ``overwrite``
    existing regular files of the same names are replaced; without, a file of one of
    those names fails the move (``OutputError``). Other files in the folder are left
    alone.

    Parameters
    ----------
    path : path-like
        Destination folder; created if missing (its parent must exist).
    prefix : str
        File name before the frame number.
    start : int
        Number of the first frame.
    overwrite : bool
        Replace regular files of the frames' names (see above).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        prefix: str = "frame_",
        start: int = 0,
        overwrite: bool = True,
    ):
        super().__init__(path, overwrite)
        if not self.path.parent.is_dir():
            raise RenderError(f"{place(path)}: parent folder {self.path.parent} does not exist")
        if self.path.exists() and not self.path.is_dir():
            raise RenderError(f"{place(path)}: expected a folder for PNG frames, found a file")
        self._created = files.make_folder(self.path)
        self.prefix, self.start = prefix, int(start)
        self._tmp = files.temporary_folder(self.path)
        self.files: list[Path] = []

    def write(self, frame: ArrayLike) -> None:
        """Add one (H, W, 3) uint8 frame."""
        files.check_interrupt()
        a = _check_frame(frame, self._size, place(self.path))
        self._size = a.shape[:2]
        self.write_encoded(encode_png(a))

    def write_encoded(self, data: bytes) -> None:
        """Add one frame already encoded by :func:`encode_png` (e.g. by another process)."""
        files.check_interrupt()
        (self._tmp / self._name(self.count)).write_bytes(data)
        self.count += 1

    def _name(self, i: int) -> str:
        return f"{self.prefix}{self.start + i:05d}.png"

    def _finish(self) -> None:
        if self.count == 0:
            raise RenderError(f"{place(self.path)}: no frames were written")
        names = [self._name(i) for i in range(self.count)]
        self.files = files.commit_all(
            [(self._tmp / n, self.path / n) for n in names], overwrite=self.overwrite
        )
        self._tmp.rmdir()

    def _discard(self) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)
        if self._created:
            try:
                self.path.rmdir()  # only if still empty: never remove a user's files
            except OSError:
                pass


def encode_png(frame: ArrayLike) -> bytes:
    """The PNG file of one (H, W, 3) uint8 frame, as :class:`PNGWriter` writes it."""
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", _check_frame(frame, None, "PNG"), extension=".png")


def count_frames(path: str | os.PathLike[str]) -> tuple[int, str]:
    """Video frames (packets) of the MP4 at ``path``, counted without decoding, and
    ffmpeg's last complaint ("" when it read the file cleanly)."""
    import imageio_ffmpeg

    probe = subprocess.run(
        [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-hide_banner",
            "-nostdin",
            "-i",
            str(path),
            "-map",
            "0:v:0",
            "-c",
            "copy",
            "-f",
            "null",
            "-",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    counts = re.findall(r"frame=\s*(\d+)", probe.stderr)
    problem = ""
    if probe.returncode != 0:
        problem = (probe.stderr.strip().splitlines() or ["no output"])[-1]
    return (int(counts[-1]) if counts else 0), problem


def is_folder_output(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a folder of PNG frames: it ends in a separator or is an
    existing folder. Anything else names a file (docs/reliability.md, "Outputs")."""
    text = os.fspath(path)
    return text.endswith(("/", os.sep)) or Path(text).is_dir()


def open_writer(
    path: str | os.PathLike[str], *, fps: float = 25.0, quality: float = 7.0, overwrite: bool = True
) -> FrameWriter:
    """A writer chosen by the destination: a ``.mp4`` file, or numbered PNGs in a
    folder (a path ending in a separator, or an existing folder).

    A path with another suffix, or none, is refused: ``renders/out`` could mean either.
    """
    p = Path(os.fspath(path))
    if is_folder_output(path):
        return PNGWriter(p, overwrite=overwrite)
    if p.suffix.lower() == ".mp4":
        return MP4Writer(p, fps=fps, quality=quality, overwrite=overwrite)
    got = repr(p.suffix) if p.suffix else "(no suffix)"
    raise RenderError(
        f"{place(p)}: unknown output type {got}; expected a .mp4 file, or a folder "
        "for PNG frames (end the name with /)"
    )
