"""One render on a Dask cluster: frame ranges as tasks, encoded ranges back.

``replay render SCENE -o OUT --dask tcp://scheduler:8786`` (or ``--dask local`` for a
``distributed.LocalCluster`` on this machine) submits one task per range of the render
(replay.parallel: one second of video each). A worker runs
:func:`replay.parallel.render_range` — its own GL context, its ``SceneRenderer`` kept for
the render's next range — and returns the range encoded (an MP4 segment or PNG files);
the client joins them into the one output, the same bytes a render on one process
writes. Progress is counted as futures complete. A worker that dies has its ranges run
again elsewhere by the scheduler (``distributed.scheduler.allowed-failures`` times).

Workers get the log, the catalog and a building mesh either from the client (``ship``,
the default: the client reads them once and scatters them to every worker) or read them
from the scene's paths (``paths``: the same absolute paths must hold the same files on
every worker, e.g. a shared file system). docs/cluster.md: starting a scheduler and
workers, what a worker needs installed.
"""

from __future__ import annotations

import contextlib
import logging
import os

from distributed import WorkerPlugin

from replay.errors import RenderError
from replay.parallel import (
    THREAD_VARIABLES,
    Inputs,
    Output,
    Plan,
    range_error,
    render_range,
)

CONNECT_SECONDS = 20  # to reach the scheduler
WORKER_SECONDS = 60  # for a first worker to join


def render_on_dask(
    plan: Plan,
    path,
    *,
    address: str,
    inputs: Inputs | None = None,
    workers: int | None = None,
    progress=None,
    overwrite: bool = True,
) -> int:
    """Render ``plan`` into ``path`` on the Dask cluster at ``address`` ("local": a
    ``LocalCluster`` of ``workers`` processes, default one per core).

    ``inputs`` are shipped to the workers; None: they read the scene's paths. Returns the
    frames written; a failing range raises ``RenderError`` naming it. ``overwrite``: as
    the video writers'.
    """
    from distributed import Client, LocalCluster, as_completed

    ranges = plan.ranges
    with contextlib.ExitStack() as stack:
        stack.enter_context(_quiet("tornado.application"))
        if address == "local":
            n = workers or len(os.sched_getaffinity(0))
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",
                    silence_logs=logging.ERROR,
                    env={name: "1" for name in THREAD_VARIABLES},
                )
            )
            client = stack.enter_context(Client(cluster))
            # Ctrl-C reaches these workers too (one process group): the client handles it.
            client.register_plugin(_IgnoreCtrlC(), name="replay-ignore-ctrl-c")
        else:
            client = stack.enter_context(_connect(Client, address))
        _wait_for_workers(client, address)
        out = stack.enter_context(Output(plan, path, overwrite=overwrite))
        shipped = None
        if inputs is not None:  # a key of its own: equal inputs of another render may be
            shipped = client.scatter(inputs, broadcast=True, hash=False)  # released meanwhile
        futures = [
            client.submit(
                render_range, plan, frames, shipped, key=f"replay-{plan.token}-{i:06d}", pure=False
            )
            for i, frames in enumerate(ranges)
        ]
        stack.callback(_tidy, client, futures)
        index = {future.key: i for i, future in enumerate(futures)}
        for future in as_completed(futures):
            i = index[future.key]
            if future.status == "error":
                err = future.exception()
                raise range_error(plan, ranges[i], err) from err
            if future.status != "finished":  # cancelled: by the scheduler, or its data lost
                raise RenderError(f"{plan.describe(ranges[i])}: the cluster {future.status} it")
            out.put(i, future.result())
            if progress is not None:
                progress.update(len(ranges[i]))
        return out.count


def shipped_inputs(plan: Plan, tracks, catalog) -> Inputs:
    """What the client sends: the log and catalog it read, and the building mesh if the
    scene names one (walls from the log's geometry are built by each worker)."""
    b = plan.scene.building
    building = None
    if b.mesh is not None:
        from replay.render.building import load_building

        building = load_building(b.mesh, units=b.unit_m, up=b.up)
    return Inputs(tracks, catalog, building)


class _IgnoreCtrlC(WorkerPlugin):
    """Worker plugin: SIGINT ignored in a LocalCluster's worker processes, new ones too
    (each printed a KeyboardInterrupt traceback; the client ends them itself)."""

    def setup(self, worker) -> None:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        else:
            worker.loop.add_callback(signal.signal, signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _quiet(name: str):
    """Logger ``name`` silent in the block. distributed 2026.11's ``sync`` logs a
    NameError traceback from its event loop when Ctrl-C interrupts a wait; the failures
    that matter reach the client through the futures."""
    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _connect(client_class, address: str):
    try:
        return client_class(address, timeout=f"{CONNECT_SECONDS}s")
    except (OSError, TimeoutError, ValueError) as err:
        text = " ".join(str(err).split()) or type(err).__name__
        raise RenderError(f"--dask {address}: cannot reach a Dask scheduler ({text})") from err


def _wait_for_workers(client, address: str) -> None:
    try:
        client.wait_for_workers(1, timeout=WORKER_SECONDS)
    except TimeoutError as err:
        raise RenderError(
            f"--dask {address}: no worker joined the scheduler in {WORKER_SECONDS} s; "
            "start some with: dask worker ADDRESS --nthreads 1 (docs/cluster.md)"
        ) from err


def _tidy(client, futures) -> None:
    """Cancel what is left of the render (an error, Ctrl-C). Each worker keeps its
    renderer until a range of another render comes: closing it from here (another thread
    than the one that made its GL context) broke the next context that worker made."""
    with contextlib.suppress(Exception):
        client.cancel(futures)
