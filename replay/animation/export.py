"""One agent's animation as a world-space BVH file (importable in Blender).

Metres, Y up; the simulation's plane point (x, y) is BVH (X, Z) = (x, -y); frame 0 is the
log's first tick; the animation's frame rate; the catalog skeleton's joint names and
channel layout (CMU convention for the shipped catalogs). Before an agent enters and
after it leaves, its first and last poses are held.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from replay import files
from replay.errors import SceneError
from replay.motion.bvh import write_bvh
from replay.motion.skeleton import Clip

if TYPE_CHECKING:  # schedule imports agent_index from here
    from replay.animation.schedule import Animation


def agent_index(agent_ids: ArrayLike, agent_id: int | None, /, *, where: str = "") -> int:
    """Position of ``agent_id`` in ``agent_ids`` (A,), the log's agents.

    A ``SceneError`` naming the id and the first ids of the log if it is absent
    (``where`` prefixes the message, e.g. ``"camera: "``).
    """
    ids = np.asarray(agent_ids)
    hits = np.flatnonzero(ids == agent_id) if agent_id is not None else np.zeros(0, np.int64)
    if len(hits) == 0:
        shown = ", ".join(str(i) for i in ids[:10]) + (" ..." if len(ids) > 10 else "")
        raise SceneError(
            f"{where}no agent with id {agent_id}; the log has {len(ids)} agents: {shown}"
        )
    return int(hits[0])


def agent_clip(anim: Animation, index: int) -> Clip:
    """The whole animation of agent ``index`` (position in ``anim.agent_ids``) as a Clip:
    every frame of the log, the agent's first pose held before it enters and its last
    after it leaves (and across gaps, the nearest)."""
    present = anim.present(0, anim.n_frames - 1)
    if index not in present:
        raise SceneError(f"agent {anim.agent_ids[index]} is never present in the log")
    tl = anim.timeline
    mine = tl.span_agent == index
    first = int(
        np.clip(
            np.ceil((tl.span_begin[mine].min() - anim.start_s) * anim.fps), 0, anim.n_frames - 1
        )
    )
    last = int(
        np.clip(np.floor((tl.span_end[mine].max() - anim.start_s) * anim.fps), 0, anim.n_frames - 1)
    )
    poses = anim.poses(np.arange(first, last + 1), [index])
    valid = np.flatnonzero(poses.valid[:, 0])
    # Every frame of the log maps to the nearest frame at which the agent exists.
    frames = np.arange(anim.n_frames) - first
    pos = np.clip(np.searchsorted(valid, frames), 0, len(valid) - 1)
    before = valid[np.maximum(pos - 1, 0)]
    after = valid[pos]
    nearest = np.where(np.abs(frames - before) <= np.abs(after - frames), before, after)
    skeleton = anim.catalog.skeleton
    return Clip(
        skeleton,
        poses.rotations[nearest, 0],
        poses.local_positions()[nearest, 0],
        anim.fps,
    )


def presence(anim: Animation, index: int) -> tuple[float, float]:
    """Seconds of agent ``index``'s presence: from its first row to its last, and its walk
    in or out or its fades beyond them (:mod:`replay.animation.timeline`)."""
    tl = anim.timeline
    mine = tl.span_agent == index
    half = 0.5 / anim.fps
    return float(tl.span_begin[mine].min() + half), float(tl.span_end[mine].max() - half)


def export_agent(
    anim: Animation, agent_id: int, path: str | os.PathLike[str], *, overwrite: bool = True
) -> Path:
    """Write agent ``agent_id``'s whole animation to the BVH file ``path``."""
    path = Path(path)
    write_bvh(path, agent_clip(anim, agent_index(anim.agent_ids, agent_id)), overwrite=overwrite)
    return path


def export_all(
    anim: Animation, folder: str | os.PathLike[str], *, overwrite: bool = True
) -> list[Path]:
    """Write every agent to ``folder/agent_<id>.bvh``, all files or none.

    ``folder`` is created if missing (its parent must exist). The files are written to a
    temporary folder inside it and moved together at the end (:func:`replay.files.commit_all`):
    an error or an interrupt part way leaves no new file. With ``overwrite`` existing
    regular files of those names are replaced; without, one of them fails the export.
    """
    folder = Path(folder)
    created = files.make_folder(folder)
    tmp = files.temporary_folder(folder)
    try:
        names = [f"agent_{int(a)}.bvh" for a in anim.agent_ids]
        for index, name in enumerate(names):
            files.check_interrupt()
            write_bvh(tmp / name, agent_clip(anim, index))
        return files.commit_all([(tmp / n, folder / n) for n in names], overwrite=overwrite)
    except BaseException:
        if created:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
