"""Cameras that ride with an agent: the follow and first-person views of a render, frame
by frame, and how they move.

:class:`Rider` feeds the camera policy of :mod:`replay.render.camera` (functions over
arrays) with one agent's track from the animation: its smoothed path, floor and heading
over a window of ``rig_margin_s`` either side of the frames asked for (and, for the
first-person view, its head from the poses), so a frame's camera is the same whatever
range is rendered. :func:`rider_figures` measures a rider over its agent's presence:
the largest yaw rate of the view and the frames a wall hides the agent.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from replay.animation.poses import pose_window
from replay.animation.schedule import Animation
from replay.render.camera import (
    TARGET_HEIGHT_M,
    Camera,
    follow_eyes,
    gaze_directions,
    head_joint,
    look_at,
    rig_margin_s,
    yaw_of,
)
from replay.render.occlusion import Occluders

CHUNK = 32  # frames of cameras computed together


class Rider:
    """The cameras of a ``follow`` or ``first_person`` view riding with agent index
    ``agent`` of ``anim``, frame by frame; each frame's camera is computed from the
    agent's track over ``rig_margin_s`` either side (replay.render.camera), so it is the
    same whatever range is rendered. Where the agent is absent its nearest frame of
    presence stands in."""

    def __init__(
        self,
        anim: Animation,
        agent: int,
        /,
        *,
        kind: str,
        yfov: float,
        distance_m: float,
        height_m: float,
        occluders: Occluders,
    ):
        """``yfov`` in radians; ``distance_m`` and ``height_m`` place a follow camera
        behind and above the agent, keeping it in sight of ``occluders``
        (:meth:`Occluders.of_building`)."""
        self.anim, self.agent, self.kind = anim, agent, kind
        self.yfov, self.distance_m, self.height_m = yfov, distance_m, height_m
        self.occluders = occluders
        self.head = head_joint(anim.catalog.skeleton)
        tl = anim.timeline
        mine = tl.span_agent == agent
        begins = np.rint((tl.span_begin[mine] - anim.start_s) * anim.fps + 0.5)
        ends = np.rint((tl.span_end[mine] - anim.start_s) * anim.fps - 0.5)
        self._lo = np.clip(begins, 0, anim.n_frames - 1).astype(np.int64)
        self._hi = np.clip(ends, 0, anim.n_frames - 1).astype(np.int64)
        self._margin = int(np.ceil(rig_margin_s() * anim.fps))
        self._cached: tuple[int, list[Camera]] = (0, [])

    def nearest_present(self, frames: ArrayLike) -> np.ndarray:
        """The frame of presence nearest each of ``frames``."""
        f = np.asarray(frames, dtype=np.int64)[:, None]
        near = np.clip(f, self._lo[None, :], self._hi[None, :])
        return near[np.arange(len(f)), np.argmin(np.abs(near - f), axis=1)]

    def camera(self, index: int) -> Camera:
        first, cameras = self._cached
        if not 0 <= index - first < len(cameras):
            # Chunks on a fixed grid, like the pipeline's poses: a frame's camera comes out
            # of the same computation whatever range is rendered (replay.parallel).
            first = index - index % CHUNK
            frames = np.arange(first, min(first + CHUNK, self.anim.n_frames))
            self._cached = (first, self.cameras(frames))
            first, cameras = self._cached
        return cameras[index - first]

    def cameras(self, frames: ArrayLike) -> list[Camera]:
        """The cameras of consecutive ``frames``."""
        frames = np.asarray(frames, dtype=np.int64)
        m = self._margin
        around = np.clip(np.arange(frames[0] - m, frames[-1] + m + 1), 0, self.anim.n_frames - 1)
        present = self.nearest_present(around)
        unique, back = np.unique(present, return_inverse=True)
        # Foot locking moves no head and no root: a follow view needs neither.
        win = self.anim.window(unique, [self.agent], foot_lock=self.kind == "first_person")
        col = win.agent_slot(self.agent)
        plane, floor = win.plane[back, col], win.height[back, col]
        heading = win.heading[back, col]
        core = m + np.arange(len(frames))  # clipping repeats edge frames: lengths stay
        fps = self.anim.fps
        if self.kind == "follow":
            targets = np.stack([plane[:, 0], floor + TARGET_HEIGHT_M, -plane[:, 1]], axis=-1)
            eyes = follow_eyes(
                targets,
                heading,
                distance_m=self.distance_m,
                height_m=self.height_m,
                fps=fps,
                occluders=self.occluders,
            )
            return [Camera(look_at(eyes[i], targets[i]), yfov=self.yfov) for i in core]
        poses = pose_window(self.anim, win)
        _, gpos = poses.global_joints()
        heads = gpos[back, col, self.head]
        gaze = gaze_directions(heading, fps=fps)
        return [
            Camera(look_at(heads[i] + 0.1 * gaze[i], heads[i] + 5.0 * gaze[i]), yfov=self.yfov)
            for i in core
        ]


def rider_figures(rider: Rider, *, chunk: int = 256) -> dict:
    """How a riding camera moves over its agent's whole presence: the largest yaw rate
    of its view (deg/s), and the frames in which a wall or obstacle is between its eye
    and the agent (the segment from the eye to ``TARGET_HEIGHT_M`` above the agent's
    floor; follow cameras only, a first-person eye is the agent's own)."""
    anim = rider.anim
    frames = np.concatenate(
        [np.arange(lo, hi + 1) for lo, hi in zip(rider._lo, rider._hi, strict=True)]
    )
    frames = np.unique(frames)
    yaws, hidden = [], 0
    for s in range(0, len(frames), chunk):
        part = frames[s : s + chunk]
        runs = np.split(part, np.flatnonzero(np.diff(part) > 1) + 1)
        for run in runs:
            cameras = rider.cameras(run)
            yaws.append(np.unwrap([yaw_of(c) for c in cameras]))
            if rider.kind == "follow":
                win = anim.window(run, [rider.agent])
                col = win.agent_slot(rider.agent)
                targets = np.stack(
                    [
                        win.plane[:, col, 0],
                        win.height[:, col] + TARGET_HEIGHT_M,
                        -win.plane[:, col, 1],
                    ],
                    axis=-1,
                )
                eyes = np.array([c.pose[:3, 3] for c in cameras])
                hidden += int(np.sum(rider.occluders.clear(eyes, targets) < 1.0 - 1e-9))
    rates = [np.abs(np.diff(y)) * anim.fps for y in yaws if len(y) > 1]
    worst = max((float(r.max()) for r in rates if r.size), default=0.0)
    return {
        "camera": rider.kind,
        "agent": int(anim.agent_ids[rider.agent]),
        "frames": len(frames),
        "yaw_rate_max_deg_s": float(np.degrees(worst)),
        "hidden_frames": hidden,
    }
