"""From a scene to frames: animate, skin every avatar at once, render, write.

``SceneRenderer`` holds everything that is set up once — the animation schedule, the
building mesh, the avatar and its skinner, the GL renderer with one merged mesh of all
agents — and renders any frame on demand: :meth:`SceneRenderer.frame` for one (``replay
frame``, snapshots), :meth:`SceneRenderer.render_to` for a time range into a video or PNG
folder (``replay render``). Poses are evaluated in chunks of frames, which keeps the
animator's numpy calls large; skinning is one matrix product per frame for all agents.
Agents not present at a frame are collapsed to a point below the floor.
"""

from __future__ import annotations

import colorsys
import threading
from dataclasses import replace
from queue import Queue

import numpy as np

from replay.animation.export import agent_index
from replay.animation.schedule import Animation, animate
from replay.errors import SceneError
from replay.motion import kinematics
from replay.render.avatar import PART_NAMES, default_avatar, default_colors
from replay.render.building import building_from_geometry, load_building
from replay.render.camera import (
    AGENT_KINDS,
    STATIC_KINDS,
    Camera,
    Subject,
    head_joint,
    scene_bounds,
    view,
)
from replay.render.renderer import Renderer
from replay.render.skinning import Skinner, vertex_major_faces
from replay.scene import Scene, load_scene_catalog, load_tracks
from replay.simlog import Tracks

CHUNK = 16  # frames of poses evaluated together
HIDDEN = np.array([0.0, -50.0, 0.0])  # where absent agents' vertices go
SHIRT_PARTS = ("torso", "upper_arm", "bone")
ACTION_PALETTE = {
    "idle": (0.55, 0.55, 0.6),
    "walk": (0.2, 0.45, 0.8),
    "run": (0.85, 0.3, 0.15),
    "crouch": (0.9, 0.7, 0.1),
    "crawl": (0.6, 0.25, 0.7),
    "jump": (0.2, 0.7, 0.35),
}


class SceneRenderer:
    """Render a scene's frames (context manager; see the module docstring)."""

    def __init__(self, scene: Scene, *, tracks: Tracks | None = None):
        """``tracks`` replaces reading the scene's log (benchmarks, tests)."""
        self.scene = scene
        self.options = scene.render
        self.camera_options = scene.camera
        self.tracks = load_tracks(scene) if tracks is None else tracks
        self.catalog = load_scene_catalog(scene)
        self.animation = anim = animate(self.tracks, self.catalog, scene.animation)
        self.building = _building(scene, self.tracks)
        self.avatar = default_avatar(self.catalog.skeleton, scale=1.0)
        # pyrender's shader normalises normals itself: skip the rescaling (~10 ms/frame).
        self.skinner = Skinner(self.avatar, method=self.options.skinning, unit_normals=False)
        self.n_agents = anim.agent_ids.shape[0]
        self._part_colors = default_colors(self.avatar)[:, :3] / 255.0
        self._shirt = np.isin(
            np.asarray(self.avatar.parts), [i for i, n in enumerate(PART_NAMES) if n in SHIRT_PARTS]
        )
        self.bounds = scene_bounds(
            None if self.building is None else self.building.bounds,
            anim.plane[anim.valid],
            anim.height[anim.valid],
        )
        opt = self.camera_options
        self._subject = None  # the agent a follow / first-person camera rides with
        if opt.kind in AGENT_KINDS:
            self._subject = (
                agent_index(anim.agent_ids, opt.agent, where="camera: "),
                head_joint(self.catalog.skeleton),
                kinematics.rest_forward(self.catalog.skeleton),
            )
        self._chunk_start = None  # poses of CHUNK frames from here (see _pose)
        self._chunk = None
        self._static_camera = None
        o = self.options
        self.renderer = Renderer(
            self.building,
            vertex_major_faces(self.avatar.faces, self.n_agents),
            self._colors(0),
            width=o.width,
            height=o.height,
            backend=o.backend,
            antialias=o.antialias,
            shadows=o.shadows,
            background=o.background,
            camera=self._camera(0),
        )

    # ------------------------------------------------------------------ frames
    def frame_index(self, time: float) -> int:
        """The frame nearest ``time`` (seconds on the log's clock), clamped to the log."""
        anim = self.animation
        slack = 0.5 / anim.options.fps
        if not (np.isfinite(time) and anim.times[0] - slack <= time <= anim.times[-1] + slack):
            raise SceneError(
                f"time {time:g} s is outside the log, which runs from "
                f"{anim.times[0]:g} to {anim.times[-1]:g} s"
            )
        return int(
            np.clip(np.rint((time - anim.times[0]) * anim.options.fps), 0, anim.n_frames - 1)
        )

    def skinned(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and normals (A, V, 3) of every agent at frame ``index``; agents not
        drawn (absent, or the first-person camera's own) are collapsed to ``HIDDEN``."""
        rotations, positions, valid = self._pose(index)
        vertices, normals = self.skinner(rotations, positions)
        hide = ~valid
        if self.camera_options.kind == "first_person":
            hide = hide | (self.animation.agent_ids == self.camera_options.agent)
        vertices[hide] = HIDDEN
        return vertices, normals

    def frame(self, index: int) -> np.ndarray:
        """The image (H, W, 3) uint8 of frame ``index``."""
        vertices, normals = self.skinned(index)
        if self.options.color in ("action", "speed"):
            self.renderer.set_colors(self._colors(index))
        self.renderer.camera = self._camera(index)
        # (A, V, 3) views of the vertex-major buffer the merged mesh draws.
        return self.renderer.render(
            vertices.swapaxes(0, 1).reshape(-1, 3), normals.swapaxes(0, 1).reshape(-1, 3)
        )

    def frames(self, start: float | None = None, end: float | None = None) -> range:
        """Frame indices from ``start`` to ``end`` seconds (default: the scene's range)."""
        start = self.options.start if start is None else start
        end = self.options.end if end is None else end
        times = self.animation.times
        if (start is not None and start > times[-1]) or (end is not None and end < times[0]):
            raise SceneError(
                f"time range {start} .. {end} s lies outside the log "
                f"({times[0]:g} .. {times[-1]:g} s)"
            )
        start = None if start is None else max(start, times[0])
        end = None if end is None else min(end, times[-1])
        first = 0 if start is None else self.frame_index(start)
        last = self.animation.n_frames - 1 if end is None else self.frame_index(end)
        if last < first:
            raise SceneError(
                f"time range {start} .. {end} s holds no frame of the log "
                f"({self.animation.times[0]:g} .. {self.animation.times[-1]:g} s)"
            )
        return range(first, last + 1)

    def render_to(self, writer, frames, *, progress=None) -> int:
        """Render ``frames`` into an open video/PNG ``writer``; returns frames written.

        Encoding runs in a second thread, overlapping the next frame's posing, skinning
        and drawing (ffmpeg and the GL rasteriser release the GIL).
        """
        queue: Queue = Queue(maxsize=4)
        failure: list[BaseException] = []

        def drain():
            while (image := queue.get()) is not None:
                if not failure:
                    try:
                        writer.write(image)
                    except BaseException as err:  # re-raised in the rendering thread
                        failure.append(err)

        thread = threading.Thread(target=drain, name="replay-writer", daemon=True)
        thread.start()
        count = 0
        try:
            for index in frames:
                if failure:
                    break
                queue.put(self.frame(index))
                count += 1
                if progress is not None:
                    progress.update(1)
        finally:
            queue.put(None)
            thread.join()
        if failure:
            raise failure[0]
        return count

    def _pose(self, index: int):
        if self._chunk_start is None or not 0 <= index - self._chunk_start < CHUNK:
            frames = np.arange(index, min(index + CHUNK, self.animation.n_frames))
            poses = self.animation.poses(frames)
            grot, gpos = poses.global_joints()
            self._chunk_start, self._chunk = index, (grot, gpos, poses.valid)
        k = index - self._chunk_start
        grot, gpos, valid = self._chunk
        return grot[k], gpos[k], valid[k]

    # ------------------------------------------------------------------ looks
    def _colors(self, index: int) -> np.ndarray:
        """Per-vertex colours of the merged mesh, vertex-major (V * A, 3)."""
        agent = _agent_colors(self.animation, self.options.color, index)  # (A, 3)
        colors = np.broadcast_to(
            self._part_colors[:, None, :], (self._part_colors.shape[0], self.n_agents, 3)
        ).copy()
        colors[self._shirt] = agent
        return colors.reshape(-1, 3)

    def _camera(self, index: int) -> Camera:
        opt = self.camera_options
        static = opt.kind in STATIC_KINDS
        if static and self._static_camera is not None:
            return self._static_camera  # fitting the overview is a 30-step search
        subject = None
        if self._subject is not None:
            agent, head, forward = self._subject
            grot, gpos, _ = self._pose(index)
            subject = Subject(
                grot[agent], gpos[agent], float(self.animation.heading[index, agent]), head, forward
            )
        camera = view(
            opt.kind,
            bounds=self.bounds,
            aspect=self.options.width / self.options.height,
            yfov_deg=opt.yfov,
            time_s=float(self.animation.times[index]),
            eye=opt.eye,
            target=opt.target,
            orbit_seconds=opt.orbit_seconds,
            distance=opt.distance,
            height=opt.height,
            subject=subject,
        )
        self._static_camera = camera if static else None
        return camera

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _building(scene: Scene, tracks):
    b = scene.building
    if b.mesh is not None:
        return load_building(b.mesh, units=b.units, up=b.up)
    if tracks.geometry is not None:
        return building_from_geometry(
            tracks.geometry,
            wall_height=b.wall_height,
            obstacle_height=b.obstacle_height,
            source=tracks.source,
        )
    return None  # the renderer draws no building; agents stand in the void


def _agent_colors(anim: Animation, mode: str, index: int) -> np.ndarray:
    """(A, 3) RGB in 0..1: a distinct hue per agent id, or by action, or by speed."""
    a = anim.agent_ids.shape[0]
    if mode == "id":
        hues = (anim.agent_ids * 0.618033988749895) % 1.0  # golden-ratio spread
        return np.array([colorsys.hsv_to_rgb(h, 0.65, 0.85) for h in hues]).reshape(a, 3)
    if mode == "speed":  # blue (still) to red (3 m/s and more)
        s = np.clip(anim.speed[index] / 3.0, 0.0, 1.0)[:, None]
        return (1 - s) * np.array([0.2, 0.4, 0.85]) + s * np.array([0.9, 0.2, 0.1])
    state = anim.state[index]
    names = np.array([anim.states[s] if s >= 0 else "idle" for s in state])
    if anim.states[0] in names:  # locomotion: by speed, idle / walk / run
        fast = anim.speed[index] > 2.0
        slow = anim.speed[index] < 0.3
        names = np.where(
            names == anim.states[0], np.where(fast, "run", np.where(slow, "idle", "walk")), names
        )
    grey = (0.5, 0.5, 0.5)
    return np.array([ACTION_PALETTE.get(n, grey) for n in names]).reshape(a, 3)


def with_overrides(scene: Scene, **values) -> Scene:
    """The scene with render/camera settings replaced where a value is not None."""
    render = {k: v for k, v in values.items() if v is not None and hasattr(scene.render, k)}
    camera = {
        k: v
        for k, v in values.items()
        if v is not None and hasattr(scene.camera, k) and k not in render
    }
    return replace(
        scene, render=replace(scene.render, **render), camera=replace(scene.camera, **camera)
    )
