"""Rendering on every core: ``--jobs 1`` against ``--jobs 2`` (and ``--dask local``).

Run: .venv/bin/python benchmarks/bench_parallel.py [--agents 100 300] [--seconds 8]
     [--size 1280x720] [--antialias 2] [--repeat 2] [--dask]

Synthetic wandering crowds (benchmarks/bench_animate.py), written as native logs and
rendered as a new user's ``replay render LOG -o OUT.mp4 --jobs N`` does: the same
``replay.parallel`` calls, timed from reading the log to the joined MP4 (worker start-up,
each worker's schedule and GL set-up, encoding and joining included). The runs of one
crowd take turns (1, 2, 1, 2 ...); the best of ``--repeat`` is reported for each and
the speed-up is ``jobs 1`` time / ``jobs 2`` time. "set-up" is one process building its
``SceneRenderer`` (log, catalog, schedule, GL context): the part every worker repeats
while the schedule is computed for the whole log.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from bench_animate import wandering

from replay.parallel import plan_render, render
from replay.pipeline import SceneRenderer, with_overrides
from replay.scene import load_scene
from replay.simlog.native.writer import write_native


def timed_render(scene, out: Path, *, jobs: int | None = None, dask: bool = False) -> float:
    start = time.perf_counter()
    plan, tracks, catalog = plan_render(scene, "mp4")
    if dask:
        from replay.cluster import render_on_dask, shipped_inputs

        render_on_dask(
            plan, out, address="local", workers=2, inputs=shipped_inputs(plan, tracks, catalog)
        )
    else:
        render(plan, out, jobs=jobs, tracks=tracks)
    seconds = time.perf_counter() - start
    out.unlink()
    return seconds


def setup_seconds(scene) -> float:
    start = time.perf_counter()
    with SceneRenderer(scene):
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[100, 300])
    parser.add_argument("--seconds", type=float, default=8.0, help="of video rendered")
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--antialias", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--dask", action="store_true", help="also a 2-worker LocalCluster")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    print(f"{args.seconds:g} s of video at 30 fps, {args.size}, antialias {args.antialias}; ")
    print(f"best of {args.repeat}; {os.cpu_count()} cores; load {os.getloadavg()[0]:.2f} at start")
    head = f"{'agents':>6s} {'set-up s':>9s} {'jobs 1 s':>9s} {'jobs 2 s':>9s} {'speed-up':>9s}"
    print(head + (f" {'dask 2 s':>9s} {'speed-up':>9s}" if args.dask else ""))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for n in args.agents:
            log = write_native(tmp / f"crowd{n}.rlog", wandering(n, seconds=args.seconds + 1))
            scene = with_overrides(
                load_scene(log), width_px=width, height_px=height, antialias=args.antialias
            )
            scene = with_overrides(scene, end_s=args.seconds - 1 / 30)
            runs = {"1": [], "2": [], "dask": []}
            for _ in range(args.repeat):
                runs["1"].append(timed_render(scene, tmp / "out.mp4", jobs=1))
                runs["2"].append(timed_render(scene, tmp / "out.mp4", jobs=2))
                if args.dask:
                    runs["dask"].append(timed_render(scene, tmp / "out.mp4", dask=True))
                done = ", ".join(f"{k}: {v[-1]:.2f} s" for k, v in runs.items() if v)
                print(f"  ({n} agents, a run each: {done}; load {os.getloadavg()[0]:.2f})")
            one, two = min(runs["1"]), min(runs["2"])
            line = f"{n:6d} {setup_seconds(scene):9.2f} {one:9.2f} {two:9.2f} {one / two:8.2f}x"
            if args.dask:
                line += f" {min(runs['dask']):9.2f} {one / min(runs['dask']):8.2f}x"
            print(line, flush=True)
    print(f"load {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
