"""End-to-end rendering speed: animation + skinning + render + MP4 encode, against the
floor of the same renderer redrawing the same triangles with no per-frame work.

Run: .venv/bin/python benchmarks/bench_end_to_end.py [--agents 50 300]
     [--sizes 640x360 1280x720] [--frames 20] [--antialias 1] [--memory-frames 0]

Synthetic wandering agents (benchmarks/bench_animate.py) on the default catalog and
avatar, over a floor. In blocks of 5 frames taking turns: "end to end" is
``SceneRenderer.render_to`` into an MP4, what ``replay render`` runs (poses in chunks,
FK, skinning of all agents, vertex upload, draw, read back, encoding in a second
thread); "floor" is ``Renderer.render()`` drawing the uploaded buffers again. Medians of
the blocks are reported with the ratio end-to-end fps / floor fps.
``--memory-frames N`` then renders N frames end to end (first agent count and size, into
an MP4) and prints the process's resident memory along the way.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from bench_animate import wandering

from replay.pipeline import SceneRenderer
from replay.render.video import MP4Writer
from replay.scene import RenderOptions, Scene


def time_end_to_end(
    agents: int, width: int, height: int, frames: int, aa: int
) -> tuple[float, float]:
    """Seconds per frame, end to end and floor: blocks of 5 frames taking turns."""
    tracks = wandering(agents)
    scene = Scene(
        source="bench",
        log=Path("bench"),
        render=replace(RenderOptions(), width_px=width, height_px=height, antialias=aa),
    )
    e2e, floor = [], []
    with (
        SceneRenderer(scene, tracks=tracks) as r,
        tempfile.TemporaryDirectory() as tmp,
        MP4Writer(Path(tmp) / "bench.mp4", fps=30) as writer,
    ):
        r.render_to(writer, range(95, 100))  # warm-up: first upload, encoder start
        for block in range(100, 100 + frames, 5):
            start = time.perf_counter()
            r.render_to(writer, range(block, block + 5))
            e2e.append((time.perf_counter() - start) / 5)
            start = time.perf_counter()
            for _ in range(5):
                r.renderer.render()
            floor.append((time.perf_counter() - start) / 5)
    return float(np.median(e2e)), float(np.median(floor))


def rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def memory_run(agents: int, width: int, height: int, frames: int, aa: int) -> None:
    # Long enough a log that every frame is a different one.
    tracks = wandering(agents, seconds=frames / 30 + 2)
    scene = Scene(
        source="bench",
        log=Path("bench"),
        render=replace(RenderOptions(), width_px=width, height_px=height, antialias=aa),
    )
    marks = {10, frames // 2, frames}
    with (
        SceneRenderer(scene, tracks=tracks) as r,
        tempfile.TemporaryDirectory() as tmp,
        MP4Writer(Path(tmp) / "long.mp4", fps=30) as writer,
    ):
        for i in range(1, frames + 1):
            writer.write(r.frame(i - 1))
            if i in marks:
                print(f"after {i:5d} frames: {rss_mib():7.1f} MiB resident")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[50, 300])
    parser.add_argument("--sizes", nargs="+", default=["640x360", "1280x720"])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--antialias", type=int, default=1)
    parser.add_argument("--memory-frames", type=int, default=0)
    args = parser.parse_args()
    print(f"median of {args.frames} frames, antialias {args.antialias}")
    print(f"{'agents':>6s} {'size':>9s} {'end-to-end fps':>15s} {'floor fps':>10s} {'ratio':>6s}")
    for n in args.agents:
        for size in args.sizes:
            w, h = (int(v) for v in size.split("x"))
            e2e, floor = time_end_to_end(n, w, h, args.frames, args.antialias)
            print(f"{n:6d} {size:>9s} {1 / e2e:15.1f} {1 / floor:10.1f} {floor / e2e:6.2f}")
    if args.memory_frames:
        w, h = (int(v) for v in args.sizes[0].split("x"))
        memory_run(args.agents[0], w, h, args.memory_frames, args.antialias)


if __name__ == "__main__":
    main()
