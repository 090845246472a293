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

from replay.animation.schedule import Animation, animate
from replay.errors import SceneError
from replay.motion import kinematics, quat
from replay.render.avatar import PART_NAMES, default_avatar, default_colors
from replay.render.building import building_from_geometry, load_building
from replay.render.renderer import Camera, Renderer, look_at, overview, top_down
from replay.render.skinning import Skinner, vertex_major_faces
from replay.scene import CameraOptions, Scene, load_scene_catalog, load_tracks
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
        self.bounds = _bounds(self.building, anim)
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
        static = self.camera_options.kind in ("overview", "top_down", "fixed")
        if static and self._static_camera is not None:
            return self._static_camera  # fitting the overview is a 30-step search
        camera = _camera(
            self.camera_options,
            self.animation,
            self.bounds,
            index,
            self.options.width / self.options.height,
            self._pose,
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


def _bounds(building, anim: Animation) -> np.ndarray:
    """World box (2, 3) to frame: the building, else where the agents go."""
    if building is not None:
        return np.asarray(building.bounds, dtype=np.float64)
    p = anim.plane[anim.valid]
    if p.size == 0:
        return np.array([[-5.0, 0.0, -5.0], [5.0, 2.0, 5.0]])
    lo, hi = p.min(axis=0), p.max(axis=0)
    floor = anim.height[anim.valid]
    return np.array([[lo[0], floor.min(), -hi[1]], [hi[0], floor.max() + 2.0, -lo[1]]])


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


def _camera(opt: CameraOptions, anim: Animation, bounds, index, aspect, pose) -> Camera:
    yfov = np.radians(opt.yfov)
    if opt.kind == "overview":
        return _fitted_overview(bounds, aspect, yfov)
    if opt.kind == "top_down":
        return top_down(bounds, aspect=aspect)
    if opt.kind == "fixed":
        return Camera.looking_at(opt.eye, opt.target, yfov=yfov)
    if opt.kind == "orbit":
        centre = bounds.mean(axis=0)
        radius = max(np.linalg.norm(bounds[1] - bounds[0]) * 0.75, 1.0)
        angle = 2 * np.pi * anim.times[index] / opt.orbit_seconds
        eye = centre + [radius * np.sin(angle), radius * 0.6, radius * np.cos(angle)]
        return Camera.looking_at(eye, centre, yfov=yfov)
    agent = _agent_index(anim, opt.agent)
    grot, gpos, _ = pose(index)
    yaw = anim.heading[index, agent]
    forward = np.array([np.sin(yaw), 0.0, np.cos(yaw)])
    if opt.kind == "follow":
        target = gpos[agent, 0] + [0.0, 0.3, 0.0]
        eye = target - forward * opt.distance + [0.0, opt.height, 0.0]
        return Camera(look_at(eye, target), yfov=yfov)
    head = gpos[agent, _head(anim)]
    gaze = quat.apply(grot[agent, 0], kinematics.rest_forward(anim.catalog.skeleton))
    gaze[1] = 0.0
    gaze = gaze / max(np.linalg.norm(gaze), 1e-9) if np.linalg.norm(gaze) > 1e-6 else forward
    return Camera(
        look_at(head + gaze * 0.1, head + gaze * 5.0 - [0.0, 0.5, 0.0]), yfov=yfov, znear=0.05
    )


def _fitted_overview(
    bounds,
    aspect: float,
    yfov: float,
    *,
    elevation: float = 0.95,
    azimuth: float = 0.3,
    margin: float = 0.95,
) -> Camera:
    """``render.overview``'s view direction, moved in until the box's corners touch the
    image border: the bounding sphere it starts from leaves a building small in frame."""
    wide = overview(bounds, aspect=aspect, yfov=yfov, elevation=elevation, azimuth=azimuth)
    lo, hi = bounds
    centre = (lo + hi) / 2
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    direction = wide.pose[:3, 3] - centre
    far = np.linalg.norm(direction)
    direction /= far
    tan_y = np.tan(yfov / 2)

    def fits(distance: float) -> bool:
        pose = look_at(centre + distance * direction, centre)
        local = (corners - pose[:3, 3]) @ pose[:3, :3]  # camera frame, looking along -z
        depth = -local[:, 2]
        if np.any(depth <= 0.05):
            return False
        return bool(
            np.all(np.abs(local[:, 0] / depth) <= margin * tan_y * aspect)
            and np.all(np.abs(local[:, 1] / depth) <= margin * tan_y)
        )

    near = 0.0
    for _ in range(30):  # bisection between a distance that fits and one that does not
        mid = (near + far) / 2
        near, far = (near, mid) if fits(mid) else (mid, far)
    eye = centre + far * direction
    radius = np.linalg.norm(hi - lo) / 2
    return Camera(
        look_at(eye, centre),
        yfov=yfov,
        znear=max(far - radius, 0.05) * 0.5,
        zfar=(far + radius) * 2,
    )


def _agent_index(anim: Animation, agent_id) -> int:
    hits = np.flatnonzero(anim.agent_ids == agent_id)
    if agent_id is None or len(hits) == 0:
        ids = ", ".join(str(i) for i in anim.agent_ids[:10])
        raise SceneError(
            f"camera: no agent with id {agent_id} in the log; ids: {ids}"
            f"{' ...' if len(anim.agent_ids) > 10 else ''}"
        )
    return int(hits[0])


def _head(anim: Animation) -> int:
    names = anim.catalog.skeleton.names
    return (
        names.index("Head")
        if "Head" in names
        else int(np.argmax(kinematics.rest_positions(anim.catalog.skeleton)[: len(names), 1]))
    )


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
