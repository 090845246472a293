"""Cameras riding with an agent: a function of the frame, turning slowly, the agent in
sight, on the demo, the JuPedSim example and JuPedSim runs made in the tests."""

import numpy as np
import pytest
from conftest import ROOT

from replay.scene import load_scene

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"


def _rider(scene, agent_id, kind):
    from replay.pipeline import scene_building
    from replay.render.occlusion import Occluders
    from replay.render.rider import Rider
    from replay.scene import scene_animation

    tracks, _, anim = scene_animation(scene)
    occluders = Occluders.of_building(scene_building(scene, tracks, anim.openings))
    return Rider(
        anim,
        anim.agent_index(agent_id),
        kind=kind,
        yfov=np.radians(45.0),
        distance_m=scene.camera.distance_m,
        height_m=scene.camera.height_m,
        occluders=occluders,
    )


@pytest.mark.parametrize("kind", ["follow", "first_person"])
def test_a_riding_camera_is_a_function_of_the_frame(kind):
    rider = _rider(load_scene(EXAMPLE), 2, kind)
    a = rider.cameras(np.arange(40, 72))
    b = rider.cameras(np.arange(50, 60))
    for i, cam in enumerate(b):
        np.testing.assert_allclose(cam.pose, a[10 + i].pose, atol=1e-9)


@pytest.mark.parametrize(
    ("log", "agent"),
    [
        (ROOT / "scenes" / "demo.toml", 17),
        (ROOT / "scenes" / "examples" / "jupedsim_bottleneck.sqlite", 5),
    ],
)
def test_riding_cameras_turn_slowly_and_keep_their_agent_in_sight(log, agent):
    from replay.render.rider import rider_figures

    follow = rider_figures(_rider(load_scene(log), agent, "follow"))
    assert follow["yaw_rate_max_deg_s"] <= 90.0 and follow["hidden_frames"] == 0, follow
    first = rider_figures(_rider(load_scene(log), agent, "first_person"))
    assert first["yaw_rate_max_deg_s"] <= 90.0, first


@pytest.mark.parametrize("name", ["room", "bottleneck"])
def test_riding_cameras_on_jupedsim_runs(jupedsim_logs, name):
    from replay.animation.catalog import load_catalog
    from replay.animation.schedule import animate
    from replay.render.building import building_from_geometry
    from replay.render.occlusion import Occluders
    from replay.render.rider import Rider, rider_figures

    tracks = jupedsim_logs[name]
    anim = animate(tracks, load_catalog(ROOT / "assets" / "catalog.toml"))
    doors = [d for d in anim.openings.doors if d is not None]
    occluders = Occluders.of_building(building_from_geometry(tracks.geometry, openings=doors))
    for agent in (0, anim.agent_ids.size - 1):
        for kind in ("follow", "first_person"):
            rider = Rider(
                anim, agent, kind=kind, yfov=0.8, distance_m=5.0, height_m=2.0, occluders=occluders
            )
            figures = rider_figures(rider)
            assert figures["yaw_rate_max_deg_s"] <= 90.0 and figures["hidden_frames"] == 0, figures
