"""Motion demo: the founding paper's walk -> jump join (its Fig. 2), done right.

    python -m replay.motion.demo OUTDIR

Reads CMU clips 02_01 (walk) and 16_01 (jump) from ``$REPLAY_MOCAP_DIR`` (default
``../shared/mocap`` next to the repository), joins them with the default cross-fade,
writes ``OUTDIR/walk_jump.bvh`` and prints the seam's continuity figures next to the same
figures inside the source clips (see docs/motion.md).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from replay.errors import ReplayError
from replay.motion import joins, seams
from replay.motion.bvh import read_bvh, write_bvh

WALK, JUMP = "walk_cmu_02_01.bvh", "jump_cmu_16_01.bvh"
OUTPUT = "walk_jump.bvh"


def mocap_dir() -> Path:
    """``$REPLAY_MOCAP_DIR``, else ``../shared/mocap`` relative to the repository root."""
    default = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"
    return Path(os.environ.get("REPLAY_MOCAP_DIR", default))


def run(outdir: Path, *, transition: float = joins.DEFAULT_TRANSITION) -> seams.JoinMetrics:
    folder = mocap_dir()
    missing = [name for name in (WALK, JUMP) if not (folder / name).is_file()]
    if missing:
        where = "folder not found" if not folder.is_dir() else f"no {', '.join(missing)} in it"
        raise ReplayError(
            f"motion capture folder {folder}: {where}; set REPLAY_MOCAP_DIR "
            f"to the folder holding {WALK} and {JUMP}"
        )
    walk, jump = read_bvh(folder / WALK), read_bvh(folder / JUMP)
    joined, (seam,) = joins.join_seams(walk, jump, transition=transition, labels=[WALK, JUMP])
    metrics = seams.measure_join(
        joined, seam.frame, transition_frames=seam.transition_frames, sources=(walk, jump)
    )
    outdir.mkdir(parents=True, exist_ok=True)
    write_bvh(outdir / OUTPUT, joined)
    print(
        f"wrote {outdir / OUTPUT}: {WALK} then {JUMP}, {joined.frames} frames at "
        f"{joined.fps:.6g} fps ({joined.duration:.2f} s); the jump fades in from "
        f"{seam.frame / joined.fps:.3f} s over {seam.transition_frames / joined.fps:.3f} s"
    )
    print(table(metrics))
    return metrics


def table(m: seams.JoinMetrics) -> str:
    """The seam's figures, the same inside the source clips, and the goal."""
    rows = [
        ("root step (units/frame)", m.root_step_seam, m.root_step_inside_max, "<= inside max"),
        (
            "ground speed change (% of walk speed)",
            100 * m.speed_change_ratio,
            100 * m.speed_change_inside_median / max(m.mean_speed_before_seam, 1e-12),
            "<= 5 (inside: median)",
        ),
        (
            "  counting windows straddling fade edges",
            100 * m.speed_change_straddling / max(m.mean_speed_before_seam, 1e-12),
            100 * m.speed_change_inside_max / max(m.mean_speed_before_seam, 1e-12),
            "(inside: max)",
        ),
        ("facing step (deg/frame)", m.facing_step_seam_deg, m.facing_step_inside_max_deg, "< 2"),
        (
            "joint angular-velocity step (rad/s)",
            m.angvel_step_seam,
            m.angvel_step_inside_max,
            "<= inside max",
        ),
    ]
    lines = [f"{'seam continuity':40} {'seam':>9} {'inside':>9}  goal"]
    lines += [f"{name:40} {seam:9.3f} {inside:9.3f}  {goal}" for name, seam, inside, goal in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m replay.motion.demo", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "outdir",
        type=Path,
        nargs="?",
        default=Path("renders"),
        help="folder for walk_jump.bvh (default: renders)",
    )
    args = parser.parse_args(argv)
    try:
        run(args.outdir)
    except ReplayError as err:
        print(f"replay.motion.demo: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
