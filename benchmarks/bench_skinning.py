"""Skinning all agents of a frame: replay's dense product against the usual alternatives.

Run: REPLAY_MOCAP_DIR=../shared/mocap .venv/bin/python benchmarks/bench_skinning.py
     [--agents 300] [--repeat 7]

The default avatar of CMU subject 02 (about 3,200 vertices, 31 joints), each agent in a
different frame of the real walk clip. Side by side, in one process, on the same poses:

* replay linear: :class:`replay.render.skinning.Skinner` (weights pre-multiplied into the rest
  vertices, one sparse (V, 4J) @ dense (4J, 3A) product), without and with normals;
* the same product with K dense (numpy BLAS);
* dense weights @ matrices: the (V, J) @ (J, 12A) product of blended matrices, then each
  blended matrix applied to its vertex (DESIGN.md's formulation);
* gather einsum: each vertex gathers its 4 influence matrices (A, V, 4, 3, 4);
* per-agent loop: replay's skinner called once per agent;
* replay dual quaternion: :class:`Skinner` with ``method="dual_quaternion"``.

Prints milliseconds per frame (best of --repeat, positions only unless the row says
normals) and each one's time relative to replay linear, and the largest difference of
each method's vertices from replay linear's (dual quaternions differ near joints).
"""

from __future__ import annotations

import argparse
import os
import timeit
from pathlib import Path

import numpy as np

from replay.motion import kinematics
from replay.motion.bvh import read_bvh
from replay.render.avatar import default_avatar
from replay.render.skinning import Skinner, skinning_transforms

ROOT = Path(__file__).resolve().parents[1]
MOCAP = Path(os.environ.get("REPLAY_MOCAP_DIR", ROOT.parent / "shared" / "mocap"))


def best_ms(fn, repeat: int) -> float:
    fn()  # warm up allocator and caches
    return min(timeit.repeat(fn, number=1, repeat=repeat)) * 1e3


def dense_blended_matrices(weights, vertices, transforms):
    """(V, J) @ (J, 12A): a blended 3x4 matrix per (vertex, agent), then applied."""
    a, j = transforms.shape[:2]
    blended = (weights @ transforms.transpose(1, 0, 2, 3).reshape(j, -1)).reshape(
        len(vertices), a, 3, 4
    )
    out = blended[..., 3] + np.einsum("vaij,vj->vai", blended[..., :3], vertices)
    return out.swapaxes(0, 1)


def gather_einsum(joints, joint_weights, homogeneous, transforms):
    """Each vertex gathers its influence matrices: (A, V, 4, 3, 4), then sums."""
    return np.einsum("vk,avkij,vj->avi", joint_weights, transforms[:, joints], homogeneous)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    clip = read_bvh(MOCAP / "walk_cmu_02_01.bvh")
    avatar = default_avatar(clip.skeleton)
    frames = 1 + np.arange(args.agents) % (clip.frames - 1)
    rot, pos = kinematics.forward_kinematics(
        clip.skeleton.parents, clip.rotations[frames], clip.positions[frames] * avatar.scale
    )
    lbs = Skinner(avatar)
    lbs_raw = Skinner(avatar, unit_normals=False)
    dqs = Skinner(avatar, method="dual_quaternion")
    w32 = avatar.weights.astype(np.float32)
    v32 = avatar.vertices.astype(np.float32)
    h32 = np.concatenate([v32, np.ones((len(v32), 1), np.float32)], 1)

    def transforms():
        return skinning_transforms(rot, pos, avatar.bind_matrices).astype(np.float32)

    k_dense = lbs._k.toarray()

    def dense_k():
        t = transforms().transpose(1, 3, 0, 2).reshape(4 * len(clip.skeleton), -1)
        return (k_dense @ t).reshape(len(v32), len(rot), 3).swapaxes(0, 1)

    rows = [
        ("replay linear, positions", lambda: lbs(rot, pos, normals=False)[0]),
        ("replay linear, + normals not rescaled", lambda: lbs_raw(rot, pos)[0]),
        ("replay linear, + unit normals", lambda: lbs(rot, pos)[0]),
        ("same product, dense K (BLAS)", dense_k),
        ("dense weights @ matrices", lambda: dense_blended_matrices(w32, v32, transforms())),
        (
            "gather einsum, 4 influences",
            lambda: gather_einsum(avatar.joints, avatar.joint_weights, h32, transforms()),
        ),
        (
            "per-agent loop (replay, 1 agent)",
            lambda: np.stack([lbs(rot[a], pos[a], normals=False)[0] for a in range(len(rot))]),
        ),
        ("replay dual quaternion, positions", lambda: dqs(rot, pos, normals=False)[0]),
        ("replay dual quaternion, + normals", lambda: dqs(rot, pos)[0]),
    ]
    reference = rows[0][1]()
    print(
        f"{args.agents} agents x {avatar.n_vertices} vertices, {len(clip.skeleton)} joints; "
        f"best of {args.repeat}, ms per frame"
    )
    print(f"{'method':38s} {'ms':>9s} {'x replay':>9s} {'max diff (m)':>13s}")
    base = None
    for name, fn in rows:
        ms = best_ms(fn, args.repeat)
        base = base or ms
        diff = np.abs(np.asarray(fn()) - reference).max()
        print(f"{name:38s} {ms:9.1f} {ms / base:8.1f}x {diff:13.2e}")


if __name__ == "__main__":
    main()
