"""Draw key frames of every default motion as stick figures: ``docs/images/default_motions.png``.

Run ``.venv/bin/python assets/motions/contact_sheet.py [OUT.png]`` after regenerating the
clips, and look at the result: it is how the clips were checked by eye. Needs
matplotlib (installed with the ``test`` extra, through jupedsim); the clips are read from
the committed BVH files with the project's own reader and forward kinematics.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from replay.motion import quat
from replay.motion.bvh import read_bvh
from replay.motion.kinematics import forward_kinematics

HERE = Path(__file__).resolve().parent
OUT = HERE.parents[1] / "docs" / "images" / "default_motions.png"
# (clip, frames drawn side-on, spacing between them in metres)
ROWS = [
    ("idle", 3, 0.6),
    ("walk", 6, 0.75),
    ("run", 6, 0.9),
    ("crouch_down", 4, 0.7),
    ("crouch_up", 4, 0.7),
    ("crawl", 4, 1.35),
    ("jump", 7, 0.7),
]
FRONT = 2  # frames drawn face-on after the side views


def _segments(clip):
    """Bone segments (F, B, 2, 3) including End Sites, and a side code per bone."""
    skel = clip.skeleton
    grot, gpos = forward_kinematics(skel.parents, clip.rotations, clip.positions)
    segs, sides = [], []
    for j, p in enumerate(skel.parents):
        if p >= 0:
            segs.append(np.stack([gpos[:, p], gpos[:, j]], axis=1))
            sides.append(_side(skel.names[j]))
    for p, off in skel.end_sites:
        segs.append(np.stack([gpos[:, p], gpos[:, p] + quat.apply(grot[:, p], off)], axis=1))
        sides.append(_side(skel.names[p]))
    return np.stack(segs, axis=1), sides


def _side(name: str) -> str:
    if name.startswith(("Left", "LHip", "LThumb")):
        return "#1f5fbf"
    if name.startswith(("Right", "RHip", "RThumb")):
        return "#c8372d"
    return "#222222"


def draw(out: Path = OUT) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(ROWS), 1, figsize=(11, 1.55 * len(ROWS)), squeeze=False)
    for ax, (name, n, spacing) in zip(axes[:, 0], ROWS, strict=True):
        clip = read_bvh(HERE / f"{name}.bvh")
        segs, colours = _segments(clip)
        frames = np.linspace(0, clip.frames - 1, n).round().astype(int)
        # Side views (Z to the right), then face-on views (X to the right: the figure's
        # left, blue, is on the viewer's right, as when it walks towards us).
        views = [(f, 2, k * spacing) for k, f in enumerate(frames)]
        start = n * spacing + 0.3
        views += [
            (f, 0, start + k * 0.7) for k, f in enumerate(frames[:: max(1, n // FRONT)][:FRONT])
        ]
        for f, axis, x0 in views:
            for b, colour in enumerate(colours):
                xs = segs[f, b, :, axis] - segs[f, 0, 0, axis] + x0
                ax.plot(xs, segs[f, b, :, 1], color=colour, lw=1.5, solid_capstyle="round")
        ax.axhline(0.0, color="#999999", lw=0.6)
        ax.axvline(start - 0.3, color="#dddddd", lw=0.6)
        ax.set_aspect("equal")
        top = max(1.9, segs[frames, :, :, 1].max() + 0.2)
        ax.set_ylim(-0.05, top)
        ax.set_xlim(-0.7, start + 0.7 * (FRONT - 1) + 0.5)
        ax.set_xticks([])
        ax.set_yticks([0, 0.5, 1.0, 1.5])
        ax.tick_params(labelsize=6)
        ax.set_title(
            f"{name}: frames {', '.join(map(str, frames))} of {clip.frames} at "
            f"{clip.fps:g} fps, side on (facing right), then face on; metres",
            fontsize=7,
            loc="left",
        )
    fig.tight_layout(h_pad=0.4)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(draw(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
