"""Forward kinematics: replay.motion.kinematics against bvhio and a per-joint loop, same clip.

Run: .venv/bin/python benchmarks/bench_fk.py [--clip PATH] [--repeat 5] [--agents 300]

All rows compute world positions of every joint of the same CMU clip (walk 02_01:
343 frames after the T-pose, 31 joints). Prints microseconds per frame (best of
--repeat) and each peer's time over replay's full-clip time, and checks that the
positions agree. ``bvhio`` (a peer, never imported by the package) poses its joint
objects frame by frame (``loadPose``) and reads ``PositionWorld``; the loop row is the
straightforward per-frame, per-joint code with 3x3 matrices.
"""

from __future__ import annotations

import argparse
import os
import timeit
from pathlib import Path

import numpy as np

from replay.motion import kinematics, quat
from replay.motion.bvh import read_bvh

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CLIP = (
    Path(os.environ.get("REPLAY_MOCAP_DIR", ROOT.parent / "shared" / "mocap"))
    / "walk_cmu_02_01.bvh"
)


def best_us(rows, repeat: int) -> list[float]:
    """Best time per frame of each row; rows alternate within each round, so a change
    in machine load (other processes) hits every row alike."""
    for _, fn, _ in rows:
        fn()  # warm up caches (and FK's depth-level table)
    best = [np.inf] * len(rows)
    for _ in range(repeat):
        for i, (_, fn, count) in enumerate(rows):
            best[i] = min(best[i], timeit.timeit(fn, number=1) * 1e6 / count)
    return best


def loop_fk(parents, rotations, positions) -> np.ndarray:
    """Per frame, per joint: the textbook version with rotation matrices."""
    mats = quat.to_matrix(rotations)
    f, j = rotations.shape[:2]
    out = np.empty((f, j, 3))
    for i in range(f):
        world = [None] * j
        for k in range(j):
            p = parents[k]
            if p < 0:
                world[k], out[i, k] = mats[i, k], positions[i, k]
            else:
                world[k] = world[p] @ mats[i, k]
                out[i, k] = out[i, p] + world[p] @ positions[i, k]
    return out


def bvhio_fk(root, joints, frames: int) -> np.ndarray:
    out = np.empty((frames, len(joints), 3))
    for i in range(frames):
        root.loadPose(i + 1)  # bvhio keeps the T-pose frame: skip it like the others
        out[i] = [tuple(j.PositionWorld) for j in joints]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", type=Path, default=DEFAULT_CLIP)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument(
        "--agents", type=int, default=300, help="batch size of the one-frame-per-agent row"
    )
    args = parser.parse_args()
    clip = read_bvh(args.clip)[1:]
    parents, rot, pos = clip.skeleton.parents, clip.rotations, clip.positions
    f, j = clip.frames, len(clip.skeleton)
    rng = np.random.default_rng(0)
    pick = rng.integers(0, f, args.agents)  # one pose per agent, as a render tick needs
    agents_rot, agents_pos = rot[pick], pos[pick]

    ours = kinematics.forward_kinematics(parents, rot, pos)[1]
    rows = [
        (
            "replay, whole clip (F, J) at once",
            lambda: kinematics.forward_kinematics(parents, rot, pos),
            f,
        ),
        (
            f"replay, {args.agents} agents x 1 frame",
            lambda: kinematics.forward_kinematics(parents, agents_rot, agents_pos),
            args.agents,
        ),
        (
            "replay, one frame per call",
            lambda: [kinematics.forward_kinematics(parents, rot[i], pos[i]) for i in range(f)],
            f,
        ),
        ("per-joint, per-frame loop (3x3 matrices)", lambda: loop_fk(parents, rot, pos), f),
    ]
    checks = [("per-joint loop", loop_fk(parents, rot, pos))]
    try:
        import bvhio
    except ImportError:
        print("bvhio not installed (pip install -e '.[bench]'): its row is left out")
    else:
        root = bvhio.readAsHierarchy(str(args.clip))
        joints = [entry[0] for entry in root.layout()]
        assert [x.Name for x in joints] == list(clip.skeleton.names)
        rows.append(("bvhio 1.5 loadPose + PositionWorld", lambda: bvhio_fk(root, joints, f), f))
        checks.append(("bvhio", bvhio_fk(root, joints, f)))

    print(f"{args.clip.name}: {f} frames, {j} joints; best of {args.repeat}")
    times = best_us(rows, args.repeat)
    print(f"{'forward kinematics':42s} {'us/frame':>10s} {'x replay clip':>14s}")
    for (name, _, _), us in zip(rows, times, strict=True):
        print(f"{name:42s} {us:10.2f} {us / times[0]:14.1f}")
    for name, theirs in checks:
        print(f"max |replay - {name}| = {np.abs(ours - theirs).max():.2e} units")


if __name__ == "__main__":
    main()
