"""Ground contact measured on the skinned avatar: no body part more than 2 cm below the
floor in any frame, for every motion of both catalogs and every switch between two,
on the demo, the shipped examples and real JuPedSim runs."""

import warnings

import pytest
from conftest import ROOT
from tours import motion_tour

from replay.animation.schedule import animate
from replay.render.avatar import PART_NAMES
from replay.render.ground_contact import TOLERANCE_M, default_body, ground_penetration
from replay.simlog import read_log

LOGS = {
    "demo": ROOT / "scenes" / "demo.rlog",
    "grid": ROOT / "scenes" / "examples" / "grid.rlog",
    "network": ROOT / "scenes" / "examples" / "network.rlog",
    "continuous": ROOT / "scenes" / "examples" / "continuous.rlog",
}


def contact(tracks, catalog, *, body=True):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. 'stairs_down' has no motion
        anim = animate(tracks, catalog, body=default_body(catalog.skeleton) if body else None)
        return ground_penetration(anim)


def test_every_motion_and_switch_stays_above_the_floor(catalog):
    g = contact(motion_tour(catalog), catalog)
    assert g.depth_m <= TOLERANCE_M and g.frames_below == 0, g


def test_without_the_correction_crawls_and_get_ups_go_through_the_floor(catalog):
    tour = motion_tour(catalog)
    g = contact(tour, catalog, body=False)
    assert g.depth_m > TOLERANCE_M and g.frames_below > 0
    assert g.part in PART_NAMES and 0 <= g.frame and g.agent in tour.agent_ids
    plan = tour.metadata["plans"][list(tour.agent_ids).index(g.agent)]
    assert len(plan) == 3  # a motion and its switches: the report says whose


@pytest.mark.parametrize("name", list(LOGS))
def test_the_demo_and_examples_stay_above_the_floor(catalog, name):
    g = contact(read_log(LOGS[name]), catalog)
    assert g.depth_m <= TOLERANCE_M and g.frames_below == 0, g


@pytest.mark.parametrize("name", ["room", "bottleneck"])
def test_jupedsim_runs_stay_above_the_floor(catalog, jupedsim_logs, name):
    g = contact(jupedsim_logs[name], catalog)
    assert g.depth_m <= TOLERANCE_M and g.frames_below == 0, g
