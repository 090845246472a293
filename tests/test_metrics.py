"""The motion-quality report (replay.animation.metrics)."""

import copy
from dataclasses import fields, replace

import numpy as np
import pytest
from conftest import synthetic

from replay.animation.metrics import MotionMetrics, measure_motion
from replay.animation.schedule import animate

WALK = synthetic([1] * 40, [1.2] * 40)  # 4 s walking straight along +x


@pytest.fixture(scope="module")
def walking(catalog):
    return animate(WALK, catalog)


def test_a_straight_walk_follows_the_simulation(walking):
    m = measure_motion(walking)
    assert (m.agents, m.frames) == (1, walking.n_frames)
    assert m.root_rms_m < 0.05 and m.root_max_m < 0.15
    assert m.heading_mean_deg < 10.0 and m.root_jump_max_m < 0.1
    assert 0.0 <= m.foot_skating <= 1.0 and 0.0 <= m.source_foot_skating <= 1.0
    assert m.clip_step_max > 0
    assert set(m.as_dict()) == {f.name for f in fields(MotionMetrics)}


def test_chunks_do_not_change_the_report(walking):
    whole = measure_motion(walking, chunk=1000).as_dict()
    pieces = measure_motion(walking, chunk=7).as_dict()
    assert pieces == pytest.approx(whole, rel=1e-9, abs=1e-12)


def test_a_body_off_the_path_or_facing_away_is_reported(walking):
    # The metrics can fail: the same animation with its root put 0.3 m beside the
    # simulated path, and with the body turned 30 degrees from the travel direction.
    def altered(**change):
        anim = copy.copy(walking)
        anim.window = lambda *a, **k: replace(
            walking.window(*a, **k),
            **{key: f(walking.window(*a, **k)) for key, f in change.items()},
        )
        return anim

    m = measure_motion(altered(plane=lambda w: w.plane + [0.0, 0.3]))
    assert m.root_rms_m == pytest.approx(0.3, abs=0.05)
    assert m.root_max_m >= 0.3
    turned = altered(heading=lambda w: w.heading + np.radians(30.0))
    assert measure_motion(turned).heading_mean_deg == pytest.approx(30.0, abs=5.0)
