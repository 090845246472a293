"""Easing curves: weights that rise from 0 to 1 on [0, 1] with flat ends.

Every cross-fade in replay uses one of these: joins and blends of clips, state and part
fades in the animator, foot-lock releases, skin-weight fades along a limb.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def smoothstep(x: ArrayLike, /) -> np.ndarray:
    """``3x² - 2x³`` of ``x`` clipped to [0, 1]: zero slope at both ends.

    >>> smoothstep([-1.0, 0.25, 0.5, 2.0])
    array([0.     , 0.15625, 0.5    , 1.     ])
    """
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def smootherstep(x: ArrayLike, /) -> np.ndarray:
    """``6x⁵ - 15x⁴ + 10x³`` of ``x`` clipped to [0, 1]: zero first and second
    derivatives at both ends.

    >>> smootherstep([0.0, 0.5, 1.0])
    array([0. , 0.5, 1. ])
    """
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)
