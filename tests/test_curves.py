"""Easing curves (replay.motion.curves)."""

import doctest

import numpy as np

from replay.motion import curves


def test_doctests():
    result = doctest.testmod(curves)
    assert result.attempted >= 2 and result.failed == 0


def test_curves_rise_from_0_to_1_with_flat_ends_and_odd_symmetry():
    x = np.linspace(-0.5, 1.5, 401)
    for f in (curves.smoothstep, curves.smootherstep):
        y = f(x)
        assert np.all(np.diff(y) >= 0)
        np.testing.assert_array_equal(y[x <= 0], 0.0)
        np.testing.assert_array_equal(y[x >= 1], 1.0)
        np.testing.assert_allclose(f(1 - x) + y, 1.0, atol=1e-12)
        h = 1e-6  # slope at the ends
        assert f(h) < 1e-10 and 1 - f(1 - h) < 1e-10
    # smootherstep's second derivative vanishes at the ends too; smoothstep's does not
    h = 1e-3
    assert curves.smootherstep(h) < 1e-8 < curves.smoothstep(h)
