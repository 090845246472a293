"""BVH reading speed: file bytes to joint rotations, replay.motion.bvh beside PyPI peers.

Every reader starts from the file path and goes as far towards per-joint rotations as
it can, side by side in one process on the same CMU clips:

* ``replay``: ``replay.motion.bvh.read_bvh`` -> Clip, quaternions (F, J, 4) and positions.
* ``bvhio``: ``bvhio.readAsBvh`` -> a glm quaternion per joint and frame (Python objects).
* ``bvhtoolbox``: ``BvhTree`` + ``bvhtransforms.get_quaternions`` per joint (transforms3d
  per frame) -> (F, 4) arrays per joint.
* ``bvh``: ``bvh.Bvh`` + ``frames_joint_channels`` per joint -> Euler angles (F, n) per
  joint; this package has no rotation conversion, so it stops at angles.
* ``floor``: ``np.loadtxt`` of the bare MOTION numbers, already in memory (no file
  read, no hierarchy, no angles): the speed of numpy's text parser alone.

MB/s is file bytes over the sum of per-file best times; ``agree`` is the largest
difference from replay's result (rotation angle in degrees, or angle value for ``bvh``).

Run:  .venv/bin/python benchmarks/bench_bvh.py [--repeat 5] [--peer-repeat 1] [--quick]
      [--readers replay,floor,bvhio,bvhtoolbox,bvh]
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from replay.motion import bvh, quat  # noqa: E402

MOCAP = Path(os.environ.get("REPLAY_MOCAP_DIR", ROOT.parent / "shared" / "mocap"))
QUICK = ("walk_cmu_02_01.bvh", "walk_cmu_02_02.bvh", "run_jog_cmu_02_03.bvh")


def rotation_order(channels) -> str:
    return "".join(c[0] for c in channels if c.endswith("rotation"))


def read_replay(path: Path):
    return bvh.read_bvh(path).rotations


def read_floor(block: bytes):
    return np.loadtxt(io.BytesIO(block), dtype=np.float64, comments=None, ndmin=2)


def read_bvhio(path: Path):
    import bvhio

    return bvhio.readAsBvh(str(path))


def bvhio_rotations(container) -> np.ndarray:
    def walk(joint):
        yield joint
        for child in joint.Children:
            yield from walk(child)

    return np.stack(
        [
            [[k.Rotation.w, k.Rotation.x, k.Rotation.y, k.Rotation.z] for k in joint.Keyframes]
            for joint in walk(container.Root)
        ],
        axis=1,
    )


def read_bvhtoolbox(path: Path):
    from bvhtoolbox import BvhTree, bvhtransforms

    tree = BvhTree(path.read_text())
    return np.stack(
        [
            bvhtransforms.get_quaternions(
                tree, name, "r" + rotation_order(tree.joint_channels(name)).lower()
            )
            for name in tree.get_joints_names()
        ],
        axis=1,
    )


def read_bvh_package(path: Path):
    import bvh as bvh_package

    tree = bvh_package.Bvh(path.read_text())
    return [
        np.array(
            tree.frames_joint_channels(
                name, [c for c in tree.joint_channels(name) if c.endswith("rotation")]
            ),
            dtype=float,
        )
        for name in tree.get_joints_names()
    ]


def motion_block(path: Path) -> bytes:
    data = path.read_bytes()
    start = data.index(b"\n", data.index(b"Frame Time")) + 1
    return data[start:]


def best_time(fn, arg, repeat: int):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn(arg)
        times.append(time.perf_counter() - t0)
    return min(times), result


def agreement(name: str, result, path: Path) -> float:
    """Largest difference from replay's reading of the same file."""
    if name == "replay":
        return 0.0
    if name == "floor":
        return float(np.abs(result - bvh.read_bvh_channels(path)[1]).max())
    if name == "bvh":
        skel, channels, _ = bvh.read_bvh_channels(path)
        rot = [
            i for i, c in enumerate(c for cs in skel.channels for c in cs) if c.endswith("rotation")
        ]
        return float(np.abs(np.concatenate(result, axis=1) - channels[:, rot]).max())
    rotations = bvhio_rotations(result) if name == "bvhio" else result
    reference = bvh.read_bvh(path).rotations
    return float(np.degrees(quat.angle_between(quat.normalize(rotations), reference)).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per file, fast readers")
    parser.add_argument(
        "--peer-repeat", type=int, default=1, help="runs per file, the pure-Python peers"
    )
    parser.add_argument("--quick", action="store_true", help="only the three S02 clips")
    parser.add_argument(
        "--readers",
        default="replay,floor,bvhio,bvhtoolbox,bvh",
        help="comma-separated subset of the readers (replay always runs)",
    )
    args = parser.parse_args()
    files = sorted(MOCAP.glob("*.bvh"))
    if args.quick:
        files = [f for f in files if f.name in QUICK]
    if not files:
        sys.exit(f"no BVH files in {MOCAP} (set REPLAY_MOCAP_DIR)")
    total = sum(f.stat().st_size for f in files)
    readers = {
        "replay": (read_replay, args.repeat),
        "floor": (read_floor, args.repeat),
        "bvhio": (read_bvhio, args.peer_repeat),
        "bvhtoolbox": (read_bvhtoolbox, args.peer_repeat),
        "bvh": (read_bvh_package, args.peer_repeat),
    }
    chosen = {"replay", *args.readers.split(",")}
    if unknown := chosen - set(readers):
        sys.exit(f"unknown readers: {', '.join(sorted(unknown))}; known: {', '.join(readers)}")
    readers = {name: spec for name, spec in readers.items() if name in chosen}
    print(f"{len(files)} files, {total / 1e6:.2f} MB, numpy {np.__version__}")
    seconds, agree = {}, {}
    for name, (fn, repeat) in readers.items():
        seconds[name], agree[name] = 0.0, 0.0
        for path in files:
            arg = motion_block(path) if name == "floor" else path
            try:
                t, result = best_time(fn, arg, repeat)
            except Exception as err:  # a peer that cannot read a file is reported, not fatal
                print(f"{name} failed on {path.name}: {type(err).__name__}: {err}")
                seconds[name] = float("nan")
                break
            seconds[name] += t
            agree[name] = max(agree[name], agreement(name, result, path))
    mbs = {name: total / s / 1e6 for name, s in seconds.items()}
    print("\n| reader | goes as far as | seconds | MB/s | replay speed / this | agree |")
    print("|---|---|---:|---:|---:|---:|")
    what = {
        "replay": "quaternions (F, J, 4)",
        "floor": "MOTION floats only",
        "bvhio": "glm quaternions",
        "bvhtoolbox": "quaternions per joint",
        "bvh": "Euler angles per joint",
    }
    for name in readers:
        same = "reference" if name == "replay" else f"{agree[name]:.1e}"
        print(
            f"| {name} | {what[name]} | {seconds[name]:.3f} | {mbs[name]:.2f} | "
            f"{mbs['replay'] / mbs[name]:.2f} | {same} |"
        )


if __name__ == "__main__":
    main()
