"""Synthetic logs that play every motion of a catalog and every switch between two.

``motion_tour(catalog)``: one agent per ordered pair of the catalog's motions (A, B),
playing A for ``hold_s``, then B, then A again, and one agent per motion alone; travel
motions move at the motion's own speed along +x, the rest stand. Agents are 3 m apart
and present from the log's first tick to its last (no walk-in or walk-out).
"""

from __future__ import annotations

from itertools import permutations

import numpy as np

from replay.simlog.tracks import Tracks


def motion_tour(catalog, *, hold_s: float = 3.0, dt: float = 0.1) -> Tracks:
    names = list(catalog.motions)
    plans = [(a, b, a) for a, b in permutations(names, 2)] + [(a, a, a) for a in names]
    per = round(hold_s / dt)
    ticks = 3 * per
    positions = np.zeros((ticks, len(plans), 2))
    actions = np.zeros((ticks, len(plans)), np.int16)
    for i, plan in enumerate(plans):
        codes = np.repeat([names.index(m) for m in plan], per)
        speed = np.array(
            [catalog.motions[m].facts.speed if catalog.motions[m].travel else 0.0 for m in plan]
        )
        v = np.repeat(speed, per)
        positions[:, i, 0] = np.concatenate([[0.0], np.cumsum(v[:-1] * dt)])
        positions[:, i, 1] = 3.0 * i
        actions[:, i] = codes
    return Tracks.from_dense(
        np.arange(len(plans)) + 1,
        np.arange(ticks) * dt,
        positions,
        np.ones((ticks, len(plans)), bool),
        actions,
        tuple(names),
        source=f"tour of {catalog.source}",
        metadata={"plans": plans},
    )
