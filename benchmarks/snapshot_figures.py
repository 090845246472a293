"""What the snapshot comparison sees: one agent missing, one moved 1 m, EGL against OSMesa.

Renders a scene's frame (default: the demo at t = 8 s) at 640x360 and 1280x720 on OSMesa
as the golden image, then the same frame with one agent's rows deleted from the log, with
them moved 1 m along x, and on EGL (a subprocess: the backend is chosen before GL is
imported), and prints for each the share of differing pixels, the largest connected
region of them and the verdict of ``replay snapshot``'s defaults.

Run (repository root):
    .venv/bin/python benchmarks/snapshot_figures.py [--scene scenes/demo.toml] [--time 8]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))

from replay.pipeline import SceneRenderer, with_overrides  # noqa: E402
from replay.render.snapshot import (  # noqa: E402
    MAX_REGION,
    PIXEL_THRESHOLD,
    TOLERANCE,
    compare,
    read_png,
    region_limit,
    write_png,
)
from replay.scene import load_scene, load_tracks  # noqa: E402

SIZES = ((640, 360), (1280, 720))


def render(scene, time: float, tracks=None) -> np.ndarray:
    with SceneRenderer(scene, tracks=tracks) as r:
        return r.frame(r.frame_index(time))


def edited(tracks, agent: int, *, shift=None):
    """``tracks`` without agent index ``agent``'s rows, or with them moved by ``shift``."""
    rows = tracks.rows
    mine = rows.agent == agent
    if shift is None:
        return replace(tracks, rows=rows.take(~mine))
    xy = rows.xy.copy()
    xy[mine] += shift
    return replace(tracks, rows=replace(rows, xy=xy))


def visible_agent(tracks, time: float) -> int:
    """The agent present at ``time`` nearest the middle of where agents are then."""
    tick = int(np.argmin(np.abs(tracks.times - time)))
    lo, hi = tracks.tick_starts[tick], tracks.tick_starts[tick + 1]
    xy, agents = tracks.rows.xy[lo:hi], tracks.rows.agent[lo:hi]
    return int(agents[np.argmin(np.linalg.norm(xy - xy.mean(axis=0), axis=1))])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(HERE / "scenes" / "demo.toml"))
    ap.add_argument("--time", type=float, default=8.0)
    ap.add_argument("--egl-to", help=argparse.SUPPRESS)  # the subprocess: write and exit
    ap.add_argument("--size", help=argparse.SUPPRESS)
    args = ap.parse_args()
    base = load_scene(args.scene)
    if args.egl_to:
        w, h = (int(v) for v in args.size.split("x"))
        scene = with_overrides(base, width_px=w, height_px=h, backend="egl")
        write_png(args.egl_to, render(scene, args.time))
        return 0
    tracks = load_tracks(base)
    agent = visible_agent(tracks, args.time)
    print(f"{args.scene} at t = {args.time:g} s; agent id {tracks.agent_ids[agent]} edited")
    print(
        f"defaults: pixel threshold {PIXEL_THRESHOLD}, tolerance {TOLERANCE:.3%}, "
        f"largest region <= {MAX_REGION:.4%} of the pixels"
    )
    print(f"{'size':>9}  {'case':<16} {'differ':>9} {'region px':>9}  old verdict  new verdict")
    for w, h in SIZES:
        scene = with_overrides(base, width_px=w, height_px=h, backend="osmesa")
        golden = render(scene, args.time)
        with tempfile.TemporaryDirectory() as tmp:
            egl = Path(tmp) / "egl.png"
            subprocess.run(
                [sys.executable, __file__, "--scene", args.scene, "--time", str(args.time)]
                + ["--egl-to", str(egl), "--size", f"{w}x{h}"],
                check=True,
                # The parent's renderer set PYOPENGL_PLATFORM, which would win over egl.
                env={k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"},
            )
            cases = {
                "identical": render(scene, args.time),
                "agent missing": render(scene, args.time, edited(tracks, agent)),
                "agent moved 1 m": render(scene, args.time, edited(tracks, agent, shift=(1, 0))),
                "EGL vs OSMesa": read_png(egl),
            }
        limit = region_limit(w * h)
        for case, image in cases.items():
            d = compare(image, golden)
            old = "pass" if d.share <= TOLERANCE else "FAIL"
            new = "pass" if d.share <= TOLERANCE and d.region <= limit else "FAIL"
            print(
                f"{w}x{h:<4}  {case:<16} {d.share:>9.4%} {d.region:>9d}  {old:<11}  {new}"
                f"  (limit {limit} px)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
