"""Building a mesh from log geometry: time and memory against the input's vertex count.

The ``vertices`` limit (default 100,000; docs/reliability.md) bounds the geometry
``building_from_geometry`` is asked to build: a walkable polygon of 10^6 vertices took
over 100 s and more than 3 GiB before it was refused. Each size runs in its own child
process, so its peak resident memory (``ru_maxrss``) is its own: a ring-shaped room
outline of N vertices, buffered into walls, floor and triangulated prisms.

Run:  .venv/bin/python benchmarks/bench_building_size.py [--sizes 50000,100000,200000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, resource, sys, time
import numpy as np, shapely
from replay import limits
from replay.render.building import building_from_geometry
from replay.simlog.tracks import Geometry
n = int(sys.argv[1])
k = np.arange(n)
r = 100 + 0.5 * np.sin(k * 0.37)  # a wobbly 200 m circle: no two edges collinear
outline = shapely.Polygon(np.c_[r * np.cos(2 * np.pi * k / n), r * np.sin(2 * np.pi * k / n)])
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
with limits.using(vertices=n + 1):
    mesh = building_from_geometry(Geometry(walkable=outline))
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": seconds, "peak_mib": peak / 1024, "before_mib": before / 1024,
                  "mesh_vertices": len(mesh.vertices)}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="50000,100000,200000")
    args = parser.parse_args()
    print(f"{'vertices':>9} {'build s':>8} {'peak MiB':>9} {'(before)':>9} {'mesh vertices':>14}")
    for n in (int(s) for s in args.sizes.split(",")):
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(n)],
            capture_output=True,
            text=True,
            check=True,
            env=dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1"),
        )
        r = json.loads(out.stdout)
        print(
            f"{n:>9,} {r['seconds']:8.1f} {r['peak_mib']:9.0f} {r['before_mib']:9.0f} "
            f"{r['mesh_vertices']:>14,}"
        )


if __name__ == "__main__":
    main()
