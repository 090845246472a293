"""``replay bvh``: inspect, join, blend and resample BVH motion clips.

    replay bvh info FILE [--json] [--metres-per-unit M]
    replay bvh join A.bvh B.bvh [C.bvh ...] -o OUT.bvh [--transition S] [--fps N] [--force]
    replay bvh blend A.bvh B.bvh [...] --weights 0.5,0.3,0.2 -o OUT.bvh [--force]
    replay bvh resample IN.bvh --fps 30 -o OUT.bvh [--drop-tpose] [--force]

CMU's artificial T-pose frame 0 never reaches a seam or a blend: join and blend drop it;
resample keeps it as frame 0 (unless ``--drop-tpose``) and resamples the real frames.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from replay.cli import prepare_output
from replay.errors import MotionError, ReplayError, echo, place
from replay.motion import joins, kinematics
from replay.motion.bvh import has_tpose_frame, read_bvh, write_bvh
from replay.motion.clips import map_joints, resample, retarget
from replay.motion.seams import JoinMetrics, measure_join
from replay.motion.skeleton import Clip

_TPOSE_NOTE = (
    "A CMU artificial T-pose frame 0 (whole-degree pose added by the converter) "
    "is dropped from every input, so it never reaches a seam or a blend."
)


def register(subparsers) -> None:
    """Add the ``bvh`` command group to the top-level parser."""
    group = subparsers.add_parser(
        "bvh",
        help="inspect, join, blend and resample BVH clips",
        description="Inspect, join, blend and resample BVH clips.",
    )
    sub = group.add_subparsers(dest="bvh_command", metavar="SUBCOMMAND", required=True)

    info = sub.add_parser(
        "info",
        help="joints, channels, frames, fps, duration, height",
        description="Summarise a BVH clip. Height is the rest pose's "
        "vertical extent (joint centres and End Sites, so a little below "
        "stature), in metres when the units can be told: see "
        "docs/kinematics.md.",
    )
    info.add_argument("file", type=Path, metavar="FILE")
    info.add_argument("--json", action="store_true", help="print a JSON object instead")
    info.add_argument(
        "--metres-per-unit",
        type=_positive_float,
        metavar="M",
        help="file units in metres, instead of guessing them from the height",
    )
    info.set_defaults(func=_info)

    join = sub.add_parser(
        "join",
        help="play clips one after another with cross-fades",
        description="Join clips: each next clip carries on from the last "
        "root position and heading, with a smooth cross-fade. " + _TPOSE_NOTE,
    )
    join.add_argument(
        "files",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="two or more clips; a clip of another skeleton whose joints differ only in "
        "leaves (another release of the same database) is mapped onto the first's by "
        "joint name",
    )
    _output(join)
    join.add_argument(
        "--transition",
        type=_seconds,
        default=joins.DEFAULT_TRANSITION,
        metavar="S",
        help="cross-fade seconds, 0 for a hard cut "
        f"(default {joins.DEFAULT_TRANSITION:g}); shortened where a clip "
        "is too short for it",
    )
    join.add_argument(
        "--fps",
        type=_positive_float,
        metavar="N",
        help="resample the result (default: the first clip's fps)",
    )
    join.set_defaults(func=_join)

    blend = sub.add_parser(
        "blend",
        help="weighted blend of time-aligned clips",
        description="Blend clips with constant weights (log-quaternion blend per joint "
        "and frame). Clips are resampled to the first clip's fps and cut to the shortest; "
        "a clip whose skeleton differs only in leaf joints is mapped onto the first's by "
        "joint name. " + _TPOSE_NOTE,
    )
    blend.add_argument("files", type=Path, nargs="+", metavar="FILE")
    blend.add_argument(
        "--weights",
        type=_weights,
        required=True,
        metavar="W1,W2,...",
        help="one weight >= 0 per clip, comma separated; normalised",
    )
    _output(blend)
    blend.set_defaults(func=_blend)

    resample = sub.add_parser(
        "resample",
        help="change a clip's frame rate",
        description="Resample a clip (slerp for rotations, linear "
        "for positions). A CMU T-pose frame 0 is kept as frame 0 and "
        "only the real frames are resampled.",
    )
    resample.add_argument("file", type=Path, metavar="FILE")
    resample.add_argument("--fps", type=_positive_float, required=True, metavar="N")
    _output(resample)
    resample.add_argument(
        "--drop-tpose", action="store_true", help="leave a CMU T-pose frame 0 out of the result"
    )
    resample.set_defaults(func=_resample)


def _output(parser) -> None:
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="OUT",
        help="BVH file to write (atomically: a temporary name, then renamed)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT if it exists")


# ------------------------------------------------------------------ argument types
def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {echo(text)}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {echo(text)}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {echo(text)}") from None
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {echo(text)}")
    return value


def _weights(text: str) -> list[float]:
    try:
        weights = [float(w) for w in text.split(",")]
    except ValueError:
        weights = [np.nan]
    if not np.isfinite(weights).all():
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers such as 0.5,0.5, got {echo(text)}"
        )
    return weights


# ----------------------------------------------------------------------- commands
def summary(path: Path, clip: Clip, *, metres_per_unit: float | None = None) -> dict:
    """The facts ``replay bvh info`` reports, as JSON-ready values."""
    skel = clip.skeleton
    height = kinematics.rest_height(skel)
    if metres_per_unit is None:
        found = kinematics.detect_units(height)
        units, scale = found if found else (None, None)
    else:
        units, scale = "given", metres_per_unit
    return {
        "file": str(path),
        "joints": len(skel),
        "joint_names": list(skel.names),
        "end_sites": len(skel.end_sites),
        "channels": sum(len(c) for c in skel.channels),
        "frames": clip.frames,
        "fps": clip.fps,
        "duration_seconds": clip.duration,
        "height_units": height,
        "units": units,
        "metres_per_unit": scale,
        "height_m": None if scale is None else height * scale,
        "has_tpose_frame": has_tpose_frame(clip),
    }


def _info(args) -> int:
    facts = summary(args.file, read_bvh(args.file), metres_per_unit=args.metres_per_unit)
    if args.json:
        print(json.dumps(facts, indent=2))
        return 0
    print(
        f"{place(args.file)}: {facts['joints']} joints, {facts['end_sites']} End Sites, "
        f"{facts['channels']} channels"
    )
    print(
        f"frames: {facts['frames']} at {facts['fps']:.6g} fps ({facts['duration_seconds']:.3f} s)"
    )
    if facts["height_m"] is None:
        print(
            f"height: {facts['height_units']:.4g} file units (units unknown: no common "
            f"unit makes this a 1.0-2.3 m person; give --metres-per-unit)"
        )
    else:
        print(
            f"height: {facts['height_m']:.2f} m ({facts['height_units']:.4g} units of "
            f"{facts['metres_per_unit']:.6g} m, {facts['units']})"
        )
    print(
        "T-pose frame 0: "
        + (
            "yes (CMU artificial pose; join and blend drop it)"
            if facts["has_tpose_frame"]
            else "no"
        )
    )
    return 0


def _join(args) -> int:
    if len(args.files) < 2:
        raise ReplayError(f"join needs at least two clips, got {len(args.files)}")
    _check_output(args)
    labels = [place(p) for p in args.files]
    clips, mapped = _onto_first([read_bvh(p) for p in args.files], labels)
    joined, seams = joins.join_seams(*clips, transition=args.transition, labels=labels)
    lines = []
    pairs = itertools.pairwise(clips)
    for label, seam, pair in zip(labels[1:], seams, pairs, strict=True):
        where = f"  {label} from {seam.frame / joined.fps:.3f} s: "
        try:
            m = measure_join(
                joined, seam.frame, transition_frames=seam.transition_frames, sources=pair
            )
        except MotionError as err:  # too few frames around the seam to measure: still join
            lines.append(where + f"seam figures not measured ({err})")
            continue
        lines.append(where + describe_metrics(m, fps=joined.fps))
    if args.fps is not None:
        joined = resample(joined, args.fps, source=place(args.output))
    write_bvh(args.output, joined, overwrite=args.force)
    print("\n".join(mapped + [_wrote_line(args.output, joined)] + lines))
    return 0


def describe_metrics(m: JoinMetrics, *, fps: float) -> str:
    """One line of seam figures next to the same figures inside the source clips."""
    return (
        f"fade {m.transition_frames / fps:.3f} s; root step {m.root_step_seam:.3g} "
        f"(inside max {m.root_step_inside_max:.3g}); speed change "
        f"{100 * m.speed_change_ratio:.1f} % of the speed before; facing step "
        f"{m.facing_step_seam_deg:.2f} deg; joint angular-velocity step "
        f"{m.angvel_step_seam:.3g} rad/s ({m.angvel_step_seam_joint}; inside max "
        f"{m.angvel_step_inside_max:.3g})"
    )


def _blend(args) -> int:
    _check_output(args)
    if len(args.weights) != len(args.files):
        raise ReplayError(
            f"--weights gives {len(args.weights)} numbers for "
            f"{len(args.files)} clips; give one per clip"
        )
    labels = [place(p) for p in args.files]
    clips, mapped = _onto_first([read_bvh(p) for p in args.files], labels)
    out = joins.blend(clips, args.weights, labels=labels)
    write_bvh(args.output, out, overwrite=args.force)
    print("\n".join(mapped + [_wrote_line(args.output, out)]))
    return 0


def _onto_first(clips: list[Clip], labels: list[str]) -> tuple[list[Clip], list[str]]:
    """Clips after the first mapped by joint name onto the first one's skeleton where
    their skeletons differ (other releases of a motion database name a few leaf joints
    otherwise), and one line saying what was mapped for each."""
    first = clips[0].skeleton
    out, lines = [clips[0]], []
    for clip, label in zip(clips[1:], labels[1:], strict=True):
        if first.same_topology(clip.skeleton):
            out.append(clip)
            continue
        if has_tpose_frame(clip):  # judged on the clip's own channels, before mapping
            clip = clip[1:]
        try:
            joint_map = map_joints(clip.skeleton, first)
        except MotionError as err:
            raise MotionError(
                f"{label} has a different skeleton from {labels[0]} and cannot be mapped "
                f"by joint name: {err}"
            ) from err
        out.append(retarget(clip, first, joint_map=joint_map))
        lines.append(
            f"mapped {label} onto {labels[0]}'s skeleton by joint name: {joint_map.describe()}"
        )
    return out, lines


def _resample(args) -> int:
    _check_output(args)
    clip = read_bvh(args.file)
    if has_tpose_frame(clip):
        out = resample(clip[1:], args.fps, source=place(args.file))
        if not args.drop_tpose:  # keep the file CMU-shaped for tools that skip frame 0
            out = Clip(
                out.skeleton,
                np.concatenate([clip.rotations[:1], out.rotations]),
                np.concatenate([clip.positions[:1], out.positions]),
                out.fps,
            )
    else:
        out = resample(clip, args.fps, source=place(args.file))
    write_bvh(args.output, out, overwrite=args.force)
    _wrote(args.output, out)
    return 0


def _check_output(args) -> None:
    inputs = getattr(args, "files", None) or [args.file]
    prepare_output(args.output, force=args.force, inputs=inputs)


def _wrote(path: Path, clip: Clip) -> None:
    print(_wrote_line(path, clip))


def _wrote_line(path: Path, clip: Clip) -> str:
    return (
        f"wrote {path}: {clip.frames} frames at {clip.fps:.6g} fps "
        f"({clip.duration:.3f} s), {len(clip.skeleton)} joints"
    )
