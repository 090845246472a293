"""Regenerate the three example logs beside this script (deterministic).

    python scenes/examples/make_examples.py

Each is a tiny evacuation written the way a model author would write one: plain
``print``-style lines, no replay import. They illustrate the format documented in
``docs/log-format.md``:

- ``grid.rlog``: a cellular model on 0.4 m cells, two rooms joined by a door, walls and
  an exit in the header; agents step one cell a tick toward the exit, ``wait`` when the
  next cell is taken and ``crawl`` through a smoke zone near the exit.
- ``network.rlog``: rooms, doors and a stair over two levels; agents at nodes or along
  edges with a fraction.
- ``continuous.rlog``: positions in metres without actions (replay derives idle / walk /
  run from speed), a walkable polygon and an obstacle; one agent stands in a queue and
  wobbles by a few centimetres, as JuPedSim agents do.
"""

from __future__ import annotations

from collections import deque
from itertools import pairwise
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

# Grid: 16 x 10 cells. '#' wall, 'E' exit, '.' floor; row 0 is the bottom line.
PLAN = [
    "################",
    "#......#.......E",
    "#......#.......E",
    "#..............#",
    "#......#.......#",
    "#......#.......#",
    "#......#.......#",
    "#......#.......#",
    "#......#.......#",
    "################",
][::-1]
SMOKE_FROM_COL = 12  # agents crawl from this column on
# A crawler holds its cell this many ticks per step: 0.4 m per 0.9 s is 0.44 m/s, within
# the 0.3-0.5 m/s people crawl at (a step every tick would be 1.33 m/s).
CRAWL_TICKS = 3


def _distance_field(blocked, exits):
    """Steps to the nearest exit for every free cell (breadth-first search)."""
    rows, cols = blocked.shape
    dist = np.full((rows, cols), np.iinfo(np.int32).max, dtype=np.int64)
    queue = deque()
    for c, r in exits:
        dist[r, c] = 0
        queue.append((c, r))
    while queue:
        c, r = queue.popleft()
        for dc, dr in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nc, nr = c + dc, r + dr
            if (
                0 <= nc < cols
                and 0 <= nr < rows
                and not blocked[nr, nc]
                and dist[nr, nc] > dist[r, c] + 1
            ):
                dist[nr, nc] = dist[r, c] + 1
                queue.append((nc, nr))
    return dist


def grid_example(path: Path) -> None:
    blocked = np.array([[ch == "#" for ch in line] for line in PLAN])
    exits = [(c, r) for r, line in enumerate(PLAN) for c, ch in enumerate(line) if ch == "E"]
    dist = _distance_field(blocked, exits)
    rng = np.random.default_rng(7)
    free = [(c, r) for r in range(1, 9) for c in range(1, 7)]
    agents = {i + 1: free[k] for i, k in enumerate(rng.choice(len(free), 12, replace=False))}
    stepped = dict.fromkeys(agents, -CRAWL_TICKS)  # tick of each agent's last step
    lines = [
        "# replay-log 1",
        "## example: a cellular evacuation model",
        "# space: grid",
        "# tick: 0.3",
        "# cell: 0.4",
        "# origin: 0 0",
        "# grid: 16 10",
    ]
    for r, line in enumerate(PLAN):  # one '# blocked: C0 R C1 R' line per run of wall
        c = 0
        while c < len(line):
            if line[c] == "#":
                end = c
                while end + 1 < len(line) and line[end + 1] == "#":
                    end += 1
                lines.append(f"# blocked: {c} {r}" + (f" {end} {r}" if end > c else ""))
                c = end
            c += 1
    lines += [f"# exit: {c} {r}" for c, r in exits]
    lines.append("tick,agent,col,row,action")
    for tick in range(80):
        taken = set(agents.values())
        for agent in sorted(agents):
            c, r = agents[agent]
            if (c, r) in exits:
                del agents[agent]
                continue
            steps = [(c + dc, r + dr) for dc, dr in ((1, 0), (0, 1), (0, -1), (-1, 0))]
            best = min(steps, key=lambda cr: dist[cr[1], cr[0]])
            crawl = c >= SMOKE_FROM_COL
            action = "crawl" if crawl else "walk"
            if best in taken or (crawl and tick - stepped[agent] < CRAWL_TICKS):
                action = "crawl" if crawl else "wait"
            else:
                taken.discard((c, r))
                taken.add(best)
                c, r = agents[agent] = best
                stepped[agent] = tick
            lines.append(f"{tick},{agent},{c},{r},{action}")
        if not agents:
            break
    path.write_text("\n".join(lines) + "\n")


NODES = [  # id, x, y, level, kind
    ("office1", 2.0, 8.0, 1, "room"),
    ("office2", 8.0, 8.0, 1, "room"),
    ("corridor1", 5.0, 5.0, 1, "corridor"),
    ("stair_top", 10.0, 5.0, 1, "stair"),
    ("stair_bottom", 10.0, 1.0, 0, "stair"),
    ("hall", 5.0, 1.0, 0, "room"),
    ("exit", 0.0, 1.0, 0, "door"),
]
EDGES = [
    ("office1", "corridor1"),
    ("office2", "corridor1"),
    ("corridor1", "stair_top"),
    ("stair_top", "stair_bottom"),
    ("stair_bottom", "hall"),
    ("hall", "exit"),
]


def network_example(path: Path) -> None:
    xy = {n: np.array([x, y]) for n, x, y, _, _ in NODES}
    routes = {
        1: ["office1", "corridor1", "stair_top", "stair_bottom", "hall", "exit"],
        2: ["office2", "corridor1", "stair_top", "stair_bottom", "hall", "exit"],
        3: ["office2", "corridor1", "stair_top", "stair_bottom", "hall", "exit"],
    }
    speed = {1: 1.3, 2: 1.2, 3: 2.6}  # m/s; agent 3 runs
    start = {1: 0, 2: 2, 3: 6}  # ticks waited in the room before leaving
    lines = [
        "# replay-log 1",
        "## example: a network (node graph) evacuation model",
        "# space: network",
        "# tick: 0.5",
    ]
    lines += [f"# node: {n} {x} {y} {level} {kind}" for n, x, y, level, kind in NODES]
    lines += [f"# edge: {a} {b}" for a, b in EDGES]
    lines.append("tick,agent,node,to,fraction,action")
    for tick in range(40):
        for agent, route in routes.items():
            travelled = max(0, tick - start[agent]) * 0.5 * speed[agent]
            lengths = [np.linalg.norm(xy[b] - xy[a]) for a, b in pairwise(route)]
            if travelled >= sum(lengths):
                continue  # out of the building
            leg = int(np.searchsorted(np.cumsum(lengths), travelled, side="right"))
            frac = (travelled - sum(lengths[:leg])) / lengths[leg]
            action = "wait" if tick < start[agent] else ("run" if speed[agent] > 2 else "walk")
            if route[leg].startswith("stair") and route[leg + 1].startswith("stair"):
                action = "stairs_down" if action == "walk" else action
            if frac == 0:
                lines.append(f"{tick},{agent},{route[leg]},,,{action}")
            else:
                lines.append(f"{tick},{agent},{route[leg]},{route[leg + 1]},{frac:.3f},{action}")
    path.write_text("\n".join(lines) + "\n")


def continuous_example(path: Path) -> None:
    rng = np.random.default_rng(3)
    starts = np.array([[1.0, 1.0], [1.0, 3.0], [1.0, 5.0], [2.5, 2.0], [2.5, 4.0]])
    speeds = np.array([1.3, 1.1, 1.4, 3.0, 1.2])
    door = np.array([10.0, 3.0])
    lines = [
        "# replay-log 1",
        "## example: continuous space, no actions (derived by replay)",
        "# space: continuous",
        "# tick: 0.1",
        "# walkable: POLYGON ((0 0, 10 0, 10 2.5, 11 2.5, 11 3.5, 10 3.5, 10 6, 0 6, 0 0))",
        "# obstacle: POLYGON ((5 4.4, 5.6 4.4, 5.6 5.2, 5 5.2, 5 4.4))",
        "tick,agent,x,y",
    ]
    pos = starts.copy()
    for tick in range(120):
        for agent in range(len(starts)):
            if pos[agent, 0] >= 10.9:
                continue  # through the door
            if agent == 4 and tick < 60:  # queueing: stands still, wobbling 1-4 cm
                x, y = pos[agent] + rng.uniform(-0.04, 0.04, 2)
            else:
                step = speeds[agent] * 0.1
                heading = door - pos[agent] if pos[agent, 0] < door[0] else np.array([1.0, 0])
                pos[agent] += heading / max(np.linalg.norm(heading), 1e-9) * step
                x, y = pos[agent]
            lines.append(f"{tick},{agent + 1},{x:.3f},{y:.3f}")
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    grid_example(HERE / "grid.rlog")
    network_example(HERE / "network.rlog")
    continuous_example(HERE / "continuous.rlog")
