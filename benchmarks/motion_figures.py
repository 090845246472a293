"""Motion figures of the animator on the shipped examples, the demo and two JuPedSim runs.

Runs on any checkout of replay, so two animators can be compared with one definition of
every figure: root RMS, heading error while walking (over 0.5 m/s), foot skating against
the source motions, seam steps, root jumps, spins and the largest turning rate (the
definitions of replay.animation.metrics in this tree, applied to whatever the checkout's
animator produces).

Run (repository root):
    REPLAY_MOCAP_DIR=../shared/mocap .venv/bin/python benchmarks/motion_figures.py
    # an older animator, e.g. the one before windows:
    git worktree add /tmp/old e1f4f3e
    REPLAY_MOCAP_DIR=../shared/mocap .venv/bin/python benchmarks/motion_figures.py --tree /tmp/old
"""

from __future__ import annotations

import argparse
import ast
import sys
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]


def _definitions():
    """This tree's spin and heading-error definitions, usable on any animator's arrays."""
    source = (HERE / "replay" / "animation" / "metrics.py").read_text()
    tree = ast.parse(source)
    wanted = {"_path_turn"}
    body = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name in wanted]
    constants = [
        n
        for n in tree.body
        if isinstance(n, ast.Assign)
        and getattr(n.targets[0], "id", "").isupper()
        and isinstance(n.value, ast.Constant)
    ]
    namespace = {"np": np}
    exec(compile(ast.Module(constants + body, []), "metrics", "exec"), namespace)
    return namespace["_path_turn"], namespace["HEADING_MIN_SPEED"]


def facing(heading, speed, valid, plane, fps, path_turn):
    """(spinning agents, largest turning rate deg/s) over whole-log arrays (F, A)."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    k = round(1.5 * fps)
    centre, size, n = k // 2, k + 1, heading.shape[0]
    both = valid[1:] & valid[:-1]
    rate = np.degrees(np.abs(np.diff(heading, axis=0))) * fps
    ok = minimum_filter1d(valid.astype(np.int8), size, axis=0, origin=-centre) > 0
    slow = maximum_filter1d(speed, size, axis=0, origin=-centre) < 0.5
    turn = maximum_filter1d(heading, size, axis=0, origin=-centre) - minimum_filter1d(
        heading, size, axis=0, origin=-centre
    )
    inside = np.arange(n)[:, None] + k < n
    spin = inside & ok & slow & (np.degrees(turn) > 90) & (path_turn(plane, valid, centre, k) < 90)
    return int(spin.any(axis=0).sum()), float(rate[both].max(initial=0.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", type=Path, default=HERE, help="the checkout to measure")
    parser.add_argument("--catalogs", default="default,cmu")
    args = parser.parse_args()
    sys.path.insert(0, str(args.tree))
    sys.path.insert(0, str(HERE / "tests"))
    warnings.simplefilter("ignore")
    from jupedsim_runs import run_scenario

    from replay.animation import metrics
    from replay.animation.catalog import load_catalog
    from replay.animation.schedule import AnimationOptions, animate
    from replay.simlog import read_log

    measure = getattr(metrics, "measure_motion", None) or metrics.measure  # older name
    path_turn, heading_min_speed = _definitions()
    metrics.HEADING_MIN_SPEED = heading_min_speed  # this tree's "while walking"
    runs = Path("/tmp/replay-motion-figures")
    runs.mkdir(exist_ok=True)
    logs = {f"jupedsim {n}": read_log(run_scenario(n, runs).path) for n in ("room", "bottleneck")}
    for name in ("grid", "network", "continuous"):
        logs[name] = read_log(HERE / "scenes" / "examples" / f"{name}.rlog")
    logs["demo"] = read_log(HERE / "scenes" / "demo.rlog")
    print(f"animator: {args.tree}")
    print("catalog/log                 rms_m  head_p95  skate (src)     spins turn_deg_s")
    for catalog_name in args.catalogs.split(","):
        file = "catalog.toml" if catalog_name == "default" else "cmu_catalog.toml"
        catalog = load_catalog(HERE / "assets" / file)
        for name, tracks in logs.items():
            options = AnimationOptions(fps=30, seed=1) if name == "demo" else AnimationOptions()
            anim = animate(tracks, catalog, options)
            m = measure(anim).as_dict()
            if hasattr(anim, "window"):
                w = anim.window(foot_lock=False)
                arrays = (w.heading, w.speed, w.valid, w.sim_plane, anim.fps)
            else:
                arrays = (anim.heading, anim.speed, anim.valid, anim.sim_plane, anim.options.fps)
            spins, turn = facing(*arrays, path_turn)
            print(
                f"{catalog_name + '/' + name:26s} {m['root_rms_m']:6.3f} "
                f"{m['heading_p95_deg']:8.1f}  {m['foot_skating']:.3f} "
                f"({m['source_foot_skating']:.3f})  {spins:5d} {turn:9.0f}"
            )


if __name__ == "__main__":
    main()
