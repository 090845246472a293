"""From a scene to frames: animate, skin every avatar at once, render, write.

``SceneRenderer`` holds everything that is set up once — the animation (its per-log
timeline), the building mesh, the avatar and its skinner, the GL renderer with one
merged mesh with a slot for every agent that can be present at once — and renders any
frame on demand: :meth:`SceneRenderer.frame` for one (``replay frame``, snapshots),
:meth:`SceneRenderer.render_to` for a time range into a video or PNG folder (``replay
render``). Poses are evaluated in windows of ``CHUNK`` frames for the agents present in
them (a frame costs what it draws, not what the log holds); skinning is one matrix
product per frame for the agents present. Slots of absent agents are collapsed to a
point below the floor. Agents fading in or out (where their track begins or ends) get
their opacity as the alpha of their vertex colours; a contact shadow under each is part
of the same mesh (:mod:`replay.render.shadows`). Overlays (:mod:`replay.render.overlay`)
are composited on a frame from :meth:`SceneRenderer.marks`, projected with the camera
the frame is drawn with; their exits are the openings the walls are opened at and their
legend the key of the palettes the shirts are painted with.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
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
from replay.render import shadows
from replay.render.avatar import PART_NAMES, default_avatar, default_colors
from replay.render.building import building_from_geometry, load_building
from replay.render.camera import (
    AGENT_KINDS,
    STATIC_KINDS,
    Camera,
    project,
    scene_bounds,
    view,
)
from replay.render.framing import HEAD_HEIGHT_M, frame_points, framed_orbit, framed_overview
from replay.render.ground_contact import avatar_body
from replay.render.legend import (
    KEY_FONT_PX,
    action_palette,
    color_key,
    id_colors,
    speed_colors,
)
from replay.render.occlusion import Occluders
from replay.render.overlay import FrameMarks, compose, font_size
from replay.render.renderer import Renderer
from replay.render.rider import Rider
from replay.render.skinning import Skinner, vertex_major_faces
from replay.scene import Scene, load_scene_catalog, load_tracks, scene_limits, scene_openings
from replay.simlog import Tracks, exits
from replay.simlog.exits import Openings

if TYPE_CHECKING:
    import trimesh

CHUNK = 32  # frames of poses evaluated together
HIDDEN = np.array([0.0, -50.0, 0.0])  # where absent agents' vertices go
SHIRT_PARTS = ("torso", "upper_arm", "bone")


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
        self.openings = scene_openings(scene, self.tracks)
        self.avatar = default_avatar(self.catalog.skeleton, scale=1.0)
        self.animation = anim = animate(
            self.tracks,
            self.catalog,
            scene.animation,
            openings=self.openings,
            body=avatar_body(self.avatar),
        )
        rows = self.tracks.rows
        levels = np.zeros(1) if rows.level is None else np.unique(np.maximum(rows.level, 0))
        xy = rows.xy
        corners = np.array([xy.min(axis=0), xy.max(axis=0)]) if len(xy) else xy
        floors = levels * scene.animation.level_height_m
        built = scene.building.mesh is None
        region = exits.region(self.tracks.geometry) if built else None
        self._frame = frame_points(
            region,
            xy,
            (float(floors.min()), float(floors.max())),
            # Walls built from the log stay in the image; a mesh's height is unknown.
            extra_height_m=max(HEAD_HEIGHT_M, scene.building.wall_height_m if built else 0.0),
        )
        self._floor = float(floors.min())
        self._static_camera: Camera | None = None
        self._rider: Rider | None = None  # a follow / first-person camera's
        if building is None:  # walls built from the log open at the openings
            building = scene_building(
                scene, self.tracks, self.openings, lowered_toward=self._toward_camera()
            )
        self.building = building
        # pyrender's shader normalises normals itself: skip the rescaling (~10 ms/frame).
        self.skinner = Skinner(self.avatar, method=self.options.skinning, unit_normals=False)
        self.capacity = max(anim.max_present(), 1)
        self._part_colors = default_colors(self.avatar)[:, :3] / 255.0
        self._shirt = np.isin(
            np.asarray(self.avatar.parts), [i for i, n in enumerate(PART_NAMES) if n in SHIRT_PARTS]
        )
        self.bounds = scene_bounds(
            None if self.building is None else self.building.bounds,
            np.repeat(corners, levels.size, axis=0),
            np.tile(levels * scene.animation.level_height_m, corners.shape[0]),
        )
        opt = self.camera_options
        if opt.kind in AGENT_KINDS:  # the agent a follow / first-person camera rides with
            self._rider = Rider(
                anim,
                agent_index(anim.agent_ids, opt.agent, where="camera: "),
                kind=opt.kind,
                yfov=np.radians(opt.yfov_deg),
                distance_m=opt.distance_m,
                height_m=opt.height_m,
                occluders=Occluders.of_building(self.building),
            )
        # (first frame, window, world rotations, world positions) of the posed chunk
        self._chunk: tuple[int, Window, np.ndarray, np.ndarray] | None = None
        self._slots: Window | None = None  # the window the colours were last set for
        self._alpha: np.ndarray | None = None  # the opacities the colours were last set for
        # For overlays, once: the walkable area, the openings as plane polygons, and the
        # colour key of the shirts (keyed by the colour mode and the text size).
        self._places: tuple[Any, tuple[np.ndarray, ...]] | None = None
        self._key: tuple[tuple[str, int], np.ndarray] | None = None
        o = self.options
        n_body = self.avatar.n_vertices * self.capacity
        faces = vertex_major_faces(self.avatar.faces, self.capacity)
        if o.contact_shadows:  # drawn first: bodies blend over their own shadow
            faces = np.concatenate([shadows.disc_faces(self.capacity, first=n_body), faces])
        self.renderer = Renderer(
            self.building,
            faces,
            self._colors_for(np.zeros(0, np.int64), None, 0, np.zeros(self.capacity, np.float32)),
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

    def opacity(self, index: int) -> np.ndarray:
        """(capacity,) opacity of each mesh slot at frame ``index`` (0: not drawn)."""
        win, _, _, k = self._pose(index)
        a = win.agents.shape[0]
        alpha = np.zeros(self.capacity, np.float32)
        alpha[:a] = np.where(win.valid[k], win.alpha[k], 0.0)
        if self.camera_options.kind == "first_person":
            alpha[:a] *= self.animation.agent_ids[win.agents] != self.camera_options.agent
        return alpha

    def frame(self, index: int) -> np.ndarray:
        """The image (H, W, 3) uint8 of frame ``index``."""
        vertices, normals, _ = self.skinned(index)
        win, _, gpos, k = self._pose(index)
        alpha = self.opacity(index)
        fading = self._alpha is None or np.any(alpha != self._alpha)
        if self.options.color in ("action", "speed") or self._slots is not win or fading:
            self.renderer.set_colors(self._colors_for(win.agents, win, k, alpha))
            self._slots, self._alpha = win, alpha
        self.renderer.camera = self._camera(index)
        # (capacity, V, 3) views of the vertex-major buffer the merged mesh draws.
        positions = vertices.swapaxes(0, 1).reshape(-1, 3)
        normals = normals.swapaxes(0, 1).reshape(-1, 3)
        if self.options.contact_shadows:
            a = win.agents.shape[0]
            joints = np.zeros((self.capacity,) + gpos.shape[2:])
            joints[:a] = gpos[k]
            heading = np.zeros(self.capacity)
            heading[:a] = win.heading[k]
            floor = np.full(self.capacity, HIDDEN[1])
            floor[:a] = win.height[k]
            discs = shadows.disc_positions(joints, heading, floor, alpha > 0)
            positions = np.concatenate([positions, discs])
            normals = np.concatenate([normals, shadows.disc_normals(self.capacity)])
        image = self.renderer.render(positions, normals)
        if not self.overlay.show:
            return image
        marks = self.marks(index, vertices)
        return compose(image, self.renderer.depth(), self.renderer.camera, marks, self.overlay)

    def marks(self, index: int, vertices: np.ndarray | None = None) -> FrameMarks:
        """What the overlays show at frame ``index``: the agents drawn, where the log and
        the avatar put them, their trails, the body boxes on screen (from the skinned
        ``vertices`` (capacity, V, 3), if given, else from the joints), projected with
        the camera the frame is drawn with (a riding camera's view of that frame).

        An agent is marked while it is drawn (opacity above 0): also while it walks on
        through an opening or fades after its last row (before its first), when the log
        has no position for it (``logged`` False: no log dot, its trail ends at that
        row, the density leaves it out); not once it is gone, nor the first-person
        camera's own.
        """
        anim, tl = self.animation, self.animation.timeline
        win, _, gpos, k = self._pose(index)
        a = win.agents.shape[0]
        cols = np.flatnonzero(self.opacity(index)[:a] > 0)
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
        logged = win.logged[k, cols]
        now = np.where(logged[:, None], win.sim_plane[k, cols], np.nan)
        trail_xy, trail_floor, trail_start = _trails(
            self.tracks, tl, agents, t, self.overlay.trail_s, now
        )
        colors = _agent_colors(anim, self.options.color, win.agents, win, k)[cols]
        if self._places is None:  # the walls' own openings, and the area agents walk
            self._places = (
                exits.walkable(self.tracks.geometry, self.tracks.rows.xy),
                self.openings.areas(),
            )
        b = self.bounds
        return FrameMarks(
            time_s=t,
            frame=index,
            ids=anim.agent_ids[agents],
            plane=win.plane[k, cols],
            sim=win.sim_plane[k, cols],
            logged=logged,
            floor=win.height[k, cols],
            heading=win.heading[k, cols],
            colors=colors,
            boxes=boxes,
            trail_xy=trail_xy,
            trail_floor=trail_floor,
            trail_start=trail_start,
            legend=self.color_key() if "legend" in self.overlay.show else None,
            walkable=self._places[0],
            exits=self._places[1],
            extent=np.array([b[0, 0], -b[1, 2], b[1, 0], -b[0, 2]]),
        )

    def color_key(self) -> np.ndarray:
        """The key (h, w, 4) RGBA of the shirts' colours (:func:`replay.render.legend.
        color_key`, the palettes they are painted with), at the overlays' text size."""
        look = (self.options.color, font_size(self.overlay, self.options.height_px))
        if self._key is None or self._key[0] != look:
            anim = self.animation
            key = color_key(
                self.options.color,
                anim.tracks.vocabulary,
                anim.catalog,
                derived=anim.tracks.actions_derived,
                scale=look[1] / KEY_FONT_PX,
            )
            self._key = (look, key)
        return self._key[1]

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
    def _colors_for(self, agents, win, k: int, alpha) -> np.ndarray:
        """Per-vertex RGBA of the merged mesh, vertex-major (V * capacity, 4), the slots
        holding ``agents`` in order, each slot at opacity ``alpha`` (capacity,); then
        the contact shadows' vertices, when they are drawn."""
        colors = np.ones((self._part_colors.shape[0], self.capacity, 4), np.float32)
        colors[..., :3] = self._part_colors[:, None, :]
        colors[..., 3] = alpha[None, :]
        if len(agents):
            shirt = _agent_colors(self.animation, self.options.color, agents, win, k)
            sub = colors[:, : len(agents), :3]
            sub[self._shirt] = shirt
            colors[:, : len(agents), :3] = sub
        flat = colors.reshape(-1, 4)
        if not self.options.contact_shadows:
            return flat
        return np.concatenate([flat, shadows.disc_colors(shadows.OPACITY * alpha)])

    def _toward_camera(self) -> tuple[float, float] | None:
        """The plane direction from the scene toward a camera that looks at it from one
        place (overview, fixed), for the walls cut away on that side; else None."""
        opt = self.camera_options
        if self.scene.building.cutaway_height_m <= 0 or opt.kind not in ("overview", "fixed"):
            return None
        if opt.kind == "fixed":
            assert opt.world_eye_m is not None and opt.world_target_m is not None  # checked
            back = np.subtract(opt.world_eye_m, opt.world_target_m)
        else:
            back = self._camera(0).pose[:3, 2]  # the camera looks along its -Z
        return (float(back[0]), float(-back[2]))  # world (x, z) -> plane (x, y)

    def _camera(self, index: int) -> Camera:
        opt = self.camera_options
        if self._rider is not None:
            return self._rider.camera(index)
        static = opt.kind in STATIC_KINDS
        if static and self._static_camera is not None:
            return self._static_camera  # fitting the overview is a search
        aspect = self.options.width_px / self.options.height_px
        yfov = np.radians(opt.yfov_deg)
        points, area = self._frame
        if opt.kind == "overview":
            camera = framed_overview(points, area, self._floor, aspect=aspect, yfov=yfov)
            self._static_camera = camera
            return camera
        if opt.kind == "orbit":
            t = float(self.animation.frame_time(index))
            return framed_orbit(points, t, period_s=opt.orbit_period_s, yfov=yfov, aspect=aspect)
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
        )
        self._static_camera = camera if static else None
        return camera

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


def scene_building(
    scene: Scene,
    tracks: Tracks,
    openings: Openings,
    *,
    lowered_toward: tuple[float, float] | None = None,
) -> trimesh.Trimesh | None:
    """The building of ``scene``: its mesh file, else walls built from the log's geometry
    with ``openings`` left open (and the walls facing ``lowered_toward``, a plane
    direction, cut down to the scene's ``cutaway_height_m``), else None."""
    b = scene.building
    if b.mesh is not None:
        return load_building(b.mesh, units=b.unit_m, up=b.up)
    if tracks.geometry is not None:
        return building_from_geometry(
            tracks.geometry,
            wall_height=b.wall_height_m,
            obstacle_height=b.obstacle_height_m,
            openings=[d for d in openings.doors if d is not None],
            lowered_toward=lowered_toward,
            lowered_height=b.cutaway_height_m,
            source=tracks.source,
        )
    return None  # the renderer draws no building; agents stand in the void


def _agent_colors(anim: Animation, mode: str, agents, win, k: int) -> np.ndarray:
    """(a, 3) RGB in 0..1 for agent indices ``agents``: a distinct hue per agent id, or
    the log's action (held at least half a second; derived idle / walk / run where the
    log records none), or the speed (at row ``k`` of the window ``win``)."""
    if mode == "id" or win is None:
        return id_colors(anim.agent_ids[agents])
    if mode == "speed":  # blue (still) to red (3 m/s and more): replay.render.legend
        return speed_colors(win.speed[k])
    palette = action_palette(anim.tracks.vocabulary, anim.catalog)
    return palette[np.where(win.color[k] >= 0, win.color[k], len(palette) - 1)]


def _trails(tracks, tl, agents, time_s: float, seconds: float, now):
    """Logged points of ``agents`` from ``seconds`` before ``time_s`` to it, each
    agent's ending at its position ``now`` (a, 2): (K, 2) points, (K,) floors and the
    (a + 1,) offsets of each agent's run (one whose position ``now`` is NaN, not in the
    log, ends at its last row). An agent's rows are consecutive in the timeline's
    series, in time: both ends are found by one bisection for all agents."""
    starts = tracks.agent_starts
    lo = _bisect(tl, starts[agents], starts[agents + 1], time_s - seconds, right=False)
    hi = _bisect(tl, starts[agents], starts[agents + 1], time_s, right=True)
    count = hi - lo + 1  # the logged rows, then the position now
    offsets = np.r_[0, np.cumsum(count)]
    series = np.repeat(lo - offsets[:-1], count) + np.arange(offsets[-1])
    last = offsets[1:] - 1
    series[last] = np.maximum(hi - 1, lo)  # a placeholder row of the agent's own
    xy = tl.xy(series).copy()
    xy[last] = np.where(np.isfinite(now), now, xy[last])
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
