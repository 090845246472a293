"""Clips shared by the motion and join tests: real CMU takes and small synthetic ones."""

from functools import cache

import numpy as np
from conftest import require_mocap

from replay.motion import kinematics, quat
from replay.motion.bvh import read_bvh
from replay.motion.skeleton import Clip, Skeleton

WALK, JUMP = "walk_cmu_02_01.bvh", "jump_cmu_16_01.bvh"
RUN, WALK2 = "run_jog_cmu_02_03.bvh", "walk_cmu_02_02.bvh"


def cmu(name: str) -> Clip:
    """A real CMU clip (read once; every caller is checked for the mocap marker)."""
    return _read(require_mocap(name))


@cache
def _read(path) -> Clip:
    return read_bvh(path)


# ------------------------------------------------------------------- synthetic clips
def chain_skeleton(j=4, *, names=None, offsets=None):
    parents = np.arange(-1, j - 1)
    offsets = np.tile([0.0, 1.0, 0.0], (j, 1)) if offsets is None else offsets
    channels = [("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")] + [
        ("Zrotation", "Yrotation", "Xrotation")
    ] * (j - 1)
    return Skeleton(names or [f"j{i}" for i in range(j)], parents, offsets, channels)


def walker(frames=50, *, fps=30.0, speed=1.0, yaw=0.0, j=4, wobble=0.3, skeleton=None):
    """A chain that walks straight along its heading ``yaw`` at ``speed`` units/s."""
    skel = skeleton or chain_skeleton(j)
    t = np.arange(frames) / fps
    rot = quat.from_euler(
        np.stack([wobble * np.sin(2 * t + k) for k in range(3)], -1)[:, None, :]
        * np.ones((1, len(skel), 1)),
        "ZYX",
    )
    rot[:, 0] = kinematics.yaw_rotation(yaw)
    pos = np.broadcast_to(skel.offsets, (frames, len(skel), 3)).copy()
    pos[:, 0] = np.stack(
        [np.sin(yaw) * speed * t, np.full_like(t, 10.0), np.cos(yaw) * speed * t], -1
    )
    return Clip(skel, rot, pos, fps)


def random_tree(rng, j):
    return np.array([-1] + [int(rng.integers(0, i)) for i in range(1, j)])


# ------------------------------------------------------- other releases of a rig
def leaf_variant(clip: Clip, *, rename=(), drop=(), add=()) -> Clip:
    """``clip`` as another release of its database would name it: leaf joints renamed,
    dropped or added (an added leaf carries 3 rotation channels at its rest pose)."""
    sk, rename = clip.skeleton, dict(rename)
    keep = [i for i, n in enumerate(sk.names) if n not in drop]
    new = {old: k for k, old in enumerate(keep)}
    names = [rename.get(sk.names[i], sk.names[i]) for i in keep]
    parents = [-1 if sk.parents[i] < 0 else new[int(sk.parents[i])] for i in keep]
    offsets = [sk.offsets[i] for i in keep]
    channels = [sk.channels[i] for i in keep]
    ends = tuple((new[p], off) for p, off in sk.end_sites if p in new)
    rot, pos = clip.rotations[:, keep], clip.positions[:, keep]
    for name, parent, offset in add:
        names.append(name)
        parents.append(names.index(parent))
        offsets.append(np.asarray(offset, dtype=float))
        channels.append(("Zrotation", "Yrotation", "Xrotation"))
        rot = np.concatenate([rot, quat.identity((clip.frames, 1))], axis=1)
        pos = np.concatenate([pos, np.broadcast_to(offset, (clip.frames, 1, 3))], axis=1)
    return Clip(Skeleton(names, parents, np.array(offsets), channels, ends), rot, pos, clip.fps)


def release_2008(clip: Clip) -> Clip:
    """A 2008-release-style skeleton of a real MB clip: other finger names, a thumb
    missing, an extra toe tip."""
    return leaf_variant(
        clip,
        rename={"LeftHandIndex1": "LFingers", "RightHandIndex1": "RFingers"},
        drop=("RThumb",),
        add=(("LeftToeTip", "LeftToeBase", (0.0, 0.0, 1.5)),),
    )
