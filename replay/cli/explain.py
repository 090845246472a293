"""``replay explain``: why an agent looks as it does at a time.

replay explain SCENE --agent ID --time T [--json]
replay explain SCENE --agent ID --time T -o timeline.png [--force]
"""

from __future__ import annotations

import json
from pathlib import Path

from replay.cli.animation import CATALOG_HELP, SCENE_HELP, load_scene_args, one_line_warnings
from replay.cli.reading import add_reader_options
from replay.errors import RenderError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "explain",
        help="what the log says and what the animator made of it, for one agent",
        description="For one agent at one time: what the log says (position, action and "
        "why, speed over the window, neighbours within 1 m, distance to the nearest exit) "
        "and what the animator made of it (state and why, clip blend weights and frames, "
        "gait phase, heading, path error, foot contacts and locks, the lowest joint "
        "against the floor). With -o, a PNG plot of speed, action, state, path error and "
        "neighbours over the agent's life, the time marked.",
    )
    p.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    p.add_argument("--agent", type=int, required=True, metavar="ID", help="the agent id")
    p.add_argument("--time", type=float, required=True, metavar="T", help="seconds")
    p.add_argument("--json", action="store_true", help="print a JSON object instead")
    p.add_argument("-o", "--output", type=Path, metavar="PNG", help="write the timeline plot")
    p.add_argument("--force", action="store_true", help="replace an existing PNG")
    p.add_argument("--catalog", metavar="CATALOG", help=CATALOG_HELP)
    add_reader_options(p)
    p.set_defaults(func=_explain)


def _explain(args) -> int:
    from replay.explain import agent_timeline, as_text, explain, plot_timeline
    from replay.scene import scene_animation

    if args.output is not None:
        if args.output.suffix.lower() != ".png":
            raise RenderError(f"{args.output}: expected a .png file name")
        if args.output.exists() and not args.force:
            raise RenderError(f"{args.output}: exists; pass --force to replace it")
        if not args.output.parent.is_dir():
            raise RenderError(f"{args.output}: output folder {args.output.parent} does not exist")
    scene = load_scene_args(args)
    with one_line_warnings():
        _, _, anim = scene_animation(scene)
    anim.frame_index(args.time)  # the time and the agent first: one-line errors
    anim.agent_index(args.agent)
    report = explain(anim, args.agent, args.time, thresholds=scene.thresholds)
    if args.output is not None:
        timeline = agent_timeline(anim, args.agent, thresholds=scene.thresholds)
        plot_timeline(timeline, report["time_s"], args.output)
        report["timeline_png"] = str(args.output)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(as_text(report))
        if args.output is not None:
            print(f"\nwrote {args.output}")
    return 0
