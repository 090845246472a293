"""Figures of issue 9 on the demo, the shipped examples and two JuPedSim runs, before and
after: ground penetration, disappearances away from an opening and pops, riding-camera
yaw rates and hidden frames, besides the motion figures that must not get worse.

"Before" is this tree with each correction switched off, which is what the renderer did
before it: no ground-contact body; no openings and no fades (``fade_s = 0``); the
cameras of the one-frame policy still in ``replay.render.camera`` (``follow`` behind the
hips along the heading of that frame, ``first_person`` along the pelvis's facing).

Run (repository root):
    REPLAY_MOCAP_DIR=../shared/mocap .venv/bin/python benchmarks/crowd_figures.py
        [--catalogs default,cmu] [--cameras]   # --cameras: every agent's cameras (slow)
"""

from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE / "tests"))

from jupedsim_runs import run_scenario  # noqa: E402

from replay.animation.catalog import load_catalog  # noqa: E402
from replay.animation.metrics import measure_motion  # noqa: E402
from replay.animation.schedule import animate  # noqa: E402
from replay.motion import kinematics, quat  # noqa: E402
from replay.pipeline import scene_building  # noqa: E402
from replay.render.camera import TARGET_HEIGHT_M, follow  # noqa: E402
from replay.render.ground_contact import default_body, ground_penetration  # noqa: E402
from replay.render.occlusion import Occluders  # noqa: E402
from replay.render.rider import Rider, rider_figures  # noqa: E402
from replay.scene import load_scene  # noqa: E402
from replay.simlog import read_log  # noqa: E402
from replay.simlog.exits import no_openings, openings  # noqa: E402


def logs():
    runs = Path("/tmp/replay-crowd-figures")
    runs.mkdir(exist_ok=True)
    out = {"demo": HERE / "scenes" / "demo.toml"}
    for name in ("grid", "network", "continuous"):
        out[name] = HERE / "scenes" / "examples" / f"{name}.rlog"
    out["jupedsim example"] = HERE / "scenes" / "examples" / "jupedsim_bottleneck.sqlite"
    for name in ("room", "bottleneck"):
        out[f"jupedsim {name}"] = run_scenario(name, runs).path
    return out


def old_cameras(anim, agent, occluders, distance, height):
    """(follow yaw rate, follow hidden frames, first-person yaw rate) of the one-frame
    policy, over the agent's presence."""
    win = anim.window(None, [agent])
    col = win.agent_slot(agent)
    ok = win.valid[:, col]
    grot, gpos = anim.poses(None, [agent]).global_joints()
    heading = win.heading[ok, col]
    eyes = np.array(
        [
            follow(p, h, distance_m=distance, height_m=height, yfov=1.0).pose[:3, 3]
            for p, h in zip(gpos[ok, col, 0], heading, strict=True)
        ]
    )
    plane, floor = win.plane[ok, col], win.height[ok, col]
    targets = np.stack([plane[:, 0], floor + TARGET_HEIGHT_M, -plane[:, 1]], axis=-1)
    hidden = int(np.sum(occluders.clear(eyes, targets) < 1.0 - 1e-9)) if len(eyes) else 0
    forward = quat.apply(grot[ok, col, 0], kinematics.rest_forward(anim.catalog.skeleton))
    gaze = np.unwrap(np.arctan2(forward[:, 0], forward[:, 2]))

    def rate(yaw):
        return float(np.degrees(np.abs(np.diff(yaw)).max(initial=0.0)) * anim.fps)

    return rate(np.unwrap(heading)), hidden, rate(gaze)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--catalogs", default="default,cmu")
    ap.add_argument("--cameras", action="store_true", help="every agent's riding cameras")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    for catalog_name in args.catalogs.split(","):
        file = "catalog.toml" if catalog_name == "default" else "cmu_catalog.toml"
        catalog = load_catalog(HERE / "assets" / file)
        body = default_body(catalog.skeleton)
        print(f"catalog {catalog_name}")
        print(
            "log                  rms_m  skate (src)    spins turn  flips | below cm before -> "
            "after (part) | away before -> after, pops before -> after"
        )
        for name, path in logs().items():
            scene = load_scene(path)
            tracks = read_log(scene.log)
            opt = scene.animation
            after = animate(tracks, catalog, opt, openings=openings(tracks), body=body)
            before = animate(
                tracks, catalog, replace(opt, fade_s=0.0), openings=no_openings(), body=None
            )
            m = measure_motion(after)
            m0 = measure_motion(before)
            g, g0 = ground_penetration(after), ground_penetration(before)
            print(
                f"{name:18s} {m.root_rms_m:6.3f}  {m.foot_skating:.3f} "
                f"({m.source_foot_skating:.3f}) {m.spins:5d} {m.turn_rate_max_deg_s:5.0f} "
                f"{m.color_flips:5d} | "
                f"{100 * g0.depth_m:5.1f} ({g0.part}) -> {100 * g.depth_m:4.1f} ({g.part}) | "
                f"{m0.disappearances_away}+{m0.appearances_away} -> "
                f"{m.disappearances_away}+{m.appearances_away}, {m0.pops} -> {m.pops}"
            )
            if not (args.cameras and catalog_name == "default"):
                continue
            occluders = Occluders.of_building(scene_building(scene, tracks, after.openings))
            worst = np.zeros(6)
            for agent in range(after.agent_ids.size):
                riders = [
                    rider_figures(
                        Rider(
                            after,
                            agent,
                            kind=kind,
                            yfov=np.radians(45.0),
                            distance_m=scene.camera.distance_m,
                            height_m=scene.camera.height_m,
                            occluders=occluders,
                        )
                    )
                    for kind in ("follow", "first_person")
                ]
                old = old_cameras(
                    after, agent, occluders, scene.camera.distance_m, scene.camera.height_m
                )
                new = (
                    riders[0]["yaw_rate_max_deg_s"],
                    riders[0]["hidden_frames"],
                    riders[1]["yaw_rate_max_deg_s"],
                )
                worst[:3] = np.maximum(worst[:3], [old[0], 0, old[2]])
                worst[3:] = np.maximum(worst[3:], [new[0], 0, new[2]])
                worst[1] += old[1]
                worst[4] += new[1]
            print(
                f"   cameras, all {after.agent_ids.size} agents: follow yaw max {worst[0]:.0f} -> "
                f"{worst[3]:.0f} deg/s, hidden frames {worst[1]:.0f} -> {worst[4]:.0f}; "
                f"first-person yaw max {worst[2]:.0f} -> {worst[5]:.0f} deg/s"
            )


if __name__ == "__main__":
    main()
