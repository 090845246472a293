"""BVH hierarchy parsing scales linearly: chains of 1,000 to 100,000 nested joints.

A valid BVH whose joints each nest in the one before once took 198 s at 100,000 joints
(5-14 s at 20,000: quadratic, from a list scan per joint name). The reader now checks
names in a dict and takes each line's tokens from the end of a reversed list. This
times ``parse_bvh`` on chains of growing depth (the ``joints`` limit raised, as
``--limit joints=N`` would) and prints the time per joint and the growth factor per
tenfold depth: about 10 is linear, about 100 quadratic. The same run times the rest
pose's forward kinematics, whose loop over depth levels is the reason for the default
limit of 1,000 joints.

Run:  .venv/bin/python benchmarks/bench_bvh_depth.py [--sizes 1000,10000,100000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from replay import limits  # noqa: E402
from replay.motion import kinematics  # noqa: E402
from replay.motion.bvh import parse_bvh  # noqa: E402


def chain(joints: int) -> bytes:
    lines = [
        "HIERARCHY",
        "ROOT j0",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 3 Zrotation Xrotation Yrotation",
    ]
    for i in range(1, joints):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * joints
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.0333333", " ".join(["0"] * (3 * joints))]
    return ("\n".join(lines) + "\n").encode()


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000,100000")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{'joints':>8} {'parse s':>9} {'µs/joint':>9} {'growth':>7} {'rest FK s':>10}")
    previous = None
    with limits.using(joints=max(sizes)):
        for n in sizes:
            text = chain(n)
            parse = best(lambda text=text: parse_bvh(text), args.repeat)
            clip = parse_bvh(text)
            fk = best(lambda clip=clip: kinematics.rest_positions(clip.skeleton), 1)
            growth = f"{parse / previous:7.1f}" if previous else f"{'':>7}"
            print(f"{n:>8,} {parse:9.3f} {1e6 * parse / n:9.1f} {growth} {fk:10.3f}")
            previous = parse


if __name__ == "__main__":
    main()
