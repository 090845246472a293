"""Regenerate ``demo.rlog`` beside this script (deterministic): the log ``make demo`` renders.

    .venv/bin/python scenes/make_demo.py

A 16 m x 10 m office floor (six desks, a pillar) empties through one 1.2 m door in the
middle of the east wall onto a landing; an agent leaves the log 1.3 m past the door.
Continuous space, metres, 10 ticks per second, explicit actions (``docs/log-format.md``):

- ``walk`` / ``wait``: 22 walk at their own speed (1.2-1.4 m/s) after a reaction time of
  up to 1.5 s and queue at the door, ``wait`` while nearly stopped;
- ``crouch``: three take cover beside desks for 3-6 s, then walk;
- ``run``: three run (2.7-3.3 m/s) from the far south-west corner until the crowd slows them;
- ``crawl``: two crawl at 0.4 m/s while in the smoke of the north-west corner (``x-smoke``
  in the header, for a renderer that wants to draw it), then walk.

The model is a small social-force model (Helbing and Molnar 1995), vectorised over
agents: each tick pulls every agent toward its preferred velocity along the gradient of a
geodesic distance-to-exit field, pushes agents apart and away from walls, then enforces
hard limits (bodies 0.46 m apart, centres 0.2 m clear of walls and obstacles, at most
3.8 m per second), so the log is plausible however the forces play out.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import shapely
from scipy import ndimage

HERE = Path(__file__).resolve().parent
DT = 0.1  # s per tick
MAX_TICKS = 400  # the run must be over well before 40 s; main() refuses otherwise

# The wall at x = 16 is 0.2 m thick, so the door is a gap in the polygon, not a slit.
WALKABLE = (
    "POLYGON ((0 0, 16 0, 16 4.4, 16.2 4.4, 16.2 3.4, 18.5 3.4, 18.5 6.6, "
    "16.2 6.6, 16.2 5.6, 16 5.6, 16 10, 0 10, 0 0))"
)
DESKS = [(x, y, x + 1.6, y + 0.8) for y in (2.2, 6.8) for x in (2.0, 5.0, 8.0)]
PILLAR = (12.0, 7.0, 12.5, 7.5)
SMOKE = (0.0, 6.2, 6.0, 10.0)
EXIT_X = 17.5  # leave the log here, 1.3 m past the door
ACTIONS = ("walk", "wait", "crouch", "run", "crawl")
WALK, WAIT, CROUCH, RUN, CRAWL = range(len(ACTIONS))

BODY = 0.2  # m, centre-to-wall clearance enforced every tick
SPACING = 0.46  # m, centre-to-centre distance enforced every tick (people need 0.45)
MAX_STEP = 0.38  # m per tick: 3.8 m/s, above the fastest runner, below the 4 m/s check
TAU = 0.5  # s, relaxation time toward the preferred velocity
CRAWL_SPEED = 0.4  # m/s; people crawl at 0.3-0.5 m/s
GRID = 0.1  # m, cell size of the navigation and wall-distance fields


def _box(x0, y0, x1, y1) -> str:
    return f"POLYGON (({x0:g} {y0:g}, {x1:g} {y0:g}, {x1:g} {y1:g}, {x0:g} {y1:g}, {x0:g} {y0:g}))"


OBSTACLES = [_box(*b) for b in DESKS + [PILLAR]]


def _shift(a, dr, dc):
    """``a`` moved by (dr, dc) cells, inf-padded: out[r, c] = a[r - dr, c - dc]."""
    p = np.pad(a, 1, constant_values=np.inf)
    return p[1 - dr : p.shape[0] - 1 - dr, 1 - dc : p.shape[1] - 1 - dc]


def _fields(free):
    """Unit directions toward the exit and away from walls, per grid cell (rows = y).

    The geodesic distance is relaxed over the 8-neighbourhood on cells whose centre
    keeps 0.25 m from any wall, so routes round desks and through the door keep a body's
    width clear. Outside those cells the distance keeps rising (2x the distance back to
    the nearest such cell), so the gradient everywhere steers back into clear space.
    """
    cols, rows = int(18.5 / GRID), int(10 / GRID)
    cy, cx = np.mgrid[0:rows, 0:cols] * GRID + GRID / 2
    inside = shapely.contains_xy(free, cx, cy)
    clear = shapely.contains_xy(free.buffer(-0.25), cx, cy)
    dist = np.where(clear & (cx >= EXIT_X), 0.0, np.inf)
    steps = [
        (dr, dc, GRID * np.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc
    ]
    while True:  # Bellman-Ford sweeps, whole grid at once; ~250 sweeps for this floor
        best = np.minimum.reduce([_shift(dist, dr, dc) + cost for dr, dc, cost in steps])
        new = np.where(clear, np.minimum(dist, best), np.inf)
        if np.array_equal(new, dist):
            break
        dist = new
    back, (ir, ic) = ndimage.distance_transform_edt(~clear, return_indices=True)
    dist = dist[ir, ic] + 2 * back * GRID
    to_exit = -np.stack(np.gradient(dist, GRID)[::-1], axis=-1)  # (rows, cols, xy)
    wall = ndimage.distance_transform_edt(inside) * GRID
    away = np.stack(np.gradient(wall, GRID)[::-1], axis=-1)
    return _unit(to_exit), _unit(away), wall


def _unit(v, limit=None):
    """``v`` (..., 2) scaled to length 1, or with ``limit`` (...,) to at most that length."""
    norm = np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
    return v / norm if limit is None else v * np.minimum(1, limit[..., None] / norm)


def _cell(field, pos):
    """``field`` at the cells holding ``pos`` (N, 2); nearest cell is smooth enough at TAU."""
    idx = np.clip((pos / GRID).astype(int), 0, [field.shape[1] - 1, field.shape[0] - 1])
    return field[idx[:, 1], idx[:, 0]]


def _agents(rng, free):
    """Start positions (N, 2), kinds (N,) of WALK/CROUCH/RUN/CRAWL, preferred speeds (N,)."""
    fixed = {
        RUN: [(0.5, 0.5), (1.1, 0.5), (0.5, 1.1)],  # the far corner from the door
        CRAWL: [(0.7, 9.3), (2.6, 9.2)],  # deep in the smoke
        CROUCH: [(2.8, 3.4), (5.8, 6.4), (9.0, 3.4)],
    }  # beside desks, 0.4 m off
    pos = [p for ps in fixed.values() for p in ps]
    kind = [k for k, ps in fixed.items() for _ in ps]
    # Walkers anywhere clear of walls and smoke, 0.9 m from everyone (rejection sampling),
    # but north of the south aisle, so the runners have a clear run along it.
    roomy, smoke = free.buffer(-0.4), shapely.box(*SMOKE)
    for x, y in rng.uniform([0.5, 2.0], [14.5, 9.5], (400, 2)):
        if len(pos) == 30:
            break
        if (
            shapely.contains_xy(roomy, x, y)
            and not shapely.contains_xy(smoke, x, y)
            and np.hypot(*(np.array(pos) - (x, y)).T).min() >= 0.9
        ):
            pos.append((x, y))
            kind.append(WALK)
    kind = np.array(kind)
    speed = rng.uniform(1.2, 1.4, len(kind))
    speed[kind == RUN] = [2.7, 3.0, 3.3]
    return np.array(pos), kind, speed


def _separate(pos, active, movable):
    """Push overlapping pairs apart to SPACING (a few position-based Jacobi passes); an
    immovable (crouching) agent is not pushed, its neighbour takes the whole overlap."""
    pair = active[:, None] & active[None, :] & ~np.eye(len(pos), dtype=bool)
    for _ in range(6):
        d = pos[:, None] - pos[None, :]
        dist = np.linalg.norm(d, axis=-1)
        close = pair & (dist < SPACING)
        if not close.any():
            break
        share = np.where(movable[None, :], 0.5, 1.0) * movable[:, None]
        push = np.where(close, share * (SPACING - dist) / np.maximum(dist, 1e-9), 0)
        pos = pos + (push[..., None] * d).sum(axis=1)
    return pos


def _undo_overlaps(old, new, active):
    """Put back at ``old`` every agent still closer than SPACING to another at ``new``.

    The old positions are all SPACING apart, so this ends (at worst with all put back).
    """
    pair = active[:, None] & active[None, :] & ~np.eye(len(old), dtype=bool)
    while True:
        dist = np.linalg.norm(new[:, None] - new[None, :], axis=-1)
        bad = (pair & (dist < SPACING)).any(axis=1) & (new != old).any(axis=1)
        if not bad.any():
            return new
        new = np.where(bad[:, None], old, new)


def _keep_inside(region, old, new):
    """``new`` where inside ``region``, else slide along x or y, else stay at ``old``."""
    slide_x = np.column_stack([new[:, 0], old[:, 1]])
    slide_y = np.column_stack([old[:, 0], new[:, 1]])
    out = old.copy()
    for cand in (slide_y, slide_x, new):  # later candidates win: prefer the full move
        ok = shapely.contains_xy(region, cand[:, 0], cand[:, 1])
        out[ok] = cand[ok]
    return out


def _forces(pos, vel, goal, v0, alive):
    """Social force per unit mass (m/s^2): drive toward ``v0 * goal`` and neighbours' push."""
    n = len(pos)
    d = pos[:, None] - pos[None, :]
    dist = np.linalg.norm(d, axis=-1) + np.eye(n)  # the eye keeps self-pairs off zero
    near = alive[:, None] & alive[None, :] & ~np.eye(n, dtype=bool)
    unit = d / dist[..., None]
    behind = -(unit * goal[:, None]).sum(-1)  # cosine between i's goal and j's bearing
    # Anisotropy: who is ahead matters more than who is behind (lambda = 0.3).
    push = np.where(near, 4.0 * np.exp((SPACING - dist) / 0.2) * (0.3 + 0.35 * (1 + behind)), 0)
    # Queueing: slow down for whoever stands in front (within 30 degrees of the goal),
    # stopping 0.55 m behind them; a 10 % creep breaks mutual standoffs at the door.
    gap = np.where(near & (behind > 0.85), dist, np.inf).min(axis=1)
    v0 = v0 * np.clip((gap - 0.55) / 0.6, 0.1, 1)
    return (v0[:, None] * goal - vel) / TAU + (push[..., None] * unit).sum(axis=1)


def simulate(rng):
    """Run the evacuation; returns per tick (tick, agent indices, positions, action codes)."""
    free = shapely.from_wkt(WALKABLE).difference(shapely.union_all(shapely.from_wkt(OBSTACLES)))
    region = free.buffer(-BODY)
    to_exit, away, wall = _fields(free)
    pos, kind, speed = _agents(rng, free)
    n = len(pos)
    delay = np.where(kind == WALK, rng.uniform(0, 1.5, n), 0.0)  # reaction time, s
    crouch_end = np.where(kind == CROUCH, rng.uniform(3, 6, n), 0.0)
    vmax = np.minimum(1.25 * speed, MAX_STEP / DT)
    # Runners and crawlers are already on the move when the log starts.
    start = np.select([kind == CRAWL, (delay > 0) | (kind == CROUCH)], [CRAWL_SPEED, 0], speed)
    vel = start[:, None] * _cell(to_exit, pos)
    alive, crawling, smoke = np.ones(n, bool), kind == CRAWL, shapely.box(*SMOKE)
    smooth = np.linalg.norm(vel, axis=1)  # speed over ~0.3 s: one slow tick is no stop
    waiting, running = smooth < 0.15, kind == RUN
    rows = []
    for tick in range(MAX_TICKS):
        t = tick * DT
        # Hysteresis so a jostled queue does not flicker between walk and wait; WALK is 0,
        # the np.select default.
        waiting = np.where(waiting, smooth < 0.3, smooth < 0.15)
        running = (kind == RUN) & np.where(running, smooth > 1.6, smooth > 2.0)
        crawling &= shapely.contains_xy(smoke, pos[:, 0], pos[:, 1])  # out is out
        crouching = t < crouch_end
        action = np.select([crouching, crawling, running, waiting], [CROUCH, CRAWL, RUN, WAIT])
        rows.append((tick, np.flatnonzero(alive), pos[alive], action[alive]))
        alive &= pos[:, 0] < EXIT_X
        if not alive.any():
            return rows
        goal = _cell(to_exit, pos)
        v0 = np.where(crawling, CRAWL_SPEED, np.where(t < delay, 0, speed))
        force = _forces(pos, vel, goal, v0, alive) + rng.normal(0, 0.2, (n, 2))
        force += 3.0 * np.exp((BODY - _cell(wall, pos)) / 0.1)[:, None] * _cell(away, pos)
        vel = _unit(vel + DT * force, np.where(crawling, 0.5, vmax))
        movable = alive & ~crouching
        new = np.where(movable[:, None], pos + DT * vel, pos)
        for _ in range(2):  # re-separating can push into a wall and back; twice settles it
            new = _keep_inside(region, pos, _separate(new, alive, movable))
        new = _keep_inside(region, pos, pos + _unit(new - pos, np.full(n, MAX_STEP)))
        # Rounding to the micrometre each tick stops last-bit differences between CPUs
        # (numpy's SIMD exp, libm) from growing through the crowd: the file stays the same.
        new = _undo_overlaps(pos, np.round(new, 6), alive)
        pos, vel = new, (new - pos) / DT
        smooth = 0.7 * smooth + 0.3 * np.linalg.norm(vel, axis=1)
    raise RuntimeError(f"make_demo: {alive.sum()} agents still inside after {MAX_TICKS} ticks")


def main(path: Path = HERE / "demo.rlog") -> Path:
    """Write the demo log to ``path`` (atomically: a temporary file, then a rename)."""
    rows = simulate(np.random.default_rng(2024))
    lines = [
        "# replay-log 1",
        "## demo: a 16 m x 10 m office evacuating through one door (scenes/make_demo.py)",
        "# space: continuous",
        "# tick: 0.1",
        f"# actions: {' '.join(ACTIONS)}",
        f"# walkable: {WALKABLE}",
    ]
    lines += [f"# obstacle: {wkt}" for wkt in OBSTACLES]
    lines += [f"# x-smoke: {_box(*SMOKE)}", "tick,agent,x,y,action"]
    for tick, agents, xy, codes in rows:
        lines += [
            f"{tick},{i + 1},{x:.3f},{y:.3f},{ACTIONS[a]}"
            for i, (x, y), a in zip(agents, xy, codes, strict=True)
        ]
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(("\n".join(lines) + "\n").encode())
    os.replace(tmp, path)
    return path


if __name__ == "__main__":
    print(main())
