"""Crowd animator throughput: poses (with FK) per second, batched vs a per-agent loop.

Run: .venv/bin/python benchmarks/bench_animate.py [--agents 300 1000] [--frames 30]

Synthetic agents wander (random heading and speed walks) with crouch and jump
interludes, on the default catalog. "batched" is one ``Animation.poses(frames)`` call plus
FK for all agents; "per-agent loop" calls the same code once per agent (what a
straightforward implementation does), on the same frames, in the same run. The
scheduling step (``animate``) is timed separately; it runs once per render.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from replay.animation.catalog import load_catalog
from replay.animation.schedule import animate
from replay.simlog.tracks import Tracks

CATALOG = Path(__file__).resolve().parents[1] / "assets" / "catalog.toml"


def wandering(agents: int, seconds: float = 60.0, dt: float = 0.1, seed: int = 0) -> Tracks:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds / dt) + 1) * dt
    heading = np.cumsum(rng.normal(0.0, 0.1, (len(t), agents)), axis=0)
    speed = np.clip(1.3 + np.cumsum(rng.normal(0.0, 0.05, (len(t), agents)), axis=0), 0, 3)
    speed[200:240, : agents // 5] = 0.0  # a fifth crouch for 4 s
    actions = np.where(speed > 2.2, 2, 1).astype(np.int16)
    actions[200:240, : agents // 5] = 3
    actions[400:410, agents // 5 : agents // 3] = 4  # some jump
    speed[400:410, agents // 5 : agents // 3] = 0.0
    step = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * (speed * dt)[..., None]
    return Tracks.from_dense(
        np.arange(agents),
        t,
        np.cumsum(step, axis=0),
        np.ones((len(t), agents), bool),
        actions,
        ("idle", "walk", "run", "crouch", "jump"),
        source="bench",
    )


def timed(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[300, 1000])
    parser.add_argument("--frames", type=int, default=30)
    args = parser.parse_args()
    catalog = load_catalog(CATALOG)
    frames = np.arange(500, 500 + args.frames)  # inside the crouch/jump interludes' span
    print(f"{args.frames} frames, FK included; best of 3")
    print(
        f"{'agents':>6s} {'schedule s':>10s} {'batched ms/frame':>17s} "
        f"{'poses/s':>10s} {'loop ms/frame':>14s} {'loop/batched':>13s}"
    )
    for n in args.agents:
        tracks = wandering(n)
        t_schedule = timed(lambda tracks=tracks: animate(tracks, catalog), repeat=1)
        anim = animate(tracks, catalog)

        def batched(anim=anim):
            anim.poses(frames).global_joints()

        def per_agent(anim=anim, n=n):
            for a in range(n):
                anim.poses(frames, [a]).global_joints()

        t_batch = timed(batched)
        t_loop = timed(per_agent, repeat=1)
        per_frame = t_batch / len(frames) * 1e3
        print(
            f"{n:6d} {t_schedule:10.2f} {per_frame:17.2f} {n * len(frames) / t_batch:10.0f} "
            f"{t_loop / len(frames) * 1e3:14.1f} {t_loop / t_batch:12.1f}x"
        )


if __name__ == "__main__":
    main()
