"""A cold ``replay frame`` on a long log and on a short one of the same crowd.

Issue 11's target: one frame of a 300-agent, 10-minute log costs <= 3 s beyond process
start-up, and about as much (within 20 %) as the same frame of a 1-minute log of the
same crowd. This writes both logs (native format, 10 ticks a second, 300 agents
wandering a 60 m x 40 m hall, a fifth of them standing at any tick, no action column:
idle / walk / run are derived from speed, as for a JuPedSim run) into a temporary
folder, then

1. times ``replay frame LOG --time T -o out.png`` in a fresh process for each log,
   taking turns, with ``replay --help`` as the start-up baseline, ``--repeat`` times;
2. times the stages of the same frame inside one process (reading the log, the
   catalog, the animation's per-log timeline, the building, avatar and GL set-up, the
   frame itself, writing the PNG), to say where the time goes.

Run: ``.venv/bin/python benchmarks/bench_frame.py [--agents 300] [--minutes 10 1]
[--time 30] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

from replay.simlog.native import write_native
from replay.simlog.tracks import Geometry, Tracks

TICK = 0.1
HALL = (60.0, 40.0)


def crowd(n_agents: int, seconds: float, *, seed: int = 0) -> Tracks:
    """``n_agents`` wandering the hall for ``seconds``: 1.2 m/s, turning smoothly, 20 %
    of them standing at any tick; the same crowd for any length (the first ticks of a
    longer log are those of a shorter one)."""
    rng = np.random.default_rng(seed)
    n = round(seconds / TICK) + 1
    longest = max(n, round(600 / TICK) + 1)  # draw for 10 minutes: one crowd, any length
    turn = rng.normal(0, 0.15, (longest, n_agents))[:n]
    stand = (rng.random((longest, n_agents)) < 0.2)[:n]
    heading = np.cumsum(turn, axis=0) + rng.uniform(0, 2 * np.pi, n_agents)
    step = (TICK * np.where(stand, 0.0, 1.2))[..., None] * np.stack(
        [np.cos(heading), np.sin(heading)], axis=-1
    )
    start = rng.uniform([5, 5], [HALL[0] - 5, HALL[1] - 5], (n_agents, 2))
    free = start + np.cumsum(step, axis=0)
    # Fold the free walk back into the hall (a smooth reflection at the walls).
    half = np.array(HALL) / 2
    pos = np.round(half + (half - 1.0) * np.sin((free - half) / (half - 1.0)), 3)
    return Tracks.from_dense(
        np.arange(1, n_agents + 1),
        np.round(np.arange(n) * TICK, 6),
        pos,
        np.ones((n, n_agents), dtype=bool),
        geometry=Geometry(walkable=shapely.box(0, 0, *HALL)),
        source="crowd",
    )


def cpu_seconds() -> float:
    """User + system CPU seconds of this process's finished children so far."""
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def time_processes(logs: dict, at: float, out: Path, repeat: int):
    """Wall and CPU seconds of ``replay frame`` per log and of ``replay --help``,
    taking turns."""
    replay = [sys.executable, "-m", "replay"]
    cmds = {"replay --help (start-up)": replay + ["--help"]}
    for name, path in logs.items():
        cmds[f"replay frame, {name}"] = replay + [
            "frame", str(path), "--time", f"{at:g}", "-o", str(out), "--force"
        ]  # fmt: skip
    seconds: dict[str, list[float]] = {name: [] for name in cmds}
    cpu: dict[str, list[float]] = {name: [] for name in cmds}
    subprocess.run(cmds["replay --help (start-up)"], check=True, capture_output=True)
    for _ in range(repeat):
        for name, cmd in cmds.items():
            start, used = time.perf_counter(), cpu_seconds()
            subprocess.run(cmd, check=True, capture_output=True)
            seconds[name].append(time.perf_counter() - start)
            cpu[name].append(cpu_seconds() - used)
    return seconds, cpu


def time_stages(path: Path, at: float, out: Path) -> dict[str, float]:
    """Seconds of each stage of one cold frame, in this process."""
    from replay.animation.schedule import animate
    from replay.pipeline import SceneRenderer
    from replay.render.snapshot import write_png
    from replay.scene import load_scene, load_scene_catalog, load_tracks

    stages: dict[str, float] = {}

    def lap(name, start):
        stages[name] = time.perf_counter() - start
        return time.perf_counter()

    t = time.perf_counter()
    scene = load_scene(path)
    tracks = load_tracks(scene)
    t = lap("read the log", t)
    catalog = load_scene_catalog(scene)
    t = lap("motion catalog", t)
    animate(tracks, catalog, scene.animation)
    t = lap("animation timeline (per log)", t)
    with SceneRenderer(scene, tracks=tracks) as r:
        # It loads the catalog and builds the timeline again (timed alone above).
        t = lap("SceneRenderer set-up: the two above + building, avatar, GL", t)
        image = r.frame(r.frame_index(at))
        t = lap("the frame (window, poses, skinning, draw)", t)
        write_png(out, image)
        lap("PNG", t)
    return stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=300)
    parser.add_argument("--minutes", type=float, nargs="+", default=[10, 1])
    parser.add_argument("--time", type=float, default=30.0, help="the frame's time, s")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        logs = {}
        for minutes in args.minutes:
            path = Path(tmp) / f"crowd_{minutes:g}min.rlog"
            write_native(path, crowd(args.agents, minutes * 60))
            logs[f"{minutes:g} min"] = path
            rows = args.agents * (round(minutes * 60 / TICK) + 1)
            print(f"{path.name}: {rows:,} rows, {path.stat().st_size / 1e6:.1f} MB")
        out = Path(tmp) / "frame.png"
        seconds, cpu = time_processes(logs, args.time, out, args.repeat)
        load = os.getloadavg()[0]
        print(f"\ncold processes, {args.repeat} runs each taking turns (load average {load:.1f})")
        print(
            f"{'command':<30} {'median s':>9} {'best s':>7} {'beyond start-up':>16}"
            f" {'CPU s':>7} {'CPU beyond':>11}"
        )
        start_up = "replay --help (start-up)"
        base, cpu_base = (statistics.median(v[start_up]) for v in (seconds, cpu))
        beyond = {}
        for name, values in seconds.items():
            med, used = statistics.median(values), statistics.median(cpu[name])
            beyond[name] = (med - base, used - cpu_base)
            print(
                f"{name:<30} {med:9.2f} {min(values):7.2f} {med - base:16.2f}"
                f" {used:7.2f} {used - cpu_base:11.2f}"
            )
        names = [n for n in beyond if n.startswith("replay frame")]
        if len(names) >= 2:
            wall = beyond[names[0]][0] / max(beyond[names[-1]][0], 1e-9)
            used = beyond[names[0]][1] / max(beyond[names[-1]][1], 1e-9)
            print(
                f"{names[0]} / {names[-1]} beyond start-up: {wall:.2f}x wall, {used:.2f}x CPU "
                "(target <= 1.20)"
            )
        print(f"\nstages of one cold frame at t = {args.time:g} s, in one process")
        stages = {name: time_stages(path, args.time, out) for name, path in logs.items()}
        print(f"{'stage':<58}" + "".join(f"{name:>10}" for name in stages))
        for stage in next(iter(stages.values())):
            print(f"{stage:<58}" + "".join(f"{s[stage]:10.2f}" for s in stages.values()))


if __name__ == "__main__":
    main()
