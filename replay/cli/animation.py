"""``replay export`` and ``replay metrics``: animate a scene (or a bare log) and write one
agent's motion as BVH, or report the motion quality.

    replay export SCENE --agent ID -o agent.bvh [--catalog NAME|PATH]
    replay export SCENE --all -o DIR/ [--catalog NAME|PATH]
    replay metrics SCENE [--json] [--catalog NAME|PATH]
"""

from __future__ import annotations

import contextlib
import json
import sys
import warnings
from pathlib import Path

from replay.animation.catalog import CatalogWarning
from replay.cli import prepare_output
from replay.cli.reading import add_reader_options, reader_arguments
from replay.errors import SceneError, place
from replay.scene import CATALOGS, load_scene, scene_animation
from replay.simlog.validate import LogWarning

SCENE_HELP = "a scene file (.toml) or a bare simulation log (then the defaults are used)"
CATALOG_HELP = f"motion catalog: {', '.join(CATALOGS)} or a catalog .toml path"


def register(subparsers) -> None:
    export = subparsers.add_parser(
        "export",
        help="write agents' animation as world-space BVH",
        description="Animate a scene and write one agent's (or every agent's) whole "
        "animation as a BVH file: metres, Y up, the simulation's (x, y) at BVH "
        "(X, Z) = (x, -y), frame 0 at the log's first tick, the scene's frame rate. The "
        "file covers the whole log: before the agent's first row, after its last and "
        "across gaps in its presence it holds its nearest pose.",
    )
    export.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    who = export.add_mutually_exclusive_group(required=True)
    who.add_argument("--agent", type=int, metavar="ID", help="the agent id in the log")
    who.add_argument("--all", action="store_true", help="every agent, one file each in -o DIR")
    export.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="OUT",
        help="the .bvh file (with --agent) or a folder (with --all)",
    )
    export.add_argument("--catalog", metavar="CATALOG", help=CATALOG_HELP)
    export.add_argument("--force", action="store_true", help="replace existing BVH files")
    add_reader_options(export)
    export.set_defaults(func=_export)

    metrics = subparsers.add_parser(
        "metrics",
        help="report motion quality: path tracking, heading, foot skating",
        description="Animate a scene and report, over all agents: root path-tracking "
        "error, heading error while moving, foot skating against the source motions, "
        "angular-velocity steps at action switches against inside the motions, root "
        "jumps, spins and turning rate, colour flips, disappearances away from an opening, "
        "and ground penetration of the avatar's surface (docs/animation.md defines each).",
    )
    metrics.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    metrics.add_argument("--json", action="store_true", help="print a JSON object instead")
    metrics.add_argument("--catalog", metavar="CATALOG", help=CATALOG_HELP)
    add_reader_options(metrics)
    metrics.add_argument(
        "--agent",
        type=int,
        metavar="ID",
        help="also report how the follow and first-person cameras riding with this agent "
        "move: their largest yaw rate, and the frames a wall hides the agent",
    )
    metrics.set_defaults(func=_metrics)


@contextlib.contextmanager
def one_line_warnings():
    """Print log and catalog warnings raised inside the block as one line each."""
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LogWarning)
            warnings.simplefilter("always", CatalogWarning)
            yield
    finally:
        # Outside the recording: a warning passed on while recording was recorded again,
        # and this loop never ended (a library's warning inside `replay render --dask`).
        for w in caught:
            if issubclass(w.category, LogWarning | CatalogWarning):
                print(f"replay: warning: {w.message}", file=sys.stderr)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def load_scene_args(args):
    """The scene a command names, with its --catalog and reader options applied."""
    format, options = reader_arguments(args)
    return load_scene(args.scene, catalog=args.catalog, log_format=format, log_options=options)


def _animation(args):
    with one_line_warnings():
        return scene_animation(load_scene_args(args))


def _rider_figures(scene, tracks, anim, agent_id) -> dict:
    """The follow and first-person camera figures of one agent (replay.pipeline)."""
    import numpy as np

    from replay.pipeline import scene_building
    from replay.render.occlusion import Occluders
    from replay.render.rider import Rider, rider_figures

    agent = anim.agent_index(agent_id)
    occluders = Occluders.of_building(scene_building(scene, tracks, anim.openings))
    out = {}
    for kind in ("follow", "first_person"):
        rider = Rider(
            anim,
            agent,
            kind=kind,
            yfov=np.radians(scene.camera.yfov_deg),
            distance_m=scene.camera.distance_m,
            height_m=scene.camera.height_m,
            occluders=occluders,
        )
        figures = rider_figures(rider)
        out[f"{kind}_yaw_rate_max_deg_s"] = figures["yaw_rate_max_deg_s"]
        if kind == "follow":
            out["follow_hidden_frames"] = figures["hidden_frames"]
    return out


def _export(args) -> int:
    out = args.output
    if args.all and out.exists() and not out.is_dir():
        raise SceneError(f"{place(out)}: is a file; --all writes one BVH per agent into a folder")
    if not args.all and out.is_dir():
        raise SceneError(f"{place(out)}: is a folder; expected a .bvh file name (or use --all)")
    if args.all and not args.force and out.is_dir() and any(out.glob("agent_*.bvh")):
        raise SceneError(f"{place(out)}: holds agent BVH files; pass --force to replace them")
    if args.all:
        prepare_output(out, force=True, folder=True)  # other files in it are left alone
    else:
        prepare_output(out, force=args.force, inputs=[args.scene])
    from replay.animation.export import export_agent, export_all, presence

    _, _, anim = _animation(args)
    if args.all:
        paths = export_all(anim, args.output, overwrite=args.force)
        print(f"wrote {len(paths)} BVH files to {args.output}")
    else:
        path = export_agent(anim, args.agent, args.output, overwrite=args.force)
        first, last = presence(anim, anim.agent_index(args.agent))
        print(
            f"wrote {path} ({anim.n_frames} frames at {anim.fps:g} fps; the agent is "
            f"present {first:g}-{last:g} s, its nearest pose held outside)"
        )
    return 0


def _metrics(args) -> int:
    from replay.animation.metrics import measure_motion  # scipy: only when measuring
    from replay.render.ground_contact import ground_penetration

    with one_line_warnings():
        scene = load_scene_args(args)
        tracks, _, anim = scene_animation(scene)
    riders = _rider_figures(scene, tracks, anim, args.agent) if args.agent is not None else {}
    report = measure_motion(anim).as_dict()
    ground = ground_penetration(anim)
    report.update(
        ground_penetration_cm=100.0 * ground.depth_m,
        ground_part=ground.part,
        ground_agent=ground.agent,
        ground_time_s=ground.time_s,
        ground_frames_below=ground.frames_below,
        **riders,
    )
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    width = max(len(k) for k in report)
    for key, value in report.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"{key.ljust(width)}  {text}")
    return 0
