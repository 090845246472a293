"""``replay log``: inspect simulation logs and convert them to the native format.

replay log info FILE [--json] [--format NAME] [-O KEY=VALUE ...] [--max-speed M/S]
replay log convert FILE -o OUT [--force] [--format NAME] [-O KEY=VALUE ...]

The reader options are those of every command that reads a log (replay.cli.reading).
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from replay.cli import prepare_output
from replay.cli.reading import add_reader_options, reader_arguments
from replay.errors import LogError, place
from replay.simlog import Tracks, read_log, write_native
from replay.simlog.validate import LogWarning


def register(subparsers) -> None:
    """Add the ``log`` command group to the top-level parser."""
    group = subparsers.add_parser(
        "log",
        help="inspect and convert simulation logs",
        description="Inspect and convert simulation logs.",
    )
    sub = group.add_subparsers(dest="log_command", metavar="SUBCOMMAND", required=True)
    info = sub.add_parser(
        "info",
        help="summarise a log: agents, ticks, bounds, actions",
        description="Summarise a log: format, agents, ticks, time step, "
        "duration (first to last tick), bounds, actions, geometry.",
    )
    info.add_argument("file", type=Path, metavar="FILE")
    info.add_argument("--json", action="store_true", help="print a JSON object instead")
    add_reader_options(info)
    info.set_defaults(func=_info)

    convert = sub.add_parser(
        "convert",
        help="write a log in the native replay-log format",
        description="Read any supported log and write it in the "
        "native replay-log format (see docs/log-format.md).",
    )
    convert.add_argument("file", type=Path, metavar="FILE")
    convert.add_argument("-o", "--output", type=Path, required=True, metavar="OUT")
    convert.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    add_reader_options(convert)
    convert.set_defaults(func=_convert)


def _read(args) -> Tracks:
    """Read the log, printing reader warnings as one line each (no Python source lines)."""
    format, options = reader_arguments(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        tracks = read_log(args.file, format=format, **options)
    for w in caught:
        if issubclass(w.category, LogWarning):
            print(f"replay: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return tracks


def summary(tracks: Tracks) -> dict:
    """The facts ``replay log info`` reports, as plain JSON-ready values."""
    rows = tracks.rows
    pos = rows.xy
    bounds = [float(v) for v in (*pos.min(axis=0), *pos.max(axis=0))] if len(pos) else None
    steps = np.diff(tracks.times)
    codes, counts = np.unique(rows.action, return_counts=True)
    actions = {tracks.vocabulary[c]: int(n) for c, n in zip(codes, counts, strict=True) if c >= 0}
    out = {
        "file": Path(tracks.source).name,
        "format": tracks.format,
        "agents": int(tracks.n_agents),
        "ticks": int(tracks.n_ticks),
        # 12 significant digits: drops the float noise of differencing k * dt.
        "tick_seconds": float(f"{np.median(steps):.12g}") if steps.size else None,
        "uneven_steps": bool(steps.size and np.ptp(steps) > 1e-6 * np.median(steps)),
        "duration_seconds": float(tracks.times[-1] - tracks.times[0]) if tracks.n_ticks else 0.0,
        "start_seconds": float(tracks.times[0]) if tracks.n_ticks else 0.0,
        "agent_ticks": int(tracks.n_rows),
        "bounds": bounds,
        "actions": actions,
        "actions_derived": bool(tracks.actions_derived),
        "levels": (
            sorted(int(v) for v in np.unique(rows.level)) if rows.level is not None else None
        ),
        "geometry": _geometry(tracks),
    }
    return out


def _geometry(tracks: Tracks) -> dict | None:
    geo = tracks.geometry
    if geo is None:
        return None
    grid = net = None
    if geo.grid is not None:
        g = geo.grid
        grid = {
            "cell_size": g.cell_size,
            "origin": list(g.origin),
            "shape": list(g.shape),
            "blocked_cells": int(g.blocked.sum()) if g.blocked is not None else 0,
            "exits": len(g.exits),
        }
    if geo.network is not None:
        n = geo.network
        net = {
            "nodes": len(n.node_ids),
            "edges": len(n.edges),
            "levels": sorted(int(v) for v in np.unique(n.levels)),
        }
    return {
        "walkable": geo.walkable is not None,
        "obstacles": len(geo.obstacles),
        "grid": grid,
        "network": net,
    }


def _geometry_text(geo: dict | None) -> str:
    if geo is None:
        return "none"
    parts = []
    if geo["walkable"]:
        parts.append("walkable area")
    if geo["obstacles"]:
        parts.append(f"{geo['obstacles']} obstacle(s)")
    if (g := geo["grid"]) is not None:
        parts.append(
            f"grid {g['shape'][0]} x {g['shape'][1]} cells of {g['cell_size']:g} m "
            f"({g['blocked_cells']} blocked, {g['exits']} exit cells)"
        )
    if (n := geo["network"]) is not None:
        parts.append(f"network of {n['nodes']} nodes, {n['edges']} edges")
    return ", ".join(parts) or "none"


def _text(info: dict) -> str:
    step = f"{info['tick_seconds']:g} s" if info["tick_seconds"] is not None else "-"
    if info["uneven_steps"]:
        step += " (median; steps vary)"
    b = info["bounds"]
    bounds = f"x {b[0]:.2f} .. {b[2]:.2f} m, y {b[1]:.2f} .. {b[3]:.2f} m" if b else "-"
    lines = [
        f"file:       {info['file']}",
        f"format:     {info['format']}",
        f"agents:     {info['agents']}",
        f"ticks:      {info['ticks']} ({info['agent_ticks']} agent-ticks)",
        f"time step:  {step}",
        f"duration:   {info['duration_seconds']:g} s (from t = {info['start_seconds']:g} s)",
        f"bounds:     {bounds}",
    ]
    if info["levels"] is not None:
        lines.append(f"levels:     {', '.join(map(str, info['levels']))}")
    lines.append(f"geometry:   {_geometry_text(info['geometry'])}")
    derived = " (derived from speed; the log has none)" if info["actions_derived"] else ""
    lines.append(f"actions{derived}:")
    total = max(sum(info["actions"].values()), 1)
    width = max((len(w) for w in info["actions"]), default=0)
    for word, count in sorted(info["actions"].items(), key=lambda kv: -kv[1]):
        lines.append(f"  {word:<{width}}  {count:>9}  {100 * count / total:5.1f} %")
    return "\n".join(lines)


def _info(args) -> int:
    info = summary(_read(args))
    _print(json.dumps(info, indent=2) if args.json else _text(info))
    return 0


def _print(text: str) -> None:
    """Print, quietly stopping if the reader of a pipe (``| head``) has gone."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        # Python's documented recipe: point stdout at devnull so the exit flush is silent.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def _convert(args) -> int:
    out = Path(args.output)
    prepare_output(out, force=args.force, inputs=[args.file])
    tracks = _read(args)
    try:
        write_native(out, tracks, overwrite=args.force)
    except OSError as err:
        raise LogError(f"{place(out)}: cannot write: {err.strerror or err}") from err
    print(f"wrote {out} ({tracks.n_agents} agents, {tracks.n_ticks} ticks, native format)")
    return 0
