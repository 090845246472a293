"""BVH writing: a :class:`~replay.motion.skeleton.Clip` as BVH text or an atomically written file.

The inverse of :mod:`replay.motion.bvh` (conventions in its docstring and docs/bvh.md): each
joint's channel layout and order come from its skeleton, angles in degrees chosen to
stay continuous from frame to frame (:func:`replay.motion.bvh.channels.channels_from_clip`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from replay.errors import BVHError, place
from replay.files import atomic_output
from replay.motion.bvh.channels import channels_from_clip
from replay.motion.skeleton import Clip, Skeleton


def write_bvh(
    path: str | os.PathLike[str], clip: Clip, *, decimals: int = 6, overwrite: bool = True
) -> None:
    """Write a clip as BVH, atomically (a temporary file in the same folder, then a
    rename: :func:`replay.files.atomic_output`; without ``overwrite`` it never replaces
    a file), with each joint's channel layout and order from its skeleton.

    Joints are written depth first, children in index order; End Sites follow a joint's
    children. End Site names are not kept by :class:`Skeleton` and are written unnamed.
    """
    path = Path(path)
    text = format_bvh(clip, decimals=decimals)
    try:
        with atomic_output(path, overwrite=overwrite) as tmp:
            tmp.write_text(text, encoding="utf-8", newline="\n")
    except OSError as err:
        raise BVHError(f"{place(path)}: cannot write: {err.strerror or err}") from err


def format_bvh(clip: Clip, *, decimals: int = 6) -> str:
    """The BVH text of a clip (see :func:`write_bvh`)."""
    if not isinstance(decimals, int | np.integer) or not 0 <= decimals <= 17:
        raise BVHError(f"expected decimals as a whole number 0-17, got {decimals!r}")
    if clip.frames == 0:
        raise BVHError("expected a clip with at least one frame, got none")
    skel = clip.skeleton
    if not any(skel.channels):
        raise BVHError("expected a skeleton with at least one channel, got none")
    bad = ~(np.isfinite(clip.rotations).all(axis=-1) & np.isfinite(clip.positions).all(axis=-1))
    if bad.any():
        frame, joint = np.argwhere(bad)[0]
        raise BVHError(
            f"expected finite rotations and positions, got NaN or inf at frame "
            f"{frame}, joint {skel.names[joint]!r}"
        )
    order = _depth_first(skel)
    lines = (
        ["HIERARCHY"]
        + _hierarchy_lines(skel, order)
        + ["MOTION", f"Frames: {clip.frames}", f"Frame Time: {_num(1.0 / clip.fps, 12)}"]
    )
    values = channels_from_clip(clip)
    starts = np.cumsum([0] + [len(c) for c in skel.channels])
    cols = np.concatenate([np.arange(starts[j], starts[j + 1]) for j in order])
    # Rounding first and adding 0.0 turns -0.000000 into 0.000000.
    values = np.round(values[:, cols.astype(np.int64)], decimals) + 0.0
    row = " ".join([f"%.{decimals}f"] * values.shape[1])
    body = ("\n".join([row] * clip.frames) + "\n") % tuple(values.ravel().tolist())
    return "\n".join(lines) + "\n" + body


def _depth_first(skel: Skeleton) -> list[int]:
    children: list[list[int]] = [[] for _ in range(len(skel))]
    for j, p in enumerate(skel.parents[1:], 1):
        children[p].append(j)
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    return order


def _hierarchy_lines(skel: Skeleton, order: list[int]) -> list[str]:
    depth = np.zeros(len(skel), dtype=np.int64)
    for j in order[1:]:
        depth[j] = depth[skel.parents[j]] + 1
    lines: list[str] = []
    open_stack: list[int] = []
    for j in order:
        while open_stack and open_stack[-1] != skel.parents[j]:
            _close_joint(skel, open_stack.pop(), lines)
        name = skel.names[j]
        # The reader joins a name's words with single spaces and splits off braces.
        if not name or name != " ".join(name.split()) or "{" in name or "}" in name:
            raise BVHError(
                f"expected joint names that read back the same (single spaces, "
                f"no braces, tabs or line breaks), got {name!r}"
            )
        ind = "\t" * int(depth[j])
        lines += [
            f"{ind}{'ROOT' if j == 0 else 'JOINT'} {name}",
            f"{ind}{{",
            f"{ind}\tOFFSET {_vec(skel.offsets[j])}",
            f"{ind}\tCHANNELS {' '.join((str(len(skel.channels[j])),) + skel.channels[j])}",
        ]
        open_stack.append(j)
    while open_stack:
        _close_joint(skel, open_stack.pop(), lines)
    return lines


def _close_joint(skel: Skeleton, j: int, lines: list[str]) -> None:
    ind = "\t" * _depth(skel, j)
    for parent, offset in skel.end_sites:
        if parent == j:
            lines += [
                f"{ind}\tEnd Site",
                f"{ind}\t{{",
                f"{ind}\t\tOFFSET {_vec(offset)}",
                f"{ind}\t}}",
            ]
    lines.append(f"{ind}}}")


def _depth(skel: Skeleton, j: int) -> int:
    d = 0
    while skel.parents[j] >= 0:
        j, d = skel.parents[j], d + 1
    return d


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _num(x: float, precision: int | None = None) -> str:
    """Shortest exact decimal, never in exponent form (some BVH readers reject it)."""
    if precision is None:
        return np.format_float_positional(float(x) + 0.0, trim="-")
    return np.format_float_positional(
        float(x), precision=precision, unique=False, fractional=False, trim="-"
    )
