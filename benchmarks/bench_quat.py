"""replay.motion.quat against scipy's Rotation, side by side on the same 10^6 rotations.

Run: .venv/bin/python benchmarks/bench_quat.py [--n 1000000] [--repeat 5]

Prints ns per rotation (best of --repeat) and the ratio scipy / replay. The scipy side
is what a user writes with Rotation for the same job (x-y-z-w conversion excluded:
inputs are built as Rotation objects up front).
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np
from scipy.spatial.transform import Rotation

from replay.motion import quat


def best_ns(fn, n: int, repeat: int) -> float:
    fn()  # warm up allocator and caches
    return min(timeit.repeat(fn, number=1, repeat=repeat)) * 1e9 / n


def scipy_slerp(r0: Rotation, r1: Rotation, t: np.ndarray) -> Rotation:
    # Pairwise slerp with scipy: Slerp interpolates one key sequence, so the vectorised
    # form over independent pairs is r0 * exp(t * log(r0^-1 r1)).
    return r0 * Rotation.from_rotvec(t[:, None] * (r0.inv() * r1).as_rotvec())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    n, rep = args.n, args.repeat

    rng = np.random.default_rng(0)
    a = quat.normalize(rng.normal(size=(n, 4)))
    b = quat.normalize(rng.normal(size=(n, 4)))
    angles = rng.uniform(-np.pi, np.pi, (n, 3))
    t = rng.random(n)
    groups = a.reshape(-1, 4, 4)
    weights = rng.random((n // 4, 4))
    ra = Rotation.from_quat(a, scalar_first=True)
    rb = Rotation.from_quat(b, scalar_first=True)
    rgroups = Rotation.from_quat(groups, scalar_first=True)

    rows = [
        ("mul", lambda: quat.mul(a, b), lambda: ra * rb, n),
        (
            "from_euler ZXY",
            lambda: quat.from_euler(angles, "ZXY"),
            lambda: Rotation.from_euler("ZXY", angles),
            n,
        ),
        ("slerp", lambda: quat.slerp(a, b, t), lambda: scipy_slerp(ra, rb, t), n),
        (
            "log_blend, groups of 4 (per input)",
            lambda: quat.log_blend(groups, weights),
            lambda: rgroups.mean(weights=weights, axis=1),
            n,
        ),
    ]
    print(f"{n:,} rotations, best of {rep}; ns per rotation")
    print(f"{'operation':38s} {'replay':>9s} {'scipy':>9s} {'scipy/replay':>13s}")
    for name, ours, theirs, count in rows:
        ns_ours = best_ns(ours, count, rep)
        ns_theirs = best_ns(theirs, count, rep)
        print(f"{name:38s} {ns_ours:9.1f} {ns_theirs:9.1f} {ns_theirs / ns_ours:12.1f}x")


if __name__ == "__main__":
    main()
