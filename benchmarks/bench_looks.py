"""What the looks cost a frame: contact shadows, blended (fading) avatars, shadow maps,
and the ground-contact raise in the animator.

Run: .venv/bin/python benchmarks/bench_looks.py [--scene scenes/demo.toml]
     [--sizes 640x360 1280x720] [--frames 10] [--agents 300]

Renders: the scene's frames one configuration after the other in blocks of 5 frames
taking turns (so machine load falls on all alike), each a ``SceneRenderer.frame`` (pose,
skin, upload, draw, read back): "plain" has no contact shadows and an opaque avatar
material (the renderer before this work); "blend" only makes the avatar material
blended (what fading needs); "contact" adds the contact shadows (the default); "shadow
maps" is the default plus ``--shadows``. Medians of the blocks, and each against plain.

Animator: poses with FK for ``--agents`` synthetic wandering agents
(benchmarks/bench_animate.py), 30 frames, with and without the ground-contact body.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from bench_animate import wandering

from replay.animation.catalog import load_catalog
from replay.animation.schedule import animate
from replay.pipeline import SceneRenderer
from replay.render.ground_contact import default_body
from replay.scene import ASSETS, load_scene

HERE = Path(__file__).resolve().parents[1]
CONFIGS = {
    "plain": dict(contact_shadows=False, shadows=False, opaque=True),
    "blend": dict(contact_shadows=False, shadows=False, opaque=False),
    "contact": dict(contact_shadows=True, shadows=False, opaque=False),
    "shadow maps": dict(contact_shadows=True, shadows=True, opaque=False),
}


def renderer(scene, width, height, *, contact_shadows, shadows, opaque):
    render = replace(
        scene.render,
        width_px=width,
        height_px=height,
        contact_shadows=contact_shadows,
        shadows=shadows,
        backend="osmesa",
    )
    r = SceneRenderer(replace(scene, render=render))
    if opaque:  # before the first draw: pyrender reads the mode when it draws
        r.renderer._avatar.material.alphaMode = "OPAQUE"
    return r


def time_renders(scene, width: int, height: int, frames: int) -> dict:
    rs = {name: renderer(scene, width, height, **cfg) for name, cfg in CONFIGS.items()}
    try:
        start = rs["plain"].frame_index(8.0)
        for r in rs.values():
            r.frame(start)  # warm-up: first upload, shader compile
        times = {name: [] for name in rs}
        for block in range(start + 1, start + 1 + frames, 5):
            for name, r in rs.items():
                t = time.perf_counter()
                for f in range(block, block + 5):
                    r.frame(f)
                times[name].append((time.perf_counter() - t) / 5)
        return {name: float(np.median(v)) for name, v in times.items()}
    finally:
        for r in rs.values():
            r.close()


def time_ground(agents: int, repeats: int = 3) -> tuple[float, float]:
    catalog = load_catalog(ASSETS / "catalog.toml")
    tracks = wandering(agents)
    frames = np.arange(100, 130)
    out = []
    for body in (None, default_body(catalog.skeleton)):
        anim = animate(tracks, catalog, body=body)
        anim.poses(frames).global_joints()  # foot-lock blocks cached for both
        best = np.inf
        for _ in range(repeats):
            t = time.perf_counter()
            anim.poses(frames).global_joints()
            best = min(best, time.perf_counter() - t)
        out.append(best / len(frames))
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(HERE / "scenes" / "demo.toml"))
    ap.add_argument("--sizes", nargs="+", default=["640x360", "1280x720"])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--agents", type=int, default=300)
    args = ap.parse_args()
    scene = load_scene(args.scene)
    print(f"{args.scene}, {args.frames} frames from t = 8 s, medians of 5-frame blocks")
    print(f"{'size':>9}  {'configuration':<12} {'ms/frame':>9}  x plain")
    for size in args.sizes:
        w, h = (int(v) for v in size.split("x"))
        times = time_renders(scene, w, h, args.frames)
        for name, t in times.items():
            print(f"{size:>9}  {name:<12} {1000 * t:9.1f}  {t / times['plain']:6.2f}")
    without, with_body = time_ground(args.agents)
    print(
        f"animator, {args.agents} agents, poses + FK: {1000 * without:.2f} ms/frame without "
        f"the ground-contact body, {1000 * with_body:.2f} with ({with_body / without:.2f}x)"
    )


if __name__ == "__main__":
    main()
