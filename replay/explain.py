"""Why an agent looks as it does at a time: what the log says, what the animator made
of it (``replay explain``, and the viewer's panel).

:func:`explain` reports, for one agent and time: from the **log** its position, action
(and, when derived from speed, the rule that chose it), its speed over the thresholds'
window, the neighbours within ``NEIGHBOUR_M`` and the distance to the nearest exit (the
animation's openings: those the walls are opened at and agents walk out by,
:mod:`replay.simlog.exits`);
from the **animator** the state and why (its time span; for locomotion the blend of idle
and gait by speed), the weighted clip samples by clip and frame, the gait phase, the
heading and its target, the path error (root against the log), the foot contacts and
locks, and the lowest joint against the floor. :func:`agent_timeline` gives the same
facts over the agent's whole life for :func:`plot_timeline` (matplotlib).

Only the agent's own rows and the rows at its ticks are read: work follows one agent,
not the log. Units: seconds, metres, m/s, degrees in the report (radians in the code).
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

import numpy as np

from replay.animation.poses import layers
from replay.animation.schedule import LOCOMOTION, Animation
from replay.errors import SceneError
from replay.motion.curves import smoothstep
from replay.simlog.actions import SpeedThresholds, window_speed
from replay.simlog.tracks import Rows, Tracks

NEIGHBOUR_M = 1.0


def _agent_rows(tracks: Tracks, a: int) -> np.ndarray:
    """Row indices (into ``tracks.rows``) of agent index ``a``, in time."""
    return tracks.by_agent[tracks.agent_starts[a] : tracks.agent_starts[a + 1]]


def _own_speed(tracks: Tracks, rows: np.ndarray, window_s: float) -> np.ndarray:
    """Window speed (m/s) of one agent's ``rows``, exactly as the whole log gives it
    (the measure only ever looks at the agent's own rows)."""
    r = tracks.rows
    own = Rows(r.tick[rows], np.zeros(rows.shape[0], np.int32), r.xy[rows], r.action[rows])
    alone = Tracks(tracks.agent_ids[:1], tracks.times, own)
    return window_speed(alone, window_s=window_s)


def _neighbours(tracks: Tracks, a: int, rows: np.ndarray, radius: float):
    """For each of ``rows`` (one agent's): the count of other agents within ``radius``,
    and the (ids, distances) of those at each row, as flat arrays with offsets."""
    r = tracks.rows
    starts = tracks.tick_starts
    ticks = r.tick[rows]
    lo, hi = starts[ticks], starts[ticks + 1]
    count = hi - lo
    offsets = np.r_[0, np.cumsum(count)]
    others = np.repeat(lo - offsets[:-1], count) + np.arange(offsets[-1])
    owner = np.repeat(np.arange(rows.shape[0]), count)
    d = np.hypot(*(r.xy[others] - r.xy[rows][owner]).T)
    near = (d <= radius) & (r.agent[others] != a)
    return np.bincount(owner[near], minlength=rows.shape[0]), owner[near], others[near], d[near]


def explain(
    anim: Animation,
    agent_id: int,
    time_s: float,
    /,
    *,
    thresholds: SpeedThresholds | None = None,
) -> dict:
    """Everything :mod:`replay.explain` reports for agent ``agent_id`` at ``time_s``, as
    JSON-ready values (see the module docstring)."""
    thresholds = thresholds or SpeedThresholds()
    tracks, tl = anim.tracks, anim.timeline
    frame = anim.frame_index(time_s)
    a = anim.agent_index(agent_id)
    t = float(anim.frame_time(frame))
    rows = _agent_rows(tracks, a)
    times = tracks.times[tracks.rows.tick[rows]]
    spans = tl.span_agent == a
    out: dict = {
        "agent": _plain(agent_id),
        "time_s": round(t, 6),
        "frame": int(frame),
        "present_s": [
            [round(float(b), 3), round(float(e), 3)]
            for b, e in zip(tl.span_begin[spans], tl.span_end[spans], strict=True)
        ],
    }
    nearest = int(np.argmin(np.abs(times - t)))
    out["log"] = _log_facts(anim, a, rows, nearest, thresholds)
    win = anim.window([frame], [a])
    if win.agents.size == 0 or not win.valid[0, 0]:
        out["animator"] = {"state": None, "why": f"not present at t = {t:g} s"}
        return out
    out["animator"] = _animator_facts(anim, win, t)
    return out


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def _log_facts(anim, a, rows, nearest, thresholds) -> dict:
    tracks = anim.tracks
    r = tracks.rows
    row = rows[nearest]
    times = tracks.times[r.tick[rows]]
    speed = _own_speed(tracks, rows, thresholds.window_s)
    code = int(r.action[row])
    word = tracks.vocabulary[code] if code >= 0 else None
    # How long the action has held: back to the first row of this run of it (a gap in
    # the agent's rows starts a new run too).
    codes = r.action[rows]
    breaks = np.flatnonzero(
        np.r_[True, (codes[1:] != codes[:-1]) | (np.diff(times) > 3 * _tick(tracks))]
    )
    begin = breaks[np.searchsorted(breaks, nearest, side="right") - 1]
    held = float(times[nearest] - times[begin])
    _, _, others, dist = _neighbours(tracks, a, rows[nearest : nearest + 1], NEIGHBOUR_M)
    order = np.argsort(dist)
    which, distance, _ = anim.openings.nearest(r.xy[row][None])
    exit_m = float(distance[0]) if which[0] >= 0 else None
    facts = {
        "tick_time_s": round(float(times[nearest]), 6),
        "position_m": [round(float(v), 3) for v in r.xy[row]],
        "action": word,
        "action_derived": bool(tracks.actions_derived),
        "action_held_s": round(held, 3),
        "speed_m_s": round(float(speed[nearest]), 3),
        "speed_window_s": thresholds.window_s,
        "neighbours_within_m": NEIGHBOUR_M,
        "neighbours": [
            {"agent": _plain(tracks.agent_ids[r.agent[o]]), "distance_m": round(float(d), 3)}
            for o, d in zip(others[order], dist[order], strict=True)
        ],
        "nearest_exit_m": None if exit_m is None else round(exit_m, 3),
        "nearest_exit_origin": None if exit_m is None else anim.openings.origin[which[0]],
    }
    facts["why"] = _action_reason(word, float(speed[nearest]), held, tracks, thresholds)
    return facts


def _tick(tracks: Tracks) -> float:
    steps = np.diff(tracks.times)
    return float(np.median(steps)) if steps.size else 1.0


def _action_reason(word, speed, held, tracks, th: SpeedThresholds) -> str:
    if word is None:
        return "the log records no action here"
    if not tracks.actions_derived:
        return f"{word}: the log's own action, for {held:.1f} s"
    if word == "idle":
        if speed < th.walk_enter_m_s:
            return (
                f"idle: speed {speed:.2f} m/s below walk_enter_m_s = {th.walk_enter_m_s:g} "
                f"for {held:.1f} s"
            )
        return (
            f"idle: speed {speed:.2f} m/s reached walk_enter_m_s = {th.walk_enter_m_s:g} for less "
            f"than min_dwell_s = {th.min_dwell_s:g} (absorbed)"
        )
    if word == "walk":
        return (
            f"walk: speed {speed:.2f} m/s between walk_exit_m_s = {th.walk_exit_m_s:g} and "
            f"run_enter_m_s = {th.run_enter_m_s:g} for {held:.1f} s"
        )
    return f"run: speed {speed:.2f} m/s above run_exit_m_s = {th.run_exit_m_s:g} for {held:.1f} s"


def _animator_facts(anim: Animation, win, t: float) -> dict:
    tl, opt, cat = anim.timeline, anim.options, anim.catalog
    run = int(win.run[0, 0])
    state = anim.states[tl.run_state[run]]
    begin, end = float(tl.run_begin[run]), float(tl.run_end[run])
    speed = float(win.blend_speed[0, 0])
    if state == LOCOMOTION:
        span = max(opt.walk_above_m_s - opt.idle_below_m_s, 1e-9)
        idle = 1.0 - float(smoothstep((speed - opt.idle_below_m_s) / span))
        why = (
            f"locomotion: blend speed {speed:.2f} m/s (idle_below_m_s = {opt.idle_below_m_s:g}, "
            f"walk_above_m_s = {opt.walk_above_m_s:g}): {idle:.0%} idle, {1 - idle:.0%} gait"
        )
    else:
        why = f"{state}: the log's action plays motion {state}"
    why += f", from {begin:.2f} to {end:.2f} s"
    previous = int(tl.run_previous[run])
    clip, clip_time, weight = (x[0, 0] for x in layers(anim, win))
    bank = anim.bank
    samples: dict = {}
    for c, s, w in zip(clip, clip_time, weight, strict=True):
        if w <= 1e-3:
            continue
        n = int(bank.frames[c])
        u = s * bank.fps
        u = float(np.mod(u, n) if bank.loop[c] else np.clip(u, 0, n - 1))
        entry = samples.setdefault(bank.motions[c].name, {"weight": 0.0, "frame": u})
        entry["weight"] += float(w)
    poses = anim.poses(win.frames, [win.agents[0]])
    root = poses.root_positions[0, 0]
    _, gpos = poses.global_joints()
    joints = gpos[0, 0]
    floor = float(win.height[0, 0])
    sim = win.sim_plane[0, 0]
    plane_root = np.array([root[0], -root[2]])
    feet = list(cat.feet)
    names = cat.skeleton.names
    lowest = int(np.argmin(joints[:, 1]))
    facts = {
        "state": state,
        "why": why,
        "state_since_s": round(begin, 3),
        "state_until_s": round(end, 3),
        "previous_state": anim.states[tl.run_state[previous]] if previous >= 0 else None,
        "blend_speed_m_s": round(speed, 3),
        "speed_m_s": round(float(win.speed[0, 0]), 3),
        "clips": [
            {"clip": name, "weight": round(v["weight"], 3), "frame": round(v["frame"], 1)}
            for name, v in sorted(samples.items(), key=lambda kv: -kv[1]["weight"])
        ],
        "gait_phase": round(float(np.mod(win.phase[0, 0], 1.0)), 3),
        "heading_deg": round(float(np.degrees(win.heading[0, 0])) % 360, 1),
        "path_error_m": round(float(np.hypot(*(plane_root - sim))), 3),
        "smoothing_error_m": round(float(np.hypot(*(win.plane[0, 0] - sim))), 3),
        "feet": [
            {
                "joint": names[j],
                "planted": None if win.foot_planted is None else bool(win.foot_planted[0, 0, k]),
                "lock_offset_m": None
                if win.foot_lock is None
                else round(float(np.hypot(*win.foot_lock[0, 0, k])), 3),
                "height_m": round(float(joints[j, 1] - floor), 3),
            }
            for k, j in enumerate(feet)
        ],
        "lowest_joint": names[lowest],
        "lowest_joint_m": round(float(joints[lowest, 1]) - floor, 3),
        "ground_penetration_m": round(max(0.0, floor - float(joints[lowest, 1])), 3),
    }
    return facts


def as_text(report: dict) -> str:
    """The report on one screen."""
    log, an = report["log"], report["animator"]
    spans = ", ".join(f"{b:g}..{e:g}" for b, e in report["present_s"])
    lines = [
        f"agent {report['agent']} at t = {report['time_s']:g} s (frame {report['frame']}); "
        f"present {spans} s",
        "",
        f"log (tick at {log['tick_time_s']:g} s):",
        f"  position    x {log['position_m'][0]:.3f}, y {log['position_m'][1]:.3f} m",
        f"  action      {log['why']}" + (" (derived from speed)" if log["action_derived"] else ""),
        f"  speed       {log['speed_m_s']:.2f} m/s over {log['speed_window_s']:g} s",
    ]
    near = log["neighbours"]
    shown = ", ".join(f"{n['agent']} ({n['distance_m']:.2f} m)" for n in near[:6])
    more = f" and {len(near) - 6} more" if len(near) > 6 else ""
    lines.append(
        f"  neighbours  {len(near)} within {log['neighbours_within_m']:g} m"
        + (f": {shown}{more}" if near else "")
    )
    exit_m = log["nearest_exit_m"]
    lines.append(
        "  exit        "
        + (
            f"{exit_m:.2f} m to the nearest ({log['nearest_exit_origin']})"
            if exit_m is not None
            else "no exits known"
        )
    )
    lines += ["", "animator:"]
    if an["state"] is None:
        lines.append(f"  {an['why']}")
        return "\n".join(lines)
    lines.append(f"  state       {an['why']}")
    if an["previous_state"]:
        lines.append(f"              after {an['previous_state']}")
    clips = ", ".join(f"{c['clip']} {c['weight']:.0%} @ frame {c['frame']:g}" for c in an["clips"])
    lines += [
        f"  clips       {clips}",
        f"  gait phase  {an['gait_phase']:.2f} cycles; heading {an['heading_deg']:.1f} deg",
        f"  path error  {100 * an['path_error_m']:.1f} cm (root against the log; smoothing "
        f"{100 * an['smoothing_error_m']:.1f} cm)",
    ]
    for foot in an["feet"]:
        lock = foot["lock_offset_m"]
        lock = "" if lock is None else f", lock {100 * lock:.1f} cm"
        planted = {True: "planted", False: "free", None: "no foot locking"}[foot["planted"]]
        height = 100 * foot["height_m"]
        lines.append(f"  {foot['joint']:<11} {planted}{lock}, {height:.1f} cm above the floor")
    lowest = f"lowest joint {an['lowest_joint']} at {100 * an['lowest_joint_m']:.1f} cm"
    sunk = an["ground_penetration_m"]
    lines.append(
        f"  ground      {lowest}: "
        + (f"{100 * sunk:.1f} cm below the floor" if sunk > 0 else "nothing below the floor")
    )
    return "\n".join(lines)


# ------------------------------------------------------------------ over a life
def agent_timeline(
    anim: Animation, agent_id: int, /, *, thresholds: SpeedThresholds | None = None
) -> dict:
    """The agent's life, frame by frame and row by row: a dict of arrays (see
    :func:`plot_timeline`). Frames: ``times``, ``speed`` (the animation's),
    ``blend_speed``, ``state`` (names), ``path_error`` (m); rows: ``row_times``,
    ``log_speed``, ``action`` (names), ``neighbours`` (count within ``NEIGHBOUR_M``)."""
    thresholds = thresholds or SpeedThresholds()
    tracks, tl = anim.tracks, anim.timeline
    a = anim.agent_index(agent_id)
    mine = tl.span_agent == a
    first = anim.frame_index(max(float(tl.span_begin[mine].min()), anim.start_s))
    last = anim.frame_index(min(float(tl.span_end[mine].max()), anim.end_s))
    frames = np.arange(first, last + 1)
    win = anim.window(frames, [a])
    if win.agents.size == 0:
        raise SceneError(f"agent {agent_id} is never present in a frame")
    valid = win.valid[:, 0]
    poses = anim.poses(frames, [a])
    root = poses.root_positions[:, 0]
    err = np.hypot(root[:, 0] - win.sim_plane[:, 0, 0], -root[:, 2] - win.sim_plane[:, 0, 1])
    state = np.array([anim.states[s] for s in tl.run_state[np.maximum(win.run[:, 0], 0)]])
    rows = _agent_rows(tracks, a)
    count, *_ = _neighbours(tracks, a, rows, NEIGHBOUR_M)
    codes = tracks.rows.action[rows]
    vocab = np.array(list(tracks.vocabulary) + [""], dtype=object)
    return {
        "agent": _plain(agent_id),
        "times": win.times,
        "valid": valid,
        "speed": np.where(valid, win.speed[:, 0], np.nan),
        "blend_speed": np.where(valid, win.blend_speed[:, 0], np.nan),
        "state": np.where(valid, state, ""),
        "path_error": np.where(valid, err, np.nan),
        "row_times": tracks.times[tracks.rows.tick[rows]],
        "log_speed": _own_speed(tracks, rows, thresholds.window_s),
        "action": vocab[codes],
        "neighbours": count,
        "thresholds": replace(thresholds),
    }


def plot_timeline(timeline: dict, time_s: float, path: str | os.PathLike[str], /) -> None:
    """Speed, action, state, path error and neighbours over the agent's life, the
    chosen time marked: a PNG at ``path`` (written atomically)."""
    import matplotlib

    matplotlib.use("Agg")  # no display: files only
    import matplotlib.pyplot as plt

    from replay.files import atomic_output

    tl = timeline
    th = tl["thresholds"]
    fig, axes = plt.subplots(5, 1, figsize=(9, 7.5), sharex=True, layout="constrained")
    ax = axes[0]
    ax.plot(tl["row_times"], tl["log_speed"], color="0.3", lw=1, label="log (window speed)")
    ax.plot(tl["times"], tl["blend_speed"], color="tab:blue", lw=1.5, label="animator (blend)")
    for value, name in ((th.walk_enter_m_s, "walk_enter_m_s"), (th.run_enter_m_s, "run_enter_m_s")):
        ax.axhline(value, color="tab:red", lw=0.8, ls=":")
        ax.text(tl["times"][0], value, f" {name}", color="tab:red", va="bottom", fontsize=7)
    ax.set_ylabel("speed m/s")
    ax.legend(loc="upper right", fontsize=7)
    _bands(axes[1], tl["row_times"], tl["action"], "action")
    _bands(axes[2], tl["times"], tl["state"], "state")
    axes[3].plot(tl["times"], 100 * tl["path_error"], color="tab:purple", lw=1)
    axes[3].set_ylabel("path error cm")
    axes[4].step(tl["row_times"], tl["neighbours"], where="mid", color="tab:green", lw=1)
    axes[4].set_ylabel(f"within {NEIGHBOUR_M:g} m")
    axes[4].set_xlabel("time s")
    for ax in axes:
        ax.axvline(time_s, color="black", lw=1.2)
    axes[0].set_title(f"agent {tl['agent']}: t = {time_s:g} s marked")
    with atomic_output(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def _bands(ax, times, labels, title: str) -> None:
    """Coloured spans of equal labels along ``times``."""
    labels = np.asarray(labels, dtype=object)
    names = [n for n in dict.fromkeys(labels.tolist()) if n]
    colors = {n: f"C{i % 10}" for i, n in enumerate(names)}
    change = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[change[1:], len(labels)] - 1
    for s, e in zip(change, ends, strict=True):
        if labels[s]:
            ax.axvspan(times[s], times[e], color=colors[labels[s]], alpha=0.6, lw=0)
    handles = [matplotlib_patch(colors[n], n) for n in names]
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=min(len(names), 4))
    ax.set_yticks([])
    ax.set_ylabel(title)


def matplotlib_patch(color: Any, label: str) -> Any:
    from matplotlib.patches import Patch

    return Patch(color=color, label=label)
