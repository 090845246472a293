"""Frames per second of the avatar render paths, side by side in one process.

Run: .venv/bin/python benchmarks/bench_render.py [--frames 8] [--agents 50 300]
     [--sizes 640x360 1280x720] [--antialias 1] [--memory-frames 0]

For each agent count and image size, N capsule "avatars" of about 3,000 triangles
each stand on a floor and sway every frame; the time per frame covers making the
vertices, sending them to GL, drawing and reading the image back. The three paths
take turns frame by frame and the median time per frame is reported:

merged   replay.render.renderer.Renderer: one mesh for all avatars, its vertex buffer rewritten
         in place each frame (glBufferSubData).
static   the floor: the same Renderer drawing the same buffers again without any
         per-frame vertex work or upload (pyrender drawing static triangles).
naive    one pyrender Node per avatar, removed and re-created every frame.

It prints fps and the ratios merged/static and merged/naive. ``--memory-frames N``
also renders N frames of the merged path (first agent count and size) and prints RSS
at the start and the end.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import trimesh

from replay.render import glcompat
from replay.render.renderer import Renderer, downsample, overview

TRIANGLES = 3000


def avatar() -> trimesh.Trimesh:
    """A standing capsule with at least TRIANGLES faces, feet at y = 0."""
    n = 8
    while len(trimesh.creation.capsule(count=[n, n]).faces) < TRIANGLES:
        n += 1
    cap = trimesh.creation.capsule(height=1.3, radius=0.25, count=[n, n])
    cap.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
    cap.apply_translation((0, 0.9, 0))
    return cap


class Crowd:
    """N avatars on a square grid; `vertices(f)` sways them, vectorised over all."""

    def __init__(self, n: int):
        self.mesh = avatar()
        side = int(np.ceil(np.sqrt(n)))
        grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
        self.origins = np.c_[grid[:, 0], np.zeros(n), grid[:, 1]] * 1.0 - (side / 2, 0, side / 2)
        self.n, self.nv = n, len(self.mesh.vertices)
        self.base = self.mesh.vertices.astype(np.float32)
        self.faces = (self.mesh.faces[None] + self.nv * np.arange(n)[:, None, None]).reshape(-1, 3)
        rng = np.random.default_rng(0)
        colors = rng.uniform(0.2, 1.0, size=(n, 3))
        self.colors = np.repeat(colors, self.nv, axis=0)
        self.normals = np.tile(self.mesh.vertex_normals, (n, 1))
        self.phase = rng.uniform(0, 2 * np.pi, n)
        size = side / 2 + 1
        self.floor = trimesh.creation.box((2 * size, 0.1, 2 * size))
        self.floor.apply_translation((0, -0.05, 0))

    def offsets(self, frame: int) -> np.ndarray:
        sway = 0.2 * np.sin(0.2 * frame + self.phase)
        return self.origins + np.c_[sway, np.zeros(self.n), np.zeros(self.n)]

    def vertices(self, frame: int) -> np.ndarray:
        """(N * V, 3) float32 world vertices this frame."""
        v = self.base[None] + self.offsets(frame).astype(np.float32)[:, None]
        return v.reshape(-1, 3)

    def bounds(self) -> np.ndarray:
        return np.array(self.floor.bounds) + [[0, 0, 0], [0, 2, 0]]


class Naive:
    """One pyrender Node per avatar, all removed and re-created every frame."""

    def __init__(self, crowd: Crowd, camera, width: int, height: int, aa: int):
        import pyrender

        self.pr, self.crowd = pyrender, crowd
        self.scene = pyrender.Scene(bg_color=(1, 1, 1, 1), ambient_light=(0.35,) * 3)
        self.scene.add(pyrender.Mesh.from_trimesh(crowd.floor, smooth=False))
        self.scene.add(pyrender.DirectionalLight(intensity=3.0), pose=camera.pose)
        self.scene.add(
            pyrender.PerspectiveCamera(yfov=camera.yfov, znear=camera.znear, zfar=camera.zfar),
            pose=camera.pose,
        )
        self.gl = pyrender.OffscreenRenderer(width * aa, height * aa)
        self.aa = aa
        self.rgba = np.c_[crowd.colors[: crowd.nv], np.ones(crowd.nv)]
        self.nodes = []

    def render(self, frame: int) -> np.ndarray:
        c = self.crowd
        for node in self.nodes:
            self.scene.remove_node(node)
        verts = c.vertices(frame).reshape(c.n, c.nv, 3)
        # The loop over avatars is the point of this baseline.
        self.nodes = [
            self.scene.add(
                self.pr.Mesh(
                    [
                        self.pr.Primitive(
                            positions=verts[a],
                            normals=c.normals[: c.nv],
                            color_0=self.rgba,
                            indices=c.mesh.faces,
                        )
                    ]
                )
            )
            for a in range(c.n)
        ]
        return downsample(self.gl.render(self.scene)[0], self.aa)


def time_paths(crowd: Crowd, width: int, height: int, frames: int, aa: int) -> dict:
    """Median seconds per frame of each path, the paths interleaved frame by frame.

    Interleaving exposes all three to the same load on a shared machine; the median
    drops the frames another process stole.
    """
    camera = overview(crowd.bounds(), aspect=width / height)
    naive = Naive(crowd, camera, width, height, aa)
    times = {"merged": [], "static": [], "naive": []}
    with Renderer(
        crowd.floor,
        crowd.faces,
        crowd.colors,
        width=width,
        height=height,
        antialias=aa,
        camera=camera,
    ) as r:
        steps = {
            "merged": lambda f: r.render(crowd.vertices(f), crowd.normals),
            # No vertices: the same buffers drawn again, nothing sent to GL.
            "static": lambda f: r.render(),
            "naive": naive.render,
        }
        for f in range(frames + 2):  # 2 warm-up rounds: shader compilation, first upload
            for name, step in steps.items():
                start = time.perf_counter()
                step(f)
                if f >= 2:
                    times[name].append(time.perf_counter() - start)
    naive.gl.delete()
    return {name: float(np.median(t)) for name, t in times.items()}


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def memory_run(crowd: Crowd, width: int, height: int, frames: int, aa: int) -> None:
    camera = overview(crowd.bounds(), aspect=width / height)
    with Renderer(
        crowd.floor,
        crowd.faces,
        crowd.colors,
        width=width,
        height=height,
        antialias=aa,
        camera=camera,
    ) as r:
        marks = {}
        start = time.perf_counter()
        for f in range(frames):
            # Normals from the faces each frame: the renderer's own path, as with skinning.
            r.render(crowd.vertices(f))
            if f in (9, frames // 2, frames - 1):
                marks[f + 1] = rss_mib()
        elapsed = time.perf_counter() - start
    print(
        f"\nmemory, merged path, {crowd.n} avatars {width}x{height}, {frames} frames "
        f"({frames / elapsed:.1f} fps, normals computed per frame):"
    )
    for f, mib in marks.items():
        print(f"  after frame {f:5d}: RSS {mib:7.1f} MiB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--agents", type=int, nargs="+", default=[50, 300])
    parser.add_argument("--sizes", nargs="+", default=["640x360", "1280x720"])
    parser.add_argument("--antialias", type=int, default=1)
    parser.add_argument("--memory-frames", type=int, default=0)
    parser.add_argument("--backend", default=None)
    args = parser.parse_args()
    backend = glcompat.select_backend(args.backend)
    aa = args.antialias
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(
        f"backend {backend}, antialias {aa}, median of {args.frames} interleaved frames, "
        f"{len(avatar().faces)} triangles per avatar, {os.cpu_count()} CPUs, "
        f"load average {load}"
    )
    print(
        f"{'agents':>6} {'size':>9} {'merged':>8} {'static':>8} {'naive':>8} "
        f"{'merged/static':>13} {'merged/naive':>12}   (fps)"
    )
    for n in args.agents:
        crowd = Crowd(n)
        for size in args.sizes:
            w, h = (int(s) for s in size.split("x"))
            t = time_paths(crowd, w, h, args.frames, aa)
            fps = {k: 1 / v for k, v in t.items()}
            print(
                f"{n:>6} {size:>9} {fps['merged']:8.2f} {fps['static']:8.2f} "
                f"{fps['naive']:8.2f} {fps['merged'] / fps['static']:13.2f} "
                f"{fps['merged'] / fps['naive']:12.2f}",
                flush=True,
            )
    if args.memory_frames:
        w, h = (int(s) for s in args.sizes[0].split("x"))
        memory_run(Crowd(args.agents[0]), w, h, args.memory_frames, aa)


if __name__ == "__main__":
    main()
