"""Crowd animator: a log's tracks and a motion catalog -> skeletal poses, for any frames.

Two levels, so a frame costs what it draws:

1. Once per log, O(rows): :func:`animate` builds the :class:`~.timeline.Timeline` --
   presence spans, runs of one state, the gait clock, the distance walked and the
   heading target of every row -- and the catalog's :class:`~.poses.ClipBank`.
2. Per window of frames: :meth:`Animation.window` samples the rows around the window for
   the agents present in it: the simulated path interpolated at the output frame rate
   and smoothed, the heading turned at a bounded rate, the speed that blends idle, walk
   and run, the state runs and their fades, and foot locking. :meth:`Animation.poses`
   turns a window into joint rotations (:mod:`.poses`).

A window computes ``MARGIN_S``-ish of frames either side that it does not return, and
foot locking runs in fixed blocks of frames (:mod:`.footlock`), so any window gives the
same values as the whole log at the same frame (tested to 1e-6 m).

The simulator owns the root: its plane position is the smoothed simulated position plus
the motion's small sway, its heading follows where the agent is going (held while it
stands). Gait motions share one phase (cycles), advanced at ``speed / stride`` so feet do
not skate, and stay in step when walk and run blend. Motions with an enter/exit part
(crouch down, hold, up) play the exit before the state ends: the renderer is offline and
knows the future. World frame: Y up; a plane point (x, y) on level k is at
(x, k * level_height_m, -y).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from replay import limits
from replay.animation import footlock
from replay.animation.catalog import Catalog
from replay.animation.export import agent_index
from replay.animation.ground import Body
from replay.animation.poses import ClipBank, Poses, leg_poses, pose_window
from replay.animation.timeline import (
    MAX_EXTENSION_S,
    NONE,
    TURN_S,
    WALK,
    Timeline,
    build_timeline,
)
from replay.errors import OptionError, SceneError, place
from replay.motion import quat
from replay.motion.curves import smoothstep
from replay.simlog.tracks import Tracks

if TYPE_CHECKING:
    from replay.simlog.exits import Openings

LOCOMOTION = "locomotion"
# Foot locking runs in blocks of frames, each from a clean state WARMUP frames earlier,
# blended into the next block over BLEND frames (docs/animation.md).
LOCK_BLOCK = 64
LOCK_WARMUP = 32
LOCK_BLEND = 16
_CACHED_BLOCKS = 16


@dataclass(frozen=True)
class AnimationOptions:
    """Settings a scene's ``[animation]`` table can change (docs/scenes.md)."""

    fps: float = 30.0
    seed: int = 0
    smoothing_s: float = 0.1  # Gaussian sigma of the path smoothing
    heading_distance_m: float = 0.6  # the heading is where the agent goes over this ...
    heading_window_s: float = 2.0  # ... within at most this window (a slow shuffle)
    heading_smoothing_s: float = 0.15  # Gaussian sigma of the heading angle: bounds turns
    hold_heading_below_m_s: float = 0.3  # keep the last heading while slower than this
    idle_below_m_s: float = 0.05  # pure idle at or below this speed ...
    walk_above_m_s: float = 0.25  # ... pure gait at or above this one (a shuffle walks)
    blend_smoothing_s: float = 0.5  # Gaussian sigma of the speed that picks idle/walk/run
    transition_s: float = 0.3  # cross-fade between states with alike poses (longer if not)
    part_fade_s: float = 0.15  # cross-fade between a motion's enter, hold and exit parts
    presence_gap_s: float = 0.0  # rows further apart start a new presence; 0: 3 ticks
    level_height_m: float = 3.0
    fade_s: float = 0.5  # an agent fades in or out over this where its track begins or ends
    walk_on_m: float = 1.0  # ... after walking on this far beyond the opening it leaves by
    variety: float = 0.08  # relative spread of per-agent rates (in-place loops)
    foot_lock: bool = True  # hold planted toes with leg IK (see replay.animation.footlock)
    ground_contact: bool = True  # raise bodies that would go below the floor (.ground)

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float | int) and not isinstance(value, bool):
                if not np.isfinite(value):
                    raise OptionError(
                        "AnimationOptions", f.name, f"expected a finite number, got {value!r}"
                    )
        if not self.fps > 0:
            raise OptionError("AnimationOptions", "fps", f"expected a number > 0, got {self.fps!r}")
        limits.check("fps", self.fps, where="fps")
        for name in (
            "smoothing_s",
            "heading_window_s",
            "heading_distance_m",
            "heading_smoothing_s",
            "hold_heading_below_m_s",
            "idle_below_m_s",
            "blend_smoothing_s",
            "transition_s",
            "part_fade_s",
            "presence_gap_s",
            "level_height_m",
            "fade_s",
            "walk_on_m",
        ):
            if not getattr(self, name) >= 0:
                raise OptionError(
                    "AnimationOptions", name, f"expected a number >= 0, got {getattr(self, name)!r}"
                )
        for name in ("smoothing_s", "heading_smoothing_s", "blend_smoothing_s"):
            # scipy's Gaussian kernel spans 4 sigma either side: 8 sigma + 1 frames, and
            # a window computes that much beyond its frames.
            seconds = getattr(self, name)
            limits.check(
                "frames",
                8 * seconds * self.fps + 1,
                where=name,
                what="frames of smoothing kernel",
                asked=f"8 x {limits.count(seconds)} s at {limits.count(self.fps)} fps",
            )
        limits.check("extent", self.level_height_m, where="level_height_m")
        if not self.walk_above_m_s > self.idle_below_m_s:
            raise OptionError(
                "AnimationOptions",
                "walk_above_m_s",
                f"expected more than idle_below_m_s ({self.idle_below_m_s}), "
                f"got {self.walk_above_m_s!r}",
            )
        if not self.fade_s <= 1.0:
            raise OptionError(
                "AnimationOptions", "fade_s", f"expected at most 1 s, got {self.fade_s!r}"
            )
        if not 0 <= self.variety < 1:
            raise OptionError(
                "AnimationOptions", "variety", f"expected a number in [0, 1), got {self.variety!r}"
            )


@dataclass(frozen=True, eq=False)
class Window:
    """The schedule of some frames for the agents present in them.

    ``frames`` (n,) frame indices and ``times`` (n,) seconds on the log's clock;
    ``agents`` (a,) indices into ``Animation.agent_ids``. Arrays are (n, a) unless
    said: ``valid``; ``plane`` (n, a, 2) the smoothed simulated path and ``sim_plane``
    the simulated one, interpolated; ``height`` / ``sim_height`` floor heights (m);
    ``heading`` (radians, 0 faces world +Z); ``speed`` and ``blend_speed`` (m/s, the
    latter smoothed over ``blend_smoothing_s``: it picks the gait); ``phase`` (gait
    cycles); ``distance`` (m along the span); ``run`` (state run id, -1 absent);
    ``color`` (the log's action code, held at least half a second); ``alpha`` (opacity,
    0..1: below 1 while the agent fades in or out); ``logged`` (the log has the agent
    at the frame: valid and not in its track's walk-on or fade beyond its rows);
    ``foot_lock``
    (n, a, feet, 2) horizontal toe offsets (world x, z) and ``foot_planted``
    (n, a, feet), or None without foot locking.
    """

    frames: np.ndarray
    times: np.ndarray
    agents: np.ndarray
    valid: np.ndarray
    plane: np.ndarray
    sim_plane: np.ndarray
    height: np.ndarray
    sim_height: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    blend_speed: np.ndarray
    phase: np.ndarray
    distance: np.ndarray
    run: np.ndarray
    color: np.ndarray
    alpha: np.ndarray
    logged: np.ndarray
    foot_lock: np.ndarray | None = None
    foot_planted: np.ndarray | None = None

    def agent_slot(self, agent: int) -> int:
        """Column of agent index ``agent`` in this window's arrays, or -1."""
        hit = np.searchsorted(self.agents, agent)
        return int(hit) if hit < self.agents.shape[0] and self.agents[hit] == agent else -1


class FrameClock:
    """Output frames: ``n_frames`` at ``fps`` from ``start_s`` to ``end_s`` (seconds on the
    log's clock). An :class:`Animation` and a render's plan share it, so they agree on
    every frame."""

    start_s: float
    end_s: float
    fps: float
    n_frames: int

    def frame_time(self, frames) -> np.ndarray:
        return self.start_s + np.asarray(frames) / self.fps

    def frame_index(self, time: float) -> int:
        """The frame nearest ``time`` (seconds on the log's clock); every time from the
        first to the last tick has one."""
        check_time(time, start_s=self.start_s, end_s=self.end_s, fps=self.fps)
        return int(np.clip(np.rint((time - self.start_s) * self.fps), 0, self.n_frames - 1))


class Animation(FrameClock):
    """A log's tracks on a catalog, ready to pose any window of frames.

    Build with :func:`animate`. ``n_frames`` frames at ``options.fps`` from the log's
    first tick cover every tick (the last frame is at or just after the last tick).
    """

    def __init__(
        self,
        tracks: Tracks,
        catalog: Catalog,
        options: AnimationOptions,
        openings: Openings | None = None,
        body: Body | None = None,
    ):
        if tracks.n_ticks < 1 or tracks.n_agents < 1 or tracks.n_rows < 1:
            raise SceneError(f"{tracks.source}: the log has no agents or no ticks to animate")
        self.tracks, self.catalog, self.options = tracks, catalog, options
        if openings is None:
            from replay.simlog.exits import openings as log_openings  # shapely: not at start-up

            openings = log_openings(tracks)
        self.openings = openings
        self.body = body
        self.fps = float(options.fps)
        self.start_s = float(tracks.times[0])
        self.end_s = float(tracks.times[-1])
        self.n_frames = _frame_count(self.end_s - self.start_s, self.fps, tracks.source)
        self.agent_ids = tracks.agent_ids
        self.states, state_of_action = _states(tracks, catalog)
        self.bank = ClipBank(catalog)
        self.transitions = _transitions(catalog, self.states, options.transition_s)
        ids = tracks.agent_ids
        self.clock_offset = _agent_uniform(options.seed, ids, 1) * 60.0
        self.rate = 1.0 + options.variety * (2.0 * _agent_uniform(options.seed, ids, 2) - 1.0)
        self.timeline: Timeline = build_timeline(
            tracks,
            state_of_action=state_of_action,
            stride=lambda speed: _stride(catalog, speed),
            half_frame_s=0.5 / self.fps,
            gap_s=options.presence_gap_s or None,
            heading_window_s=options.heading_window_s,
            heading_distance_m=options.heading_distance_m,
            hold_below_m_s=options.hold_heading_below_m_s,
            level_height_m=options.level_height_m,
            smoothing_s=options.smoothing_s,
            agent_angles=2 * np.pi * _agent_uniform(options.seed, ids, 3),
            agent_phases=_agent_uniform(options.seed, ids, 0),
            openings=self.openings,
            fade_s=options.fade_s,
            walk_on_m=options.walk_on_m,
        )
        # A row step of up to gap_s spans that many frames: the phase of a frame looks at
        # the step's ends. No step is longer than the log (a one-tick log's gap_s is inf).
        step_s = min(self.timeline.gap_s, self.end_s - self.start_s)
        self._margin = _margin_frames(options) + int(np.ceil(step_s * self.fps)) + 1
        self._blocks: OrderedDict = OrderedDict()

    # ------------------------------------------------------------------ frames
    @property
    def times(self) -> np.ndarray:
        """(F,) seconds of every frame on the log's clock."""
        return self.frame_time(np.arange(self.n_frames))

    def agent_index(self, agent_id) -> int:
        """Position of ``agent_id`` in ``agent_ids``; a SceneError listing ids if absent."""
        return agent_index(self.agent_ids, agent_id)

    def present(self, first: int, last: int) -> np.ndarray:
        """Sorted indices of the agents present at any frame from ``first`` to ``last``."""
        tl = self.timeline
        t0, t1 = self.frame_time(first), self.frame_time(last)
        live = (tl.span_begin <= t1) & (tl.span_end >= t0)
        return np.unique(tl.span_agent[live])

    def max_present(self) -> int:
        """The most agents present at once (span overlaps; half a frame of slack)."""
        tl = self.timeline
        events = np.concatenate([tl.span_begin, tl.span_end])
        step = np.r_[np.ones(tl.span_begin.shape[0], int), -np.ones(tl.span_end.shape[0], int)]
        order = np.lexsort((-step, events))  # a begin before an end at the same time
        return int(np.cumsum(step[order]).max(initial=0))

    # ------------------------------------------------------------------ windows
    def window(self, frames=None, agents=None, *, foot_lock: bool | None = None) -> Window:
        """The schedule of ``frames`` (indices, any order; the range they span is what
        is computed; default every frame, for small logs) for the agents present there,
        or for the agent indices ``agents``."""
        if frames is None:
            frames = np.arange(self.n_frames)
        frames = np.atleast_1d(np.asarray(frames, dtype=np.int64))
        if frames.size == 0 or frames.min() < 0 or frames.max() >= self.n_frames:
            raise SceneError(f"frames must lie in 0..{self.n_frames - 1}")
        lo, hi = int(frames.min()), int(frames.max()) + 1
        wanted = None if agents is None else np.unique(np.asarray(agents, dtype=np.int64))
        win = self._sample(lo, hi, wanted)
        if foot_lock is None:
            foot_lock = self.options.foot_lock
        if foot_lock:
            win = self._with_foot_lock(win, shared=agents is None)
        if frames.size != hi - lo or np.any(frames != np.arange(lo, hi)):
            win = _take_frames(win, frames - lo)
        return win

    def poses(self, frames=None, agents=None) -> Poses:
        """Poses of ``frames`` (default all) for the agents present there (or the agent
        indices ``agents``)."""
        return pose_window(self, self.window(frames, agents))

    def _sample(self, lo: int, hi: int, agents, *, margin: int | None = None) -> Window:
        """Frames ``lo..hi-1`` of the agents present there (or ``agents``), computed with
        ``margin`` frames either side so every smoothing kernel sees what the whole log
        would give it."""
        opt, tl, tracks = self.options, self.timeline, self.tracks
        m = self._margin if margin is None else margin
        f0, f1 = max(lo - m, 0), min(hi + m, self.n_frames)
        frames = np.arange(f0, f1)
        times = self.frame_time(frames)
        agents = self._candidates(times, agents)
        reach = max(tl.gap_s, MAX_EXTENSION_S) + 0.5 / self.fps
        rows = _rows_around(tracks, tl, times, agents, reach=reach)
        valid, r0, r1, w, beyond = _bracket(tl, rows, times, 0.5 / self.fps)
        sim_plane = _lerp2(tl.xy(r0), tl.xy(r1), w)
        sim_height = _lerp2(tl.floor(r0), tl.floor(r1), w)
        target = tl.heading[r0].astype(np.float64)  # the step from the row before the frame
        ext = _extend(tl, r0, beyond, valid, self.options.fade_s)
        sim_plane = np.where(ext.inside[..., None], ext.plane, sim_plane)
        target = np.where(ext.inside, ext.heading, target)
        nearest = np.where(w < 0.5, r0, r1)
        run = np.where(valid, tl.run[nearest], -1)
        color = np.where(valid, tl.color[nearest], -1).astype(np.int16)
        sim_plane = np.where(valid[..., None], sim_plane, 0.0)
        sim_height = np.where(valid, sim_height, 0.0)

        sigma = opt.smoothing_s * self.fps
        plane = _smooth(sim_plane, valid, sigma)
        height = _smooth(sim_height[..., None], valid, sigma)[..., 0]
        velocity = _velocity(plane, valid, self.fps)
        speed = np.linalg.norm(velocity, axis=-1)
        along = _along_steps(plane, valid, times, tl.time(r0), tl.time(r1), w)
        phase = np.where(ext.inside, ext.phase, _lerp(tl.phase, r0, r1, along))
        distance = np.where(ext.inside, ext.distance, _lerp(tl.distance, r0, r1, along))
        # Stop-and-go queues change speed every tick; weights that followed it would
        # flick the legs between idle and stride poses.
        blend_speed = _smooth(
            speed[..., None], valid, opt.blend_smoothing_s * self.fps, taper=False
        )[..., 0]
        # The target changes at rows; smoothing it (unwrapped) bounds the turning rate:
        # a reversal turns over about 2.5 sigma instead of in one frame.
        heading = _smooth(
            target[..., None], valid, opt.heading_smoothing_s * self.fps, taper=False
        )[..., 0]

        core = slice(lo - f0, hi - f0)
        present = valid[core].any(axis=0)
        pick = (core, present)
        return Window(
            frames=frames[core],
            times=times[core],
            agents=agents[present],
            valid=valid[pick],
            plane=plane[pick],
            sim_plane=sim_plane[pick],
            height=height[pick],
            sim_height=sim_height[pick],
            heading=heading[pick],
            speed=speed[pick],
            blend_speed=blend_speed[pick],
            phase=phase[pick],
            distance=distance[pick],
            run=run[pick],
            color=color[pick],
            alpha=ext.alpha[pick],
            logged=(valid & ~ext.inside)[pick],
        )

    def _candidates(self, times, agents) -> np.ndarray:
        tl = self.timeline
        live = (tl.span_begin <= times[-1]) & (tl.span_end >= times[0])
        present = np.unique(tl.span_agent[live])
        return present if agents is None else np.intersect1d(present, agents)

    # ------------------------------------------------------------------ foot locking
    def _with_foot_lock(self, win: Window, *, shared: bool) -> Window:
        """``win`` with the toe offsets of the lock blocks it overlaps.

        Frame f belongs to block ``f // LOCK_BLOCK``; in a block's first ``LOCK_BLEND``
        frames its values fade in over those of the block before (which runs on that
        far for the purpose), so a foot held across a block edge never jumps.
        """
        n, a = win.valid.shape
        feet = len(self.catalog.feet)
        offsets = np.zeros((n, a, feet, 2), np.float32)
        planted = np.zeros((n, a, feet), bool)
        f = win.frames
        block = f // LOCK_BLOCK
        u = f - block * LOCK_BLOCK
        blend = (block > 0) & (u < LOCK_BLEND)
        fade = smoothstep((u + 1.0) / (LOCK_BLEND + 1.0))
        weights = (np.where(blend, fade, 1.0), 1.0 - fade)
        first = int(block.min()) - (1 if blend.any() else 0)
        for b in range(first, int(block.max()) + 1):
            own, tail = block == b, (block == b + 1) & blend
            if not (own.any() or tail.any()):
                continue
            frames_b, agents_b, off, held = self._lock_block(b, None if shared else win.agents)
            if agents_b.size == 0:
                continue
            col = np.minimum(np.searchsorted(agents_b, win.agents), agents_b.size - 1)
            cols = np.flatnonzero(agents_b[col] == win.agents)
            for mask, weight in zip((own, tail), weights, strict=True):
                rows = np.flatnonzero(mask)
                if rows.size == 0:
                    continue
                src = f[rows] - frames_b[0]
                values = off[src[:, None], col[cols][None, :]]
                offsets[rows[:, None], cols[None, :]] += (
                    weight[rows][:, None, None, None] * values
                ).astype(np.float32)
                if mask is own:
                    planted[rows[:, None], cols[None, :]] = held[src[:, None], col[cols][None, :]]
        return _replace(win, foot_lock=offsets, foot_planted=planted)

    def _lock_block(self, b: int, agents):
        """(frames, agents, offsets, planted) of lock block ``b``: frames from
        ``b * LOCK_BLOCK`` to ``LOCK_BLEND`` past its end, from a clean state
        ``LOCK_WARMUP`` frames before it. Cached for all agents."""
        if agents is None and b in self._blocks:
            self._blocks.move_to_end(b)
            return self._blocks[b]
        start = b * LOCK_BLOCK
        lo = max(start - LOCK_WARMUP, 0)
        hi = min(start + LOCK_BLOCK + LOCK_BLEND, self.n_frames)
        if hi <= start:
            empty = np.zeros((0,), np.int64)
            return empty, empty, np.zeros((0, 0, 2, 2)), np.zeros((0, 0, 2), bool)
        win = self._sample(lo, hi, agents)
        toes = leg_poses(self, win)
        floor = win.height + self.catalog.foot_level
        off, held = footlock.lock_offsets(toes, floor, win.valid, self.fps)
        keep = slice(start - lo, None)
        block = (win.frames[keep], win.agents, off[keep], held[keep])
        if agents is None:
            self._blocks[b] = block
            if len(self._blocks) > _CACHED_BLOCKS:
                self._blocks.popitem(last=False)
        return block


def animate(
    tracks: Tracks,
    catalog: Catalog,
    options: AnimationOptions | None = None,
    *,
    openings: Openings | None = None,
    body: Body | None = None,
) -> Animation:
    """The animation of every agent of ``tracks`` on ``catalog`` motions (see the module
    docstring); O(rows) now, the rest per window. ``openings``: where agents leave and
    arrive (default: the log's exits, inferred where it records none); ``body``: the
    probes of the surface kept above the floor (:mod:`.ground`; None: none, no raise)."""
    return Animation(tracks, catalog, options or AnimationOptions(), openings, body)


# ------------------------------------------------------------------ the frame grid
def check_time(time: float, /, *, start_s: float, end_s: float, fps: float) -> None:
    """Raise a SceneError unless ``time`` (s) has a frame: it lies from the log's first
    tick ``start_s`` to its last ``end_s``, with half a frame of slack at ``fps``.

    Needs only the log's times, so a command can check before it animates anything."""
    slack = 0.5 / fps
    if not (np.isfinite(time) and start_s - slack <= time <= end_s + slack):
        raise SceneError(
            f"time {time:g} s is outside the log, which runs from {start_s:g} to {end_s:g} s"
        )


def _frame_count(duration: float, fps: float, source: str = "") -> int:
    """Frames from the first tick until one at or just after the last tick, checked
    against the ``frames`` limit before any array of that many frames exists."""
    size = np.floor(duration * fps + 1e-6) + 1  # a float: it cannot overflow
    limits.check(
        "frames",
        size,
        where=place(source or None),
        asked=f"{limits.count(duration)} s at {limits.count(fps)} fps",
    )
    n = int(size)
    return n + 1 if (n - 1) / fps < duration - 1e-9 else n


def _margin_frames(opt: AnimationOptions) -> int:
    """Frames a window computes either side: the radius of every smoothing kernel it
    chains (path, then its velocity, then the blend speed; the heading), plus slack."""

    def radius(sigma_s: float) -> int:
        return int(4.0 * sigma_s * opt.fps + 0.5)  # gaussian_filter1d's truncate = 4

    path = radius(opt.smoothing_s)
    return path + 1 + max(radius(opt.blend_smoothing_s), radius(opt.heading_smoothing_s)) + 2


def _take_frames(win: Window, index: np.ndarray) -> Window:
    values = {}
    for f in fields(win):
        value = getattr(win, f.name)
        if f.name == "agents" or value is None:
            values[f.name] = value
        else:
            values[f.name] = value[index]
    return Window(**values)


def _replace(win: Window, **changes) -> Window:
    values = {f.name: getattr(win, f.name) for f in fields(win)}
    values.update(changes)
    return Window(**values)


# ------------------------------------------------------------------ rows -> frames
def _rows_around(tracks: Tracks, tl: Timeline, times, agents, *, reach: float):
    """(tick_times, table): the ticks around ``times`` (``reach`` s beyond either end)
    and, for each of them and each of ``agents``, the series position of the agent's row
    there (-1 for none)."""
    ticks = tracks.times
    k_lo = max(int(np.searchsorted(ticks, times[0] - reach, side="left")) - 1, 0)
    k_hi = min(int(np.searchsorted(ticks, times[-1] + reach, side="right")) + 1, tracks.n_ticks)
    r_lo, r_hi = tracks.tick_starts[k_lo], tracks.tick_starts[k_hi]
    row_agent = tracks.rows.agent[r_lo:r_hi]
    slot = np.full(tracks.n_agents, -1, dtype=np.int64)
    slot[agents] = np.arange(agents.shape[0])
    keep = slot[row_agent] >= 0
    table = np.full((k_hi - k_lo, agents.shape[0]), -1, dtype=np.int64)
    table[tracks.rows.tick[r_lo:r_hi][keep] - k_lo, slot[row_agent[keep]]] = tl.series_of_row[
        r_lo:r_hi
    ][keep]
    return ticks[k_lo:k_hi], table


def _bracket(tl: Timeline, rows, times, half_frame: float):
    """Which rows each frame interpolates: (valid, r0, r1, w, beyond), all (n, a); the
    value at a frame is ``v[r0] + w * (v[r1] - v[r0])``.

    Between two rows of one span the frame interpolates them; within half a frame of a
    row beyond which the span has none (before its first, after its last) it takes that
    row; within a span's extensions it takes the span's last (first) row and ``beyond``
    is the time since it (minus the time until it); elsewhere the agent is absent.
    """
    tick_times, table = rows
    tw = table.shape[0]
    idx = np.arange(tw)[:, None]
    last = np.maximum.accumulate(np.where(table >= 0, idx, -1), axis=0)
    before = np.where(last >= 0, np.take_along_axis(table, np.maximum(last, 0), axis=0), -1)
    nxt = np.minimum.accumulate(np.where(table >= 0, idx, tw)[::-1], axis=0)[::-1]
    after = np.where(nxt < tw, np.take_along_axis(table, np.minimum(nxt, tw - 1), axis=0), -1)
    k = np.searchsorted(tick_times, times, side="right") - 1
    rb = np.where((k >= 0)[:, None], before[np.clip(k, 0, tw - 1)], -1)
    ra = np.where((k + 1 < tw)[:, None], after[np.clip(k + 1, 0, tw - 1)], -1)
    has_b, has_a = rb >= 0, ra >= 0
    rb, ra = np.maximum(rb, 0), np.maximum(ra, 0)
    t = times[:, None]
    same = has_b & has_a & (tl.span[rb] == tl.span[ra])
    t_b, t_a = tl.time(rb), tl.time(ra)
    # A row beyond which its span has no row reaches as far as the span's extension.
    sb, sa = tl.span[rb], tl.span[ra]
    out_reach = np.where(tl.span_last[sb] == rb, tl.out_s[sb], 0.0)
    in_reach = np.where(tl.span_first[sa] == ra, tl.in_s[sa], 0.0)
    after_b, before_a = t - t_b, t_a - t
    end_b = ~same & has_b & (after_b <= half_frame + out_reach + 1e-9)
    start_a = ~same & ~end_b & has_a & (before_a <= half_frame + in_reach + 1e-9)
    valid = same | end_b | start_a
    r0 = np.where(same | end_b, rb, ra)
    r1 = np.where(same, ra, r0)
    t0 = np.where(same | end_b, t_b, t_a)
    span_t = np.where(same, t_a, t0) - t0
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(same & (span_t > 0), (t - t0) / np.where(span_t > 0, span_t, 1), 0.0)
    beyond = np.where(end_b, after_b, np.where(start_a, -before_a, 0.0))
    return valid, r0, r1, np.clip(w, 0.0, 1.0), beyond


@dataclass(frozen=True, eq=False)
class _Extended:
    """Values of the frames in a span's extensions (``inside``), all (n, a) but
    ``plane`` (n, a, 2); ``alpha`` holds for every frame (1 outside the fades, 0 where
    absent)."""

    inside: np.ndarray
    plane: np.ndarray
    heading: np.ndarray
    phase: np.ndarray
    distance: np.ndarray
    alpha: np.ndarray


def _extend(tl: Timeline, r0, beyond, valid, fade_s: float) -> _Extended:
    """The path, heading, gait clock and opacity of frames ``beyond`` seconds past the
    last row (before the first, when negative) of their span (timeline module docstring):
    a walk whose velocity turns from the track's into the walk's, fading over its last
    ``fade_s``, or a fade while slowing to a stop."""
    span = tl.span[r0]
    out = beyond > 0
    kind = np.where(out, tl.out_kind[span], tl.in_kind[span])
    length = np.where(out, tl.out_s[span], tl.in_s[span])
    inside = valid & (beyond != 0) & (kind != NONE)
    tau = np.minimum(np.abs(beyond), length)
    walk_v = np.where(out[..., None], tl.out_velocity[span], tl.in_velocity[span])
    start_v = np.where(out[..., None], tl.out_start[span], tl.in_start[span])
    walk = kind == WALK
    # Displacement = walk_v * a + start_v * b: a walk's velocity turns exponentially from
    # start_v into walk_v; a fade's slows linearly from start_v to 0.
    turned = TURN_S * (1.0 - np.exp(-tau / TURN_S))
    a = np.where(walk, tau - turned, 0.0)
    b = np.where(walk, turned, tau - tau * tau / (2.0 * np.maximum(length, 1e-9)))
    sign = np.where(out, 1.0, -1.0)
    plane = tl.xy(r0) + sign[..., None] * (walk_v * a[..., None] + start_v * b[..., None])
    metres = np.hypot(*np.moveaxis(walk_v, -1, 0)) * a + np.hypot(*np.moveaxis(start_v, -1, 0)) * b
    cycles = np.where(out, tl.out_cycles[span], tl.in_cycles[span])
    fade = np.where(walk, np.minimum(fade_s, length), length)
    fading = smoothstep((tau - (length - fade)) / np.maximum(fade, 1e-9))
    alpha = np.where(inside, 1.0 - fading, np.where(valid, 1.0, 0.0))
    # The facing turns with the velocity: from the row's heading to the walk's.
    row = tl.heading[r0].astype(np.float64)
    goal = np.where(out, tl.out_heading[span], tl.in_heading[span])
    heading = np.where(walk, row + (goal - row) * (1.0 - np.exp(-tau / TURN_S)), row)
    return _Extended(
        inside=inside,
        plane=plane,
        heading=heading,
        phase=tl.phase[r0] + sign * metres * cycles,
        distance=tl.distance[r0] + sign * metres,
        alpha=alpha.astype(np.float32),
    )


def _along_steps(plane, valid, times, t0, t1, w):
    """(n, a) how far each frame is along its row step, as a share of the distance the
    smoothed path covers in the step (the time share ``w`` where it covers none)."""
    n = plane.shape[0]
    moved = np.zeros(valid.shape)
    moved[1:] = np.where(valid[1:] & valid[:-1], np.linalg.norm(np.diff(plane, axis=0), axis=-1), 0)
    covered = np.cumsum(moved, axis=0)
    fps = 1.0 / (times[1] - times[0]) if n > 1 else 1.0

    def at(t):
        """``covered`` linearly interpolated at times ``t`` (n, a), clamped to the window."""
        u = np.clip((t - times[0]) * fps, 0.0, n - 1)
        i = np.minimum(np.floor(u).astype(np.int64), max(n - 2, 0))
        j = np.minimum(i + 1, n - 1)
        cols = np.arange(plane.shape[1])[None, :]
        return covered[i, cols] + (u - i) * (covered[j, cols] - covered[i, cols])

    c0, c1 = at(t0), at(t1)
    span = c1 - c0
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(span > 1e-9, (covered - c0) / np.where(span > 1e-9, span, 1.0), w)
    return np.where(w > 0, np.clip(share, 0.0, 1.0), 0.0)


def _lerp(values, r0, r1, w):
    return _lerp2(values[r0].astype(np.float64), values[r1].astype(np.float64), w)


def _lerp2(a, b, w):
    return a + (w[..., None] if a.ndim > w.ndim else w) * (b - a)


def _velocity(path, valid, fps: float) -> np.ndarray:
    """Central differences, one-sided where the agent enters or leaves, 0 when alone."""
    p = np.pad(path, ((1, 1), (0, 0), (0, 0)), mode="edge")
    ok = np.pad(valid, ((1, 1), (0, 0)))
    prev, nxt = ok[:-2] & valid, ok[2:] & valid
    central = (p[2:] - p[:-2]) * 0.5
    forward, backward = p[2:] - p[1:-1], p[1:-1] - p[:-2]
    v = np.where(
        (prev & nxt)[..., None],
        central,
        np.where(nxt[..., None], forward, np.where(prev[..., None], backward, 0.0)),
    )
    return v * fps


def _smooth(path, valid, sigma_frames: float, *, taper: bool = True) -> np.ndarray:
    """Valid-aware Gaussian smoothing over frames (normalised convolution).

    A positive kernel makes every output a convex combination of nearby simulated
    positions, so the path never overshoots (through a wall) beyond the simulated ones.
    Near the ends of an agent's presence the kernel is one-sided and would lag behind a
    moving agent, so with ``taper`` the smoothing fades out there (within 3 sigma).
    """
    if sigma_frames <= 0:
        return path.copy()
    from scipy.ndimage import gaussian_filter1d  # here: scipy costs the CLI's start-up

    v = valid.astype(np.float64)
    num = gaussian_filter1d(path * v[..., None], sigma_frames, axis=0, mode="constant")
    den = gaussian_filter1d(v, sigma_frames, axis=0, mode="constant")[..., None]
    out = np.where(den > 1e-9, num / np.maximum(den, 1e-9), path)
    if not taper:
        return np.where(valid[..., None], out, path)
    keep = smoothstep(_distance_to_gap(valid) / (3.0 * sigma_frames))[..., None]
    return np.where(valid[..., None], keep * out + (1.0 - keep) * path, path)


def _distance_to_gap(valid: np.ndarray) -> np.ndarray:
    """Frames from each (f, a) to the nearest frame where the agent is absent (the frames
    before the first and after the last count as absent)."""
    f = valid.shape[0]
    idx = np.arange(f)[:, None]
    before = np.maximum.accumulate(np.where(valid, -1, idx), axis=0)
    after = np.minimum.accumulate(np.where(valid, f, idx)[::-1], axis=0)[::-1]
    return np.minimum(idx - before, after - idx).astype(np.float64)


# ------------------------------------------------------------------ states and clocks
def _states(tracks: Tracks, catalog: Catalog):
    """The schedule's states -- 'locomotion' (idle and the gait) and every other motion --
    and the state of each action code (the last entry: rows without an action)."""
    locomotion = set(catalog.gait) | {catalog.idle}
    others = [m for m in catalog.motions if m not in locomotion]
    states = (LOCOMOTION, *others)
    code = {LOCOMOTION: 0, **{m: i + 1 for i, m in enumerate(others)}}
    lookup = np.array(
        [
            code[LOCOMOTION] if (m := catalog.resolve(w)) in locomotion else code[m]
            for w in tracks.vocabulary
        ]
        + [0],
        dtype=np.int16,
    )
    return states, lookup


def _stride(catalog: Catalog, speed) -> np.ndarray:
    """Stride length (m per gait cycle) of the speed-blended gait at each speed."""
    if not catalog.gait:
        return np.ones_like(speed)
    gait = [catalog.motions[g] for g in catalog.gait]
    speeds = np.array([g.facts.speed for g in gait])
    strides = np.array([g.facts.stride_length for g in gait])
    return np.interp(speed, speeds, strides)


def _transitions(catalog: Catalog, states, base: float) -> np.ndarray:
    """Cross-fade seconds between every pair of states, chosen from the motions' poses.

    ``base`` for poses alike; longer the further apart the motions' mean poses are (the
    largest joint angle between them), up to 3 x ``base`` at 135 degrees and beyond, so a
    crawl does not snap up to a walk in the time a walk turns into a run."""

    def mean_pose(name):
        m = catalog.motions[name]
        q = quat.unroll(m.rotations, axis=0)
        return quat.normalize(q.mean(axis=0))

    names = [
        (catalog.gait[0] if catalog.gait else catalog.idle) if s == LOCOMOTION else s
        for s in states
    ]
    poses = np.stack([mean_pose(n) for n in names])  # (S, J, 4)
    # Joints below the root only: the heading is the simulator's.
    angle = quat.angle_between(poses[:, None, 1:], poses[None, :, 1:]).max(axis=-1)
    return base * np.clip(angle / np.radians(45.0), 1.0, 3.0)


def _agent_uniform(seed: int, ids: np.ndarray, stream: int) -> np.ndarray:
    """Uniform [0, 1) numbers per agent from (seed, agent id, stream) alone.

    A counter-based hash (SplitMix64's finaliser), so an agent looks the same whatever
    other agents the log holds and in whatever order a reader lists them.
    """
    with np.errstate(over="ignore"):
        x = np.asarray(ids, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(
            (int(seed) * 0xD1B54A32D192ED03 + stream * 0x94D049BB133111EB) % 2**64
        )
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(np.float64) / float(2**53)
