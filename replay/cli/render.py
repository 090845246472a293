"""``replay render``, ``replay frame`` and ``replay snapshot``: a scene to pictures.

replay render SCENE -o renders/NAME.mp4 | -o DIR/ [options]
replay frame SCENE --time T -o frame.png [options]
replay snapshot SCENE --times 5,10,20 --golden DIR [--update] [--tolerance SHARE]
    [--max-region SHARE]
"""

from __future__ import annotations

import argparse
import os
import sys
import time as clock
from pathlib import Path

from replay import files, limits
from replay.cli import finite, prepare_output
from replay.cli.animation import CATALOG_HELP, SCENE_HELP, load_scene_args, one_line_warnings
from replay.cli.reading import add_reader_options
from replay.errors import OptionError, RenderError, SceneError, echo, place
from replay.render.camera import CAMERA_KINDS
from replay.render.snapshot import (
    MAX_REGION,
    PIXEL_THRESHOLD,
    TOLERANCE,
    check,
    golden_name,
    write_png,
)
from replay.scene import COLORS, scene_limits


def register(subparsers) -> None:
    render = subparsers.add_parser(
        "render",
        help="render a scene to an MP4 video or a folder of PNG frames",
        description="Render a scene (or a bare log) to MP4 (a .mp4 path) or numbered PNG "
        "frames (a folder path ending in /). The file appears under its name only once "
        "complete; Ctrl-C leaves none.",
    )
    render.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    render.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="renders/NAME.mp4, or DIR/ for PNG frames",
    )
    render.add_argument("--start", type=finite, metavar="S", help="first second to render")
    render.add_argument("--end", type=finite, metavar="S", help="last second to render")
    render.add_argument(
        "--force",
        action="store_true",
        help="replace an existing OUT (a video, or a folder's frames)",
    )
    render.add_argument(
        "--jobs",
        type=_positive,
        metavar="N",
        help="worker processes, each rendering ranges of frames (default: this machine's "
        f"cores, {_cores()}); with --dask local, the cluster's workers",
    )
    render.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="render on a Dask cluster: the scheduler's address (tcp://HOST:8786), or "
        "'local' for one on this machine (docs/cluster.md)",
    )
    render.add_argument(
        "--dask-inputs",
        choices=("ship", "paths"),
        default="ship",
        help="how Dask workers get the log, catalog and building: sent from here (ship, "
        "the default) or read from the same paths (paths: a shared file system)",
    )
    _view_options(render)
    render.set_defaults(func=_render)

    frame = subparsers.add_parser(
        "frame",
        help="render the single frame at a time to PNG",
        description="Render only the frame nearest --time (seconds on the log's clock).",
    )
    frame.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    frame.add_argument("--time", type=finite, required=True, metavar="T")
    frame.add_argument("-o", "--output", type=Path, required=True, metavar="PNG")
    frame.add_argument("--force", action="store_true", help="replace an existing PNG")
    _view_options(frame)
    frame.set_defaults(func=_frame)

    snap = subparsers.add_parser(
        "snapshot",
        help="compare frames with golden images (image regression tests)",
        description="Render the frames at --times and compare each with the golden image "
        "in --golden (one verdict line per frame, a diff image per mismatch, exit 1 on any "
        "mismatch). --update (re)writes the golden images.",
    )
    snap.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    snap.add_argument("--times", required=True, metavar="T1,T2,...", help="comma-separated seconds")
    snap.add_argument("--golden", type=Path, required=True, metavar="DIR")
    snap.add_argument("--update", action="store_true", help="write the golden images")
    snap.add_argument(
        "--tolerance",
        type=finite,
        default=TOLERANCE,
        metavar="SHARE",
        help=f"share of pixels allowed to differ (default {TOLERANCE})",
    )
    snap.add_argument(
        "--pixel-threshold",
        type=int,
        default=PIXEL_THRESHOLD,
        metavar="N",
        help=f"channel difference (0-255) above which a pixel differs (default {PIXEL_THRESHOLD})",
    )
    snap.add_argument(
        "--max-region",
        type=finite,
        default=MAX_REGION,
        metavar="SHARE",
        help="largest connected region of differing pixels allowed, as a share of the "
        f"image's pixels (default {MAX_REGION}: 23 pixels at 640x360)",
    )
    _view_options(snap)
    snap.set_defaults(func=_snapshot)


def _view_options(p) -> None:
    p.add_argument("--width", type=int, help="image width in pixels (even)")
    p.add_argument("--height", type=int, help="image height in pixels (even)")
    p.add_argument("--fps", type=finite, help="output frame rate (the animation's)")
    p.add_argument("--camera", choices=CAMERA_KINDS, help="camera kind")
    p.add_argument("--agent", type=int, metavar="ID", help="agent for follow/first_person")
    p.add_argument("--color", choices=COLORS, help="colour agents by id, action or speed")
    p.add_argument("--antialias", type=int, metavar="K", help="supersampling factor")
    p.add_argument(
        "--shadows",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="directional shadows cast by the sun (slow without a GPU; default: the scene's)",
    )
    p.add_argument("--backend", choices=("osmesa", "egl"), help="headless GL backend")
    p.add_argument("--catalog", metavar="CATALOG", help=CATALOG_HELP)
    add_reader_options(p)


# Command-line spelling of the settings the view options fill, for messages.
_FLAGS = {
    "width_px": "--width",
    "height_px": "--height",
    "fps": "--fps",
    "kind": "--camera",
    "agent": "--agent",
    "color": "--color",
    "antialias": "--antialias",
    "backend": "--backend",
    "start_s": "--start",
    "end_s": "--end",
}


def _scene(args):
    scene = load_scene_args(args)
    with scene_limits(scene):
        return _overridden(scene, args)


def _overridden(scene, args):
    from dataclasses import replace

    from replay.pipeline import with_overrides

    try:
        if args.fps is not None:
            limits.check("fps", args.fps, where="--fps")
            scene = replace(scene, animation=replace(scene.animation, fps=args.fps))
        return with_overrides(
            scene,
            width_px=args.width,
            height_px=args.height,
            antialias=args.antialias,
            shadows=args.shadows,
            backend=args.backend,
            color=args.color,
            kind=args.camera,
            agent=args.agent,
            start_s=getattr(args, "start", None),
            end_s=getattr(args, "end", None),
        )
    except OptionError as err:  # the options' own checks: name the command-line spelling
        flag = _FLAGS.get(err.key)
        where = flag if flag else f"{place(args.scene)}: {err.record}.{err.key}"
        raise SceneError(f"{where}: {err.detail}") from err


def _renderer(args):
    from replay.pipeline import SceneRenderer

    with one_line_warnings():
        return SceneRenderer(_scene(args))


def _render(args) -> int:
    from tqdm import tqdm

    from replay.parallel import plan_render, render
    from replay.render.video import is_folder_output

    text = str(args.output)
    folder = is_folder_output(text)
    if not folder and Path(text).suffix.lower() != ".mp4":
        got = repr(Path(text).suffix) if Path(text).suffix else "(no suffix)"
        raise RenderError(
            f"{place(text)}: unknown output type {got}; expected a .mp4 file, or a folder "
            "for PNG frames (end the name with /)"
        )
    prepare_output(args.output, force=args.force, folder=folder)
    with one_line_warnings():
        plan, tracks, catalog = plan_render(_scene(args), "png" if folder else "mp4")
        start = clock.perf_counter()
        with tqdm(
            total=len(plan.frames),
            unit="frame",
            file=sys.stderr,
            desc="rendering",
            # In a log file (no terminal) a line every 30 s, not every frame.
            mininterval=0.5 if sys.stderr.isatty() else 30.0,
        ) as bar:
            if args.dask:
                from replay.cluster import render_on_dask, shipped_inputs

                ship = args.dask_inputs == "ship"
                inputs = shipped_inputs(plan, tracks, catalog) if ship else None
                n = render_on_dask(
                    plan,
                    args.output,
                    address=args.dask,
                    inputs=inputs,
                    workers=args.jobs,
                    progress=bar,
                    overwrite=args.force,
                )
                where = f"on Dask ({args.dask})"
            else:
                jobs = min(args.jobs or _cores(), len(plan.ranges))
                n = render(
                    plan,
                    args.output,
                    jobs=jobs,
                    progress=bar,
                    tracks=tracks,
                    overwrite=args.force,
                )
                where = f"on {jobs} process{'es' if jobs > 1 else ''}"
        seconds = clock.perf_counter() - start
    o = plan.scene.render
    print(
        f"wrote {args.output}: {n} frames at {plan.fps:g} fps, {o.width_px}x{o.height_px}, "
        f"in {seconds:.1f} s ({n / max(seconds, 1e-9):.1f} frames/s) {where}"
    )
    return 0


def _cores() -> int:
    return len(os.sched_getaffinity(0))


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _frame(args) -> int:
    if args.output.suffix.lower() != ".png":
        raise RenderError(f"{place(args.output)}: expected a .png file name")
    prepare_output(args.output, force=args.force)
    with _renderer(args) as r:
        index = r.frame_index(args.time)
        write_png(args.output, r.frame(index), overwrite=args.force)
        t = r.animation.times[index]
    print(f"wrote {args.output}: frame {index} (t = {t:.3f} s)")
    return 0


def _snapshot(args) -> int:
    try:
        times = [float(t) for t in args.times.split(",") if t.strip()]
    except ValueError as err:
        raise SceneError(
            f"--times: expected comma-separated seconds, got {echo(args.times)}"
        ) from err
    if not times:
        raise SceneError("--times: expected at least one time")
    if not 0 <= args.tolerance <= 1:
        raise SceneError(f"--tolerance: expected a share of pixels in 0..1, got {args.tolerance}")
    if not 0 <= args.pixel_threshold <= 255:
        raise SceneError(f"--pixel-threshold: expected 0..255, got {args.pixel_threshold}")
    if not 0 <= args.max_region <= 1:
        raise SceneError(f"--max-region: expected a share of pixels in 0..1, got {args.max_region}")
    if args.golden.exists() and not args.golden.is_dir():
        raise SceneError(f"--golden {place(args.golden)}: is a file; expected a folder")
    if args.update:
        prepare_output(args.golden, force=True, folder=True)
    with _renderer(args) as r:
        # Every frame first, then the files: an interrupt while rendering writes none.
        images = [r.frame(r.frame_index(t)) for t in times]
    if args.update:
        files.make_folder(args.golden)
    failed = 0
    for t, image in zip(times, images, strict=True):
        golden = args.golden / golden_name(t)
        if args.update:  # a compare writes only diffs: a read-only folder still compares
            prepare_output(golden, force=True)
        verdict = check(
            image,
            golden,
            update=args.update,
            pixel_threshold=args.pixel_threshold,
            tolerance=args.tolerance,
            max_region=args.max_region,
        )
        print(verdict.message)
        failed += not verdict.ok
    if failed:
        print(f"{failed} of {len(times)} frames differ", file=sys.stderr)
    return 1 if failed else 0
