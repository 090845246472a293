"""``replay render``, ``replay frame`` and ``replay snapshot``: a scene to pictures.

replay render SCENE -o renders/NAME.mp4 | -o DIR/ [options]
replay frame SCENE --time T -o frame.png [options]
replay frame SCENE --time 10:20:0.5 -o DIR/ [options]   (or --time 5,10,20: a series)
replay snapshot SCENE --times 5,10,20 --golden DIR [--update] [--tolerance SHARE]
    [--max-region SHARE]
"""

from __future__ import annotations

import argparse
import math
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
from replay.render.overlay import OVERLAYS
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
        help="render the frame at a time (or a series of times) to PNG",
        description="Render only the frame nearest --time (seconds on the log's clock), "
        "animating only the agents present then. Several times (T1,T2,... or "
        "START:END:STEP, END included) write a numbered series into the folder -o DIR/ "
        "(frame_00000.png, ... in the order given) in one process. Every time is checked "
        "against the log's time range before anything is animated or drawn.",
    )
    frame.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    frame.add_argument(
        "--time",
        type=_times,
        required=True,
        metavar="T",
        help="T, T1,T2,..., or START:END:STEP (seconds)",
    )
    frame.add_argument(
        "-o", "--output", type=Path, required=True, metavar="OUT", help="PNG file, or DIR/"
    )
    frame.add_argument("--force", action="store_true", help="replace existing PNGs")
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
    snap.add_argument(
        "--times",
        type=_times,
        required=True,
        metavar="T1,T2,...",
        help="comma-separated seconds, or START:END:STEP",
    )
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
    p.add_argument(
        "--agent",
        type=_ids,
        metavar="ID[,ID...]",
        help="agent for follow/first_person (the first); with --overlay ids, agents to highlight",
    )
    p.add_argument(
        "--overlay",
        type=_names,
        metavar="NAMES",
        help=f"comma-separated overlays to draw, replacing the scene's [overlay] show: "
        f"{', '.join(OVERLAYS)}, or none",
    )
    p.add_argument(
        "--trail",
        dest="trail_s",
        type=finite,
        metavar="S",
        help="trails show the last S seconds (the scene's [overlay] trail_s; default 5)",
    )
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


def _ids(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f"expected agent ids like 12 or 3,17, got {echo(text)}"
        ) from err
    if not ids:
        raise argparse.ArgumentTypeError("expected at least one agent id")
    return ids


def _names(text: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    if names == ("none",):
        return ()
    unknown = [n for n in names if n not in OVERLAYS]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown overlay {', '.join(map(echo, unknown))}; known: {', '.join(OVERLAYS)}"
        )
    return names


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
    "show": "--overlay",
    "agents": "--agent",
    "trail_s": "--trail",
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
        overlay = scene.overlay
        if args.overlay is not None:
            overlay = replace(overlay, show=args.overlay)
        if args.agent is not None:
            overlay = replace(overlay, agents=args.agent)
        if args.trail_s is not None:
            overlay = replace(overlay, trail_s=args.trail_s)
        scene = replace(scene, overlay=overlay)
        return with_overrides(
            scene,
            width_px=args.width,
            height_px=args.height,
            antialias=args.antialias,
            shadows=args.shadows,
            backend=args.backend,
            color=args.color,
            kind=args.camera,
            agent=None if args.agent is None else args.agent[0],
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


#: The most frames one --time series may ask for.
MAX_SERIES = 100_000


def parse_times(text: str) -> list[float]:
    """Seconds from ``T``, ``T1,T2,...`` or ``START:END:STEP`` (END included), or a
    comma-separated mix; a ValueError says which part is wrong."""
    times: list[float] = []
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            continue
        fields = part.split(":")
        try:
            values = [float(v) for v in fields]
        except ValueError as err:
            raise ValueError(
                f"expected seconds, T1,T2,... or START:END:STEP, got {echo(part)}"
            ) from err
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"expected a finite number, got {echo(part)}")
        if len(values) == 1:
            times.append(values[0])
            continue
        if len(values) != 3:
            raise ValueError(f"expected START:END:STEP, got {echo(part)}")
        start, end, step = values
        if not step > 0 or end < start:
            raise ValueError(
                f"expected START <= END and STEP > 0 in START:END:STEP, got {echo(part)}"
            )
        count = math.floor((end - start) / step + 1e-9) + 1
        if len(times) + count > MAX_SERIES:
            raise ValueError(f"{echo(part)} asks for more than {MAX_SERIES:,} frames")
        times.extend(start + k * step for k in range(count))
    if not times:
        raise ValueError(f"expected at least one time, got {echo(text)}")
    return times


def _times(text: str) -> list[float]:
    """:func:`parse_times` as an argparse type: a bad spec is a usage error."""
    try:
        return parse_times(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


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
    from replay.animation.schedule import check_time
    from replay.pipeline import SceneRenderer
    from replay.render.video import PNGWriter, is_folder_output
    from replay.scene import load_tracks

    times = args.time
    folder = len(times) > 1 or is_folder_output(args.output)
    if folder and args.output.suffix.lower() == ".png":
        raise RenderError(
            f"{place(args.output)}: {len(times)} times make a numbered series; expected a "
            "folder (end the name with /) for the PNG frames"
        )
    if not folder and args.output.suffix.lower() != ".png":
        raise RenderError(f"{place(args.output)}: expected a .png file name")
    prepare_output(args.output, force=args.force, folder=folder)
    scene = _scene(args)
    with one_line_warnings():
        tracks = load_tracks(scene)
    # Before the catalog, the animation and the GL context: a wrong time costs a read.
    for t in times:
        check_time(t, start_s=tracks.times[0], end_s=tracks.times[-1], fps=scene.animation.fps)
    with one_line_warnings(), SceneRenderer(scene, tracks=tracks) as r:
        indices = [r.frame_index(t) for t in times]
        if not folder:
            write_png(args.output, r.frame(indices[0]), overwrite=args.force)
            t = r.animation.frame_time(indices[0])
            print(f"wrote {args.output}: frame {indices[0]} (t = {t:.3f} s)")
            return 0
        with PNGWriter(args.output, overwrite=args.force) as writer:
            for index in indices:
                writer.write(r.frame(index))
    first, last = (r.animation.frame_time(i) for i in (indices[0], indices[-1]))
    print(
        f"wrote {args.output}: {len(indices)} frames, frame_00000.png (t = {first:.3f} s) "
        f"to frame_{len(indices) - 1:05d}.png (t = {last:.3f} s)"
    )
    return 0


def _snapshot(args) -> int:
    times = args.times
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
