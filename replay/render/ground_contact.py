"""Ground contact of an animation, measured on the avatar's skinned surface.

Every present agent's avatar is skinned at every frame (positions only, linear blend
skinning as rendered) and its lowest vertex compared with the agent's floor height:
the penetration is how far below the floor that vertex lies. The report gives the
deepest penetration, the body part and the agent and frame where it happens, and how
many agent-frames go deeper than a tolerance. ``replay metrics`` prints it; the
animation stage keeps bodies above the floor (:mod:`replay.animation.ground`), and this
measure, on the full mesh rather than the probes that correction uses, checks it.

World frame Y up, metres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from replay.animation.ground import Body, body_from_mesh
from replay.animation.poses import pose_window
from replay.animation.schedule import Animation
from replay.motion.skeleton import Skeleton
from replay.render.avatar import PART_NAMES, Avatar, default_avatar
from replay.render.skinning import Skinner

TOLERANCE_M = 0.02


@dataclass(frozen=True)
class GroundContact:
    """``depth_m``: the deepest any vertex goes below its floor (0: never below);
    ``part``, ``agent`` (id), ``frame`` and ``time_s`` where; ``frames_below``: agent-frames
    with a vertex more than ``tolerance_m`` below."""

    depth_m: float
    part: str
    agent: int
    frame: int
    time_s: float
    frames_below: int
    tolerance_m: float

    def as_dict(self) -> dict:
        return asdict(self)


def avatar_body(avatar: Avatar) -> Body:
    """The ground-contact probes of an avatar (:mod:`replay.animation.ground`): its rest
    vertices, each rigid with its heaviest joint."""
    rest_joints = -np.asarray(avatar.bind_matrices)[:, :3, 3]  # bind = inverse rest pose
    return body_from_mesh(avatar.vertices, np.asarray(avatar.joints)[:, 0], rest_joints)


def default_body(skeleton: Skeleton) -> Body:
    """The probes of the default avatar on ``skeleton`` (metres)."""
    return avatar_body(default_avatar(skeleton, scale=1.0))


def ground_penetration(
    anim: Animation,
    /,
    *,
    avatar: Avatar | None = None,
    chunk: int = 32,
    tolerance_m: float = TOLERANCE_M,
) -> GroundContact:
    """The :class:`GroundContact` of every agent of ``anim`` over all its frames, on
    ``avatar`` (default: the default avatar of the catalog's skeleton)."""
    avatar = default_avatar(anim.catalog.skeleton, scale=1.0) if avatar is None else avatar
    skinner = Skinner(avatar)
    parts = np.asarray(avatar.parts)
    worst = (0.0, -1, -1, -1)  # depth, vertex, agent index, frame
    below = 0
    for begin in range(0, anim.n_frames, chunk):
        frames = np.arange(begin, min(begin + chunk, anim.n_frames))
        win = anim.window(frames)
        if win.agents.size == 0:
            continue
        grot, gpos = pose_window(anim, win).global_joints()
        f, a = np.nonzero(win.valid)
        if f.size == 0:
            continue
        vertices, _ = skinner(grot[f, a], gpos[f, a], normals=False)
        depth = win.height[f, a][:, None] - vertices[..., 1]  # (m, V): metres below floor
        lowest = np.argmax(depth, axis=1)
        deepest = depth[np.arange(f.size), lowest]
        below += int(np.sum(deepest > tolerance_m))
        k = int(np.argmax(deepest))
        if deepest[k] > worst[0]:
            worst = (float(deepest[k]), int(lowest[k]), int(win.agents[a[k]]), int(frames[f[k]]))
    depth, vertex, agent, frame = worst
    return GroundContact(
        depth_m=depth,
        part=PART_NAMES[parts[vertex]] if vertex >= 0 else "",
        agent=int(anim.agent_ids[agent]) if agent >= 0 else -1,
        frame=frame,
        time_s=float(anim.frame_time(frame)) if frame >= 0 else 0.0,
        frames_below=below,
        tolerance_m=tolerance_m,
    )
