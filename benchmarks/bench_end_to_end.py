"""End-to-end rendering speed: animation + skinning + render + MP4 encode, against the
floor of the same renderer redrawing the same triangles with no per-frame work.

Run: .venv/bin/python benchmarks/bench_end_to_end.py [--agents 50 300]
     [--sizes 640x360 1280x720] [--frames 20] [--antialias 1]

Synthetic wandering agents (benchmarks/bench_animate.py) on the default catalog and
avatar, over a floor. Per frame, in turns: "end to end" is ``SceneRenderer.frame`` (poses
in chunks, FK, skinning of all agents, vertex upload, draw, read back) plus writing the
frame to an MP4; "floor" is ``Renderer.render()`` drawing the uploaded buffers again.
Medians per frame are reported with the ratio end-to-end fps / floor fps.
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
from replay.scene import RenderOptions, Scene
from replay.video import MP4Writer


def measure(agents: int, width: int, height: int, frames: int, aa: int) -> tuple[float, float]:
    tracks = wandering(agents)
    scene = Scene(source="bench", log=Path("bench"),
                  render=replace(RenderOptions(), width=width, height=height, antialias=aa))
    e2e, floor = [], []
    with SceneRenderer(scene, tracks=tracks) as r, tempfile.TemporaryDirectory() as tmp, \
            MP4Writer(Path(tmp) / "bench.mp4", fps=30) as writer:
        writer.write(r.frame(100))  # warm-up: first upload, encoder start
        for index in range(101, 101 + frames):
            start = time.perf_counter()
            writer.write(r.frame(index))
            e2e.append(time.perf_counter() - start)
            start = time.perf_counter()
            r.renderer.render()
            floor.append(time.perf_counter() - start)
    return float(np.median(e2e)), float(np.median(floor))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[50, 300])
    parser.add_argument("--sizes", nargs="+", default=["640x360", "1280x720"])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--antialias", type=int, default=1)
    args = parser.parse_args()
    print(f"median of {args.frames} frames, antialias {args.antialias}")
    print(f"{'agents':>6s} {'size':>9s} {'end-to-end fps':>15s} {'floor fps':>10s} "
          f"{'ratio':>6s}")
    for n in args.agents:
        for size in args.sizes:
            w, h = (int(v) for v in size.split("x"))
            e2e, floor = measure(n, w, h, args.frames, args.antialias)
            print(f"{n:6d} {size:>9s} {1 / e2e:15.1f} {1 / floor:10.1f} {floor / e2e:6.2f}")


if __name__ == "__main__":
    main()
