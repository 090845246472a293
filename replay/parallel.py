"""One render on several processes: frame ranges, the worker entry point, the output.

A render's frames are split into contiguous ranges of one segment each (one second of
video, replay.render.segments). A worker renders a range with the pipeline's own API —
``SceneRenderer(scene)`` once per process, then ``render_to(writer, frames)`` for each of
its ranges — and returns it encoded: an MP4 segment, or the range's PNG files. The client
writes the one output from them: the segments joined without re-encoding, or the PNG
files in frame order. Every range is rendered and encoded the same way on one process,
so a render's output does not depend on ``jobs`` (PNG bytes and MP4 bytes alike).

Workers are spawned, not forked: forking after a GL context exists hangs, and each worker
opens its own context. Each asks only for its frames; today it still schedules the whole
log once (the schedule is not windowed yet), which costs time but not correctness.
:func:`render_range` is also what Dask workers run (replay.cluster).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import queue
import signal
import sys
import tempfile
import threading
import uuid
import warnings
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from replay import files
from replay.animation.catalog import Catalog, CatalogWarning
from replay.errors import RenderError
from replay.pipeline import FrameGrid, SceneRenderer, frame_range
from replay.render.segments import JoinedMP4, segment_frames, segment_writer
from replay.render.video import PNGWriter, encode_png
from replay.scene import Scene, load_scene_catalog, load_tracks
from replay.simlog import Tracks
from replay.simlog.validate import LogWarning

if TYPE_CHECKING:
    import trimesh

KINDS = ("mp4", "png")


@dataclass(frozen=True)
class Plan:
    """What one render makes, decided before any frame is drawn.

    ``scene`` has its file paths made absolute (workers may run elsewhere); ``grid`` is
    the log's frame grid; ``frames`` the indices rendered; ``kind`` "mp4" or "png";
    ``segment`` frames per range; ``token`` tells this render's workers apart.
    """

    scene: Scene
    grid: FrameGrid
    frames: range
    kind: str
    segment: int
    token: str = field(default_factory=lambda: uuid.uuid4().hex)

    @property
    def fps(self) -> float:
        return self.scene.animation.fps

    @property
    def ranges(self) -> list[range]:
        """Contiguous ranges of ``segment`` frames from the render's first frame; a shorter
        tail joins the range before it (segments shorter than x264's B-frame delay would
        start at another decoding offset, leaving a gap in the joined file's timestamps)."""
        f, n = self.frames, self.segment
        starts = list(range(0, len(f), n))
        if len(starts) > 1 and len(f) - starts[-1] < n:
            starts.pop()
        return [f[a:b] for a, b in zip(starts, starts[1:] + [len(f)], strict=True)]

    def describe(self, frames: range) -> str:
        """``'frames 60-89 (2.00-2.97 s)'``: a range as error messages name it."""
        t0, t1 = self.grid.frame_time([frames[0], frames[-1]])
        return f"frames {frames[0]}-{frames[-1]} ({t0:.2f}-{t1:.2f} s)"


@dataclass(frozen=True)
class Inputs:
    """A scene's inputs read by the client, shipped to workers that cannot see its files."""

    tracks: Tracks
    catalog: Catalog
    building: trimesh.Trimesh | None = None  # when the scene names a mesh


@dataclass(frozen=True)
class RangeResult:
    """A rendered range: an MP4 segment's bytes, or one PNG file's bytes per frame, and
    the log and catalog warnings the worker raised (category, message)."""

    frames: int
    data: bytes | list[bytes]
    warnings: list[tuple[type, str]]


def plan_render(
    scene: Scene, kind: str, *, seconds: float | None = None
) -> tuple[Plan, Tracks, Catalog]:
    """Read the log and the catalog (their errors and warnings come here, once) and
    decide the frames and ranges; ``seconds`` of video per range (default: a segment)."""
    if kind not in KINDS:
        raise RenderError(f"output kind must be one of {', '.join(KINDS)}, got {kind!r}")
    scene = _absolute(scene)
    tracks = load_tracks(scene)
    catalog = load_scene_catalog(scene)
    grid = FrameGrid.of(tracks, scene.animation)
    frames = frame_range(grid, scene.render.start_s, scene.render.end_s)
    fps = scene.animation.fps
    length = segment_frames(fps) if seconds is None else segment_frames(fps, seconds=seconds)
    return Plan(scene, grid, frames, kind, length), tracks, catalog


def render(
    plan: Plan,
    path,
    *,
    jobs: int = 1,
    progress=None,
    tracks: Tracks | None = None,
    overwrite: bool = True,
) -> int:
    """Render ``plan`` into ``path`` (an MP4 file or a PNG folder) on ``jobs`` processes.

    ``jobs=1`` renders here, reusing ``tracks`` when given; more start that many spawned
    workers. ``progress`` (e.g. a tqdm bar) gets ``update(frames)``. Returns the frames
    written. A failing range raises ``RenderError`` naming it; nothing appears under
    ``path`` unless every frame was written. ``overwrite``: as the video writers'.
    """
    ranges = plan.ranges
    jobs = max(1, min(int(jobs), len(ranges)))
    with Output(plan, path, overwrite=overwrite) as out:
        if jobs == 1:
            with SceneRenderer(plan.scene, tracks=tracks) as renderer:
                for i, frames in enumerate(ranges):
                    out.render_here(i, renderer, frames, progress)
        else:
            _render_on_processes(plan, ranges, out, jobs, progress)
        return out.count


# ------------------------------------------------------------------ output
class Output:
    """The render's one output, fed range by range in any order (context manager)."""

    def __init__(self, plan: Plan, path, *, overwrite: bool = True):
        self.plan = plan
        n = len(plan.ranges)
        self.writer: JoinedMP4 | PNGWriter
        if plan.kind == "mp4":
            self.writer = JoinedMP4(path, segments=n, fps=plan.fps, overwrite=overwrite)
        else:
            self.writer = PNGWriter(path, overwrite=overwrite)
        self._pending: dict[int, RangeResult] = {}  # PNG ranges waiting for earlier ones
        self._next = 0
        self._warned: set[str] = set()

    @property
    def count(self) -> int:
        return self.writer.count

    def render_here(self, index: int, renderer: SceneRenderer, frames: range, progress) -> None:
        """Render range ``index`` on this process, straight into the output."""
        if isinstance(self.writer, PNGWriter):
            renderer.render_to(self.writer, frames, progress=progress)
            self._next += 1
            return
        p = self.plan
        with segment_writer(
            self.writer.segment_path(index), fps=p.fps, quality=p.scene.render.quality
        ) as segment:
            n = renderer.render_to(segment, frames, progress=progress)
        self.writer.add(index, n)

    def put(self, index: int, result: RangeResult) -> None:
        """Range ``index`` rendered elsewhere."""
        for category, message in result.warnings:
            if message not in self._warned:
                self._warned.add(message)
                warnings.warn(message, category, stacklevel=2)
        if isinstance(self.writer, JoinedMP4):
            assert isinstance(result.data, bytes)  # one segment
            self.writer.add(index, result.frames, result.data)
            return
        self._pending[index] = result
        while self._next in self._pending:  # PNG files are numbered in frame order
            pngs = self._pending.pop(self._next).data
            assert isinstance(pngs, list)  # one PNG file's bytes per frame
            for data in pngs:
                self.writer.write_encoded(data)
            self._next += 1

    def __enter__(self) -> Output:
        return self

    def __exit__(self, *exc) -> None:
        self.writer.__exit__(*exc)


# ------------------------------------------------------------------ workers
_LOCK = threading.Lock()  # ranges take turns on a process, each thread with its own GL
_CURRENT = threading.local()  # .token, .renderer: made, used and closed by one thread only
_PROGRESS: list = []  # the client's progress queue, in a --jobs worker


def render_range(plan: Plan, frames: range, inputs: Inputs | None = None) -> RangeResult:
    """Render ``frames`` of ``plan`` and return them encoded (the worker entry point).

    The process keeps its ``SceneRenderer`` for the next range of the same plan, and
    until a range of another plan comes (or the process ends).
    ``inputs`` replace reading the scene's files (Dask workers on other machines).
    """
    with _LOCK, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        warnings.simplefilter("always", CatalogWarning)
        renderer = _renderer(plan, inputs)
        progress = _QueueProgress(_PROGRESS[0]) if _PROGRESS else None
        data: bytes | list[bytes]
        if plan.kind == "png":
            sink = _EncodedPNGs()
            n = renderer.render_to(sink, frames, progress=progress)
            data = sink.data
        else:
            with tempfile.TemporaryDirectory(prefix="replay-segment-") as tmp:
                path = Path(tmp) / "segment.mp4"
                with segment_writer(path, fps=plan.fps, quality=plan.scene.render.quality) as w:
                    n = renderer.render_to(w, frames, progress=progress)
                data = path.read_bytes()
    found = [
        (w.category, str(w.message))
        for w in caught
        if issubclass(w.category, LogWarning | CatalogWarning)
    ]
    return RangeResult(n, data, found)


def _renderer(plan: Plan, inputs: Inputs | None) -> SceneRenderer:
    """This thread's renderer for ``plan``; the one of an earlier render is closed here
    (a GL context closed by another thread broke the next one made: the worker died)."""
    if getattr(_CURRENT, "token", None) != plan.token:
        previous = getattr(_CURRENT, "renderer", None)
        _CURRENT.token = _CURRENT.renderer = None
        if previous is not None:
            previous.close()
        if inputs is None:
            _CURRENT.renderer = SceneRenderer(plan.scene)
        else:
            _CURRENT.renderer = SceneRenderer(
                plan.scene, tracks=inputs.tracks, catalog=inputs.catalog, building=inputs.building
            )
        _CURRENT.token = plan.token
    return _CURRENT.renderer


class _EncodedPNGs:
    """A frame writer that keeps each frame's PNG bytes."""

    def __init__(self):
        self.data: list[bytes] = []

    def write(self, frame) -> None:
        self.data.append(encode_png(frame))


class _QueueProgress:
    def __init__(self, q):
        self.queue = q

    def update(self, n: int = 1) -> None:
        self.queue.put(n)


def worker_threads(jobs: int, cores: int | None = None) -> int:
    """Threads each of ``jobs`` workers may use (llvmpipe, BLAS): the cores shared out."""
    cores = cores or len(os.sched_getaffinity(0))
    return max(1, cores // max(1, jobs))


THREAD_VARIABLES = ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _die_with_the_client() -> None:
    """A worker ends when its client does, even by SIGKILL (then nothing else can end
    it: it would render its range on, holding the client's stderr open). Linux only
    (prctl PR_SET_PDEATHSIG); elsewhere a worker ends at its next task."""
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    parent = multiprocessing.parent_process()
    if parent is not None and os.getppid() != parent.pid:  # the client died before that
        os._exit(1)


def _start_worker(threads: int, progress) -> None:
    _die_with_the_client()
    # Ctrl-C goes to the whole process group: the client alone handles it (and ends us).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in THREAD_VARIABLES:  # before the GL context and BLAS start their threads
        os.environ.setdefault(name, str(threads))
    if progress is not None:
        _PROGRESS.append(progress)


def _render_on_processes(plan: Plan, ranges: list[range], out: Output, jobs: int, progress):
    context = multiprocessing.get_context("spawn")
    updates = context.Queue() if progress is not None else None
    pool = ProcessPoolExecutor(
        max_workers=jobs,
        mp_context=context,
        initializer=_start_worker,
        initargs=(worker_threads(jobs), updates),
    )
    stop = threading.Event()
    reader = None
    if updates is not None:
        reader = threading.Thread(target=_forward, args=(updates, progress, stop), daemon=True)
        reader.start()
    finished = False
    try:
        # submit() starts the worker processes: a signal waits until they are started.
        with files.signals_deferred():
            futures = {
                pool.submit(render_range, plan, frames): i for i, frames in enumerate(ranges)
            }
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for future in sorted(done, key=futures.__getitem__):
                i = futures[future]
                out.put(i, _outcome(future, plan, ranges[i]))
        finished = True
    finally:
        if not finished:
            _terminate(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        stop.set()
        if reader is not None and updates is not None:
            reader.join()
            if finished:  # the workers have exited, their last updates are in the pipe
                _forward(updates, progress, None)
            updates.close()


def _forward(updates, progress, stop: threading.Event | None) -> None:
    """Pass the workers' frame counts to ``progress`` until ``stop`` is set (None: until
    the queue is empty). A progress display that fails stops being updated, nothing else."""
    while stop is None or not stop.is_set():
        try:
            n = updates.get(timeout=0.2 if stop is not None else 0.05)
        except queue.Empty:
            if stop is None:
                return
            continue
        except (EOFError, OSError):  # the queue was closed under us
            return
        try:
            progress.update(n)
        except Exception:
            return


def _outcome(future, plan: Plan, frames: range) -> RangeResult:
    try:
        return future.result()
    except Exception as err:
        raise range_error(plan, frames, err) from err


def range_error(plan: Plan, frames: range, err: BaseException) -> RenderError:
    """A range's failure as one line naming the range (a worker's error, or its death)."""
    if isinstance(err, BrokenProcessPool):
        what = "a worker process stopped unexpectedly (killed, or out of memory?)"
    else:
        what = f"{type(err).__name__}: {err}"
    return RenderError(" ".join(f"{plan.describe(frames)}: {what}".split()))


def _terminate(pool: ProcessPoolExecutor) -> None:
    """End the workers now (an error or Ctrl-C): their ranges are no longer wanted."""
    if hasattr(pool, "terminate_workers"):  # Python 3.14
        pool.terminate_workers()
        return
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.terminate()


def _absolute(scene: Scene) -> Scene:
    """The scene with its file paths absolute, as a worker anywhere resolves them."""
    building = scene.building
    if building.mesh is not None:
        building = replace(building, mesh=Path(building.mesh).absolute())
    return replace(
        scene,
        log=Path(scene.log).absolute(),
        catalog=Path(scene.catalog).absolute(),
        building=building,
    )
