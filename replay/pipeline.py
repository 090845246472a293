"""From a scene to frames: animate, skin every avatar at once, render, write.

``SceneRenderer`` holds everything that is set up once — the animation (its per-log
timeline), the building mesh, the avatar and its skinner, the GL renderer with one
merged mesh with a slot for every agent that can be present at once — and renders any
frame on demand: :meth:`SceneRenderer.frame` for one (``replay frame``, snapshots),
:meth:`SceneRenderer.render_to` for a time range into a video or PNG folder (``replay
render``). Poses are evaluated in windows of ``CHUNK`` frames for the agents present in
them (a frame costs what it draws, not what the log holds); skinning is one matrix
product per frame for the agents present. Slots of absent agents are collapsed to a
point below the floor.
"""

from __future__ import annotations

import colorsys
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields, replace
from queue import Queue
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from replay.animation.catalog import Catalog
from replay.animation.export import agent_index
from replay.animation.poses import pose_window
from replay.animation.schedule import (
    Animation,
    AnimationOptions,
    FrameClock,
    Window,
    _frame_count,
    animate,
)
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
    project,
    scene_bounds,
    view,
)
from replay.render.overlay import FrameMarks, Legend, compose
from replay.render.renderer import Renderer
from replay.render.skinning import Skinner, vertex_major_faces
from replay.scene import Scene, load_scene_catalog, load_tracks, scene_limits
from replay.simlog import Tracks
from replay.simlog.places import exit_polygons, walkable_polygon

if TYPE_CHECKING:
    import trimesh

CHUNK = 32  # frames of poses evaluated together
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


class FrameSink(Protocol):
    """Where rendered frames go: a video or PNG writer, or anything with ``write``."""

    def write(self, frame: np.ndarray) -> object: ...


class Progress(Protocol):
    """A progress bar (``tqdm``): told of each frame written."""

    def update(self, n: int = 1) -> object: ...


class SceneRenderer:
    """Render a scene's frames (context manager; see the module docstring).

    The merged avatar mesh has one slot per agent that can be present at once
    (``capacity``); each chunk of frames puts the agents present in it into the first
    slots, so memory and drawing follow the crowd on screen, not the log's count of ids.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        tracks: Tracks | None = None,
        catalog: Catalog | None = None,
        building: trimesh.Trimesh | None = None,
    ):
        """``tracks``, ``catalog`` and ``building`` replace reading the scene's log, motion
        catalog (with the scene's [actions]) and building mesh (benchmarks, tests, and Dask
        workers that get them from the client: replay.cluster)."""
        with scene_limits(scene):
            self._set_up(scene, tracks, catalog, building)

    def _set_up(self, scene: Scene, tracks, catalog, building) -> None:
        self.scene = scene
        self.options = scene.render
        self.camera_options = scene.camera
        self.overlay = scene.overlay
        self.tracks = load_tracks(scene) if tracks is None else tracks
        self.catalog = load_scene_catalog(scene) if catalog is None else catalog
        self.animation = anim = animate(self.tracks, self.catalog, scene.animation)
        self.building = _building(scene, self.tracks) if building is None else building
        self.avatar = default_avatar(self.catalog.skeleton, scale=1.0)
        # pyrender's shader normalises normals itself: skip the rescaling (~10 ms/frame).
        self.skinner = Skinner(self.avatar, method=self.options.skinning, unit_normals=False)
        self.capacity = max(anim.max_present(), 1)
        self._part_colors = default_colors(self.avatar)[:, :3] / 255.0
        self._shirt = np.isin(
            np.asarray(self.avatar.parts), [i for i, n in enumerate(PART_NAMES) if n in SHIRT_PARTS]
        )
        rows = self.tracks.rows
        levels = np.zeros(1) if rows.level is None else np.unique(np.maximum(rows.level, 0))
        xy = rows.xy
        corners = np.array([xy.min(axis=0), xy.max(axis=0)]) if len(xy) else xy
        self.bounds = scene_bounds(
            None if self.building is None else self.building.bounds,
            np.repeat(corners, levels.size, axis=0),
            np.tile(levels * scene.animation.level_height_m, corners.shape[0]),
        )
        opt = self.camera_options
        # (agent index, head joint, rest forward axis) of a follow / first-person camera
        self._subject: tuple[int, int, np.ndarray] | None = None
        if opt.kind in AGENT_KINDS:
            self._subject = (
                agent_index(anim.agent_ids, opt.agent, where="camera: "),
                head_joint(self.catalog.skeleton),
                kinematics.rest_forward(self.catalog.skeleton),
            )
        # (first frame, window, world rotations, world positions) of the posed chunk
        self._chunk: tuple[int, Window, np.ndarray, np.ndarray] | None = None
        self._slots: np.ndarray | None = None  # agents in the mesh slots last coloured
        self._static_camera: Camera | None = None
        # (exit polygons, walkable polygon) of the log's geometry, for overlays
        self._places: tuple[tuple[np.ndarray, ...], Any] | None = None
        o = self.options
        self.renderer = Renderer(
            self.building,
            vertex_major_faces(self.avatar.faces, self.capacity),
            self._colors_for(np.zeros(0, np.int64), None, 0),
            width=o.width_px,
            height=o.height_px,
            backend=o.backend,
            antialias=o.antialias,
            shadows=o.shadows,
            background=o.background,
            camera=self._camera(0),
        )

    # ------------------------------------------------------------------ frames
    def frame_index(self, time: float) -> int:
        """The frame nearest ``time`` (seconds on the log's clock)."""
        return self.animation.frame_index(time)

    def skinned(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vertices and normals (capacity, V, 3) of the mesh slots at frame ``index``,
        and the agent index in each slot (-1: empty). Slots of agents not drawn (absent,
        or the first-person camera's own) and empty slots are collapsed to ``HIDDEN``."""
        win, grot, gpos, k = self._pose(index)
        a = win.agents.shape[0]
        rotations = np.zeros((self.capacity,) + grot.shape[2:])
        rotations[..., 0] = 1.0
        positions = np.zeros((self.capacity,) + gpos.shape[2:])
        rotations[:a], positions[:a] = grot[k], gpos[k]
        vertices, normals = self.skinner(rotations, positions)
        assert normals is not None  # the skinner returns them unless told not to
        shown = np.zeros(self.capacity, dtype=bool)
        shown[:a] = win.valid[k]
        if self.camera_options.kind == "first_person":
            shown[:a] &= self.animation.agent_ids[win.agents] != self.camera_options.agent
        vertices[~shown] = HIDDEN
        slots = np.full(self.capacity, -1, dtype=np.int64)
        slots[:a] = win.agents
        return vertices, normals, slots

    def frame(self, index: int) -> np.ndarray:
        """The image (H, W, 3) uint8 of frame ``index``."""
        vertices, normals, _ = self.skinned(index)
        win, _, _, k = self._pose(index)
        if self.options.color in ("action", "speed") or self._slots is not win:
            self.renderer.set_colors(self._colors_for(win.agents, win, k))
            self._slots = win
        self.renderer.camera = self._camera(index)
        # (capacity, V, 3) views of the vertex-major buffer the merged mesh draws.
        image = self.renderer.render(
            vertices.swapaxes(0, 1).reshape(-1, 3), normals.swapaxes(0, 1).reshape(-1, 3)
        )
        if not self.overlay.show:
            return image
        marks = self.marks(index, vertices)
        return compose(image, self.renderer.depth(), self.renderer.camera, marks, self.overlay)

    def marks(self, index: int, vertices: np.ndarray | None = None) -> FrameMarks:
        """What the overlays show at frame ``index``: the agents present, where the log
        and the avatar put them, their trails, the body boxes on screen (from the
        skinned ``vertices`` (capacity, V, 3), if given, else from the root)."""
        anim, tl = self.animation, self.animation.timeline
        win, _, gpos, k = self._pose(index)
        cols = np.flatnonzero(win.valid[k])
        agents = win.agents[cols]
        camera, o = self._camera(index), self.options
        if vertices is not None:  # every 8th vertex of each body bounds it on screen
            px, depth = project(
                camera, vertices[cols, ::8], width_px=o.width_px, height_px=o.height_px
            )
        else:
            px, depth = project(camera, gpos[k, cols], width_px=o.width_px, height_px=o.height_px)
        front = depth > camera.znear
        lo = np.where(front[..., None], px, np.inf).min(axis=1)
        hi = np.where(front[..., None], px, -np.inf).max(axis=1)
        boxes = np.concatenate([lo, hi], axis=-1)
        boxes[~np.isfinite(boxes).all(axis=1)] = np.nan
        t = float(anim.frame_time(index))
        trail_xy, trail_floor, trail_start = _trails(
            self.tracks, tl, agents, t, self.overlay.trail_s, win.sim_plane[k, cols]
        )
        colors = _agent_colors(anim, self.options.color, win.agents, win, k)[cols]
        if self._places is None:  # the log's own: once
            self._places = (
                tuple(exit_polygons(self.tracks.geometry)),
                walkable_polygon(self.tracks.geometry, self.tracks.rows.xy),
            )
        b = self.bounds
        return FrameMarks(
            time_s=t,
            frame=index,
            ids=anim.agent_ids[agents],
            plane=win.plane[k, cols],
            sim=win.sim_plane[k, cols],
            floor=win.height[k, cols],
            heading=win.heading[k, cols],
            colors=colors,
            boxes=boxes,
            trail_xy=trail_xy,
            trail_floor=trail_floor,
            trail_start=trail_start,
            legend=_legend(anim, self.options.color),
            walkable=self._places[1],
            exits=tuple(np.asarray(e, float) for e in self.overlay.plane_exits_m) + self._places[0],
            extent=np.array([b[0, 0], -b[1, 2], b[1, 0], -b[0, 2]]),
        )

    def frames(self, start: float | None = None, end: float | None = None) -> range:
        """Frame indices from ``start`` to ``end`` seconds (default: the scene's range)."""
        start = self.options.start_s if start is None else start
        end = self.options.end_s if end is None else end
        return frame_range(self.animation, start, end)

    def render_to(
        self, writer: FrameSink, frames: Iterable[int], *, progress: Progress | None = None
    ) -> int:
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
        """(window, world rotations, world positions, row of ``index``) of the chunk of
        frames holding ``index``."""
        if self._chunk is None or not 0 <= index - self._chunk[0] < CHUNK:
            # Chunks on a fixed grid: a frame is posed in the same window, its agents in
            # the same slots, whatever range is rendered (replay.parallel renders ranges
            # apart and needs the same pixels).
            first = index - index % CHUNK
            frames = np.arange(first, min(first + CHUNK, self.animation.n_frames))
            win = self.animation.window(frames)
            poses = pose_window(self.animation, win)
            grot, gpos = poses.global_joints()
            self._chunk = (first, win, grot, gpos)
        first, win, grot, gpos = self._chunk
        return win, grot, gpos, index - first

    # ------------------------------------------------------------------ looks
    def _colors_for(self, agents, win, k: int) -> np.ndarray:
        """Per-vertex colours of the merged mesh, vertex-major (V * capacity, 3), the
        slots holding ``agents`` in order."""
        colors = np.broadcast_to(
            self._part_colors[:, None, :], (self._part_colors.shape[0], self.capacity, 3)
        ).copy()
        if len(agents):
            shirt = _agent_colors(self.animation, self.options.color, agents, win, k)
            sub = colors[:, : len(agents)]
            sub[self._shirt] = shirt
            colors[:, : len(agents)] = sub
        return colors.reshape(-1, 3)

    def _camera(self, index: int) -> Camera:
        opt = self.camera_options
        static = opt.kind in STATIC_KINDS
        if static and self._static_camera is not None:
            return self._static_camera  # fitting the overview is a 30-step search
        subject = None
        if self._subject is not None:
            subject = self._subject_at(index)
        camera = view(
            opt.kind,
            bounds=self.bounds,
            aspect=self.options.width_px / self.options.height_px,
            yfov_deg=opt.yfov_deg,
            time_s=float(self.animation.frame_time(index)),
            world_eye_m=opt.world_eye_m,
            world_target_m=opt.world_target_m,
            orbit_period_s=opt.orbit_period_s,
            distance_m=opt.distance_m,
            height_m=opt.height_m,
            subject=subject,
        )
        self._static_camera = camera if static else None
        return camera

    def _subject_at(self, index: int) -> Subject:
        """The camera's agent at frame ``index``, or at its nearest frame of presence."""
        assert self._subject is not None  # only follow / first-person cameras ask
        agent, head, forward = self._subject
        win, grot, gpos, k = self._pose(index)
        slot = win.agent_slot(agent)
        if slot < 0 or not win.valid[k, slot]:
            anim = self.animation
            tl = anim.timeline
            mine = tl.span_agent == agent
            begins = np.rint((tl.span_begin[mine] - anim.start_s) * anim.fps + 0.5)
            ends = np.rint((tl.span_end[mine] - anim.start_s) * anim.fps - 0.5)
            lo = np.clip(begins, 0, anim.n_frames - 1).astype(int)
            hi = np.clip(ends, 0, anim.n_frames - 1).astype(int)
            nearest = np.clip(index, lo, hi)
            frame = int(nearest[np.argmin(np.abs(nearest - index))])
            poses = anim.poses([frame], [agent])
            r, p = poses.global_joints()
            heading = float(anim.window([frame], [agent]).heading[0, 0])
            return Subject(r[0, 0], p[0, 0], heading, head, forward)
        return Subject(grot[k, slot], gpos[k, slot], float(win.heading[k, slot]), head, forward)

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class FrameGrid(FrameClock):
    """A log's output frames, known before anything is animated (replay.parallel plans
    its ranges with it): ``n_frames`` at ``fps`` from ``start_s``, the first tick, to
    ``end_s``, the last; the same grid, and the same methods, as the ``Animation``'s."""

    start_s: float
    end_s: float
    n_frames: int
    fps: float

    @classmethod
    def of(cls, tracks: Tracks, options: AnimationOptions) -> FrameGrid:
        start, end, fps = float(tracks.times[0]), float(tracks.times[-1]), float(options.fps)
        return cls(start, end, _frame_count(end - start, fps), fps)


def frame_range(grid: FrameGrid | Animation, start: float | None, end: float | None) -> range:
    """Indices of ``grid``'s frames from ``start`` to ``end`` seconds (None: from its
    first or to its last frame)."""
    if (start is not None and start > grid.end_s) or (end is not None and end < grid.start_s):
        raise SceneError(
            f"time range {start} .. {end} s lies outside the log "
            f"({grid.start_s:g} .. {grid.end_s:g} s)"
        )
    start = None if start is None else max(start, grid.start_s)
    end = None if end is None else min(end, grid.end_s)
    first = 0 if start is None else grid.frame_index(start)
    last = grid.n_frames - 1 if end is None else grid.frame_index(end)
    if last < first:
        raise SceneError(
            f"time range {start} .. {end} s holds no frame of the log "
            f"({grid.start_s:g} .. {grid.end_s:g} s)"
        )
    return range(first, last + 1)


def _building(scene: Scene, tracks):
    b = scene.building
    if b.mesh is not None:
        return load_building(b.mesh, units=b.unit_m, up=b.up)
    if tracks.geometry is not None:
        return building_from_geometry(
            tracks.geometry,
            wall_height=b.wall_height_m,
            obstacle_height=b.obstacle_height_m,
            source=tracks.source,
        )
    return None  # the renderer draws no building; agents stand in the void


def _agent_colors(anim: Animation, mode: str, agents, win, k: int) -> np.ndarray:
    """(a, 3) RGB in 0..1 for agent indices ``agents``: a distinct hue per agent id, or
    the log's action (held at least half a second; derived idle / walk / run where the
    log records none), or the speed (at row ``k`` of the window ``win``)."""
    ids = anim.agent_ids[agents]
    if mode == "id" or win is None:
        hues = (np.asarray(ids, dtype=np.float64) * 0.618033988749895) % 1.0
        return np.array([colorsys.hsv_to_rgb(h, 0.65, 0.85) for h in hues]).reshape(-1, 3)
    if mode == "speed":  # blue (still) to red (3 m/s and more)
        s = np.clip(win.speed[k] / 3.0, 0.0, 1.0)[:, None]
        return (1 - s) * np.array([0.2, 0.4, 0.85]) + s * np.array([0.9, 0.2, 0.1])
    palette = action_palette(anim.tracks.vocabulary, anim.catalog)
    return palette[np.where(win.color[k] >= 0, win.color[k], len(palette) - 1)]


def _trails(tracks, tl, agents, time_s: float, seconds: float, now):
    """Logged points of ``agents`` from ``seconds`` before ``time_s`` to it, each
    agent's ending at its position ``now`` (a, 2): (K, 2) points, (K,) floors and the
    (a + 1,) offsets of each agent's run. An agent's rows are consecutive in the
    timeline's series, in time: both ends are found by one bisection for all agents."""
    starts = tracks.agent_starts
    lo = _bisect(tl, starts[agents], starts[agents + 1], time_s - seconds, right=False)
    hi = _bisect(tl, starts[agents], starts[agents + 1], time_s, right=True)
    count = hi - lo + 1  # the logged rows, then the position now
    offsets = np.r_[0, np.cumsum(count)]
    series = np.repeat(lo - offsets[:-1], count) + np.arange(offsets[-1])
    last = offsets[1:] - 1
    series[last] = np.maximum(hi - 1, lo)  # a placeholder row of the agent's own
    xy = tl.xy(series).copy()
    xy[last] = now
    return xy, tl.floor(series), offsets


def _bisect(tl, lo, hi, time_s: float, *, right: bool) -> np.ndarray:
    """For each range ``lo[i]:hi[i]`` of series positions (times increasing), the first
    position whose time is above ``time_s`` (``right``) or at or above it."""
    lo, hi = np.asarray(lo, np.int64).copy(), np.asarray(hi, np.int64).copy()
    while np.any(open_ := lo < hi):  # about log2(rows per agent) rounds, all agents at once
        mid = (lo + hi) // 2
        t = tl.time(np.where(open_, mid, 0))
        below = (t <= time_s) if right else (t < time_s)
        lo = np.where(open_ & below, mid + 1, lo)
        hi = np.where(open_ & ~below, mid, hi)
    return lo


def _legend(anim: Animation, mode: str) -> Legend:
    if mode == "speed":
        colors = np.array([[0.2, 0.4, 0.85], [0.9, 0.2, 0.1]])
        return Legend("shirt: speed", bar=(0.0, 3.0, "m/s", colors))
    if mode == "action":
        vocab = anim.tracks.vocabulary
        palette = action_palette(vocab, anim.catalog)
        title = "shirt: action" + (" (derived)" if anim.tracks.actions_derived else "")
        return Legend(title, entries=tuple(zip(vocab, palette[: len(vocab)].tolist(), strict=True)))
    return Legend("shirt: a hue per agent id")


def action_palette(vocabulary: Sequence[str], catalog: Catalog) -> np.ndarray:
    """(len(vocabulary) + 1, 3) RGB per action word, the last row for no action: the
    word's own colour if it has one, else that of the motion it plays."""
    grey = (0.5, 0.5, 0.5)
    rows = []
    for word in vocabulary:
        if word in ACTION_PALETTE:
            rows.append(ACTION_PALETTE[word])
            continue
        motion = catalog.aliases.get(word, word)
        rows.append(ACTION_PALETTE.get(motion, grey))
    return np.array(rows + [grey], dtype=np.float64)


def with_overrides(scene: Scene, **values: Any) -> Scene:
    """The scene with render/camera settings replaced where a value is not None.

    Names are the fields of ``RenderOptions`` and ``CameraOptions``; another name is a
    ``TypeError`` (a typo must not be ignored).
    """
    known_render = {f.name for f in fields(scene.render)}
    known_camera = {f.name for f in fields(scene.camera)}
    unknown = sorted(set(values) - known_render - known_camera)
    if unknown:
        raise TypeError(f"with_overrides: unknown setting(s) {', '.join(unknown)}")
    given = {k: v for k, v in values.items() if v is not None}
    render = {k: v for k, v in given.items() if k in known_render}
    camera = {k: v for k, v in given.items() if k in known_camera and k not in render}
    return replace(
        scene, render=replace(scene.render, **render), camera=replace(scene.camera, **camera)
    )
