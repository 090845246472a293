"""Seam metrics of joined clips (replay.motion.seams)."""

import pytest
from clips import JUMP, WALK, cmu, walker

from replay.errors import MotionError
from replay.motion import joins
from replay.motion.seams import JoinMetrics, measure_join


def walk_jump_metrics(transition: float) -> JoinMetrics:
    out, (seam,) = joins.join_seams(cmu(WALK), cmu(JUMP), transition=transition)
    return measure_join(
        out, seam.frame, sources=(cmu(WALK), cmu(JUMP)), transition_frames=seam.transition_frames
    )


@pytest.mark.mocap
def test_walk_jump_hard_cut_is_caught_by_the_metrics():
    # The metrics can fail: a hard cut stops a 1.2 m/s walk dead.
    m = walk_jump_metrics(0.0)
    assert m.speed_change_ratio > 0.5
    assert m.angvel_step_seam > m.angvel_step_inside_max


def test_measure_join_needs_frames_either_side():
    clip = walker(20)
    with pytest.raises(
        MotionError,
        match=r"seam frame 19 with a 0-frame transition does not "
        r"leave 1 frames either side inside a 20-frame clip",
    ):
        measure_join(clip, 19)


def test_a_speed_step_at_the_seam_shows_in_full():
    slow, fast = walker(40, speed=1.0), walker(40, speed=2.0)
    out, (seam,) = joins.join_seams(slow, fast, transition=0.0)
    m = measure_join(out, seam.frame, transition_frames=seam.transition_frames)
    assert m.speed_before == pytest.approx(1.0, rel=1e-6)
    assert m.speed_after == pytest.approx(2.0, rel=1e-6)
    assert m.speed_change_seam == pytest.approx(1.0, rel=1e-6)
    assert m.speed_change_ratio == pytest.approx(1.0, rel=1e-6)
    assert m.as_dict()["speed_change_ratio"] == m.speed_change_ratio
    # no sources: the rest of the joined clip is "inside", where speed is constant
    assert m.speed_change_inside_max == pytest.approx(0.0, abs=1e-9)


def test_a_smooth_join_has_no_seam_step_beyond_the_clips():
    a, b = walker(60, speed=1.2, wobble=0.3), walker(60, speed=1.2, wobble=0.3)
    out, (seam,) = joins.join_seams(a, b, transition=0.5)
    m = measure_join(out, seam.frame, transition_frames=seam.transition_frames, sources=(a, b))
    assert m.transition_frames == seam.transition_frames > 0
    assert m.root_step_seam <= m.root_step_inside_max + 1e-9
    assert m.facing_step_seam_deg < 1e-6
