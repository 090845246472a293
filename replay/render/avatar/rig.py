"""Skeleton analysis for the default avatar: the rest pose in metres, bone chains, and
the humanoid's head, spine, legs and arms found from the skeleton's shape (see the
package docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.motion import kinematics
from replay.motion.skeleton import Skeleton


class Rig:
    """Rest pose in metres with End Sites as extra leaf nodes, and its bone segments."""

    def __init__(self, skeleton: Skeleton, scale: float):
        j = len(skeleton)
        self.n_joints = j
        self.pos = kinematics.rest_positions(skeleton) * scale  # (J + E, 3)
        self.parents = np.concatenate(
            [skeleton.parents, [p for p, _ in skeleton.end_sites]]
        ).astype(np.int64)
        self.height = kinematics.rest_height(skeleton) * scale
        self.eps = 1e-4 * self.height
        length = np.linalg.norm(self.pos[1:] - self.pos[self.parents[1:]], axis=1)
        nodes = np.flatnonzero(length > self.eps) + 1
        # A segment runs parent -> node and is moved by the parent joint (the driver).
        self.segments = [(int(self.parents[n]), int(n)) for n in nodes]
        self.children: list[list[int]] = [[] for _ in range(len(self.pos))]
        for n in range(1, len(self.pos)):
            self.children[self.parents[n]].append(n)

    def path(self, node: int) -> list[int]:
        """Nodes from the root to ``node``."""
        out = [node]
        while self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return out[::-1]

    def incoming(self, node: int) -> int:
        """The joint driving the bone that arrives at ``node``'s position (root: itself)."""
        while self.parents[node] >= 0:
            if np.linalg.norm(self.pos[node] - self.pos[self.parents[node]]) > self.eps:
                return int(self.parents[node])
            node = int(self.parents[node])
        return node

    def subtree(self, root: int) -> list[int]:
        stack, out = [root], []
        while stack:
            out.append(stack.pop())
            stack.extend(self.children[out[-1]])
        return out

    def leaves(self, root: int) -> list[int]:
        stack, out = [root], []
        while stack:
            n = stack.pop()
            out.extend([n] if not self.children[n] else [])
            stack.extend(self.children[n])
        return out


@dataclass
class Chain:
    """A polyline of bones (root first) with the joint driving each bone."""

    points: np.ndarray  # (n + 1, 3)
    drivers: np.ndarray  # (n,)
    nodes: list  # node at the end of each bone

    @classmethod
    def along(cls, rig: Rig, path: list[int]) -> Chain:
        keep = [
            i
            for i in range(1, len(path))
            if np.linalg.norm(rig.pos[path[i]] - rig.pos[path[i - 1]]) > rig.eps
        ]
        points = rig.pos[[path[0]] + [path[i] for i in keep]]
        return cls(points, np.array([rig.parents[path[i]] for i in keep]), [path[i] for i in keep])

    @property
    def arc(self) -> np.ndarray:
        """Arc length at each point, shape (n + 1,)."""
        return np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))]
        )

    def project(self, x: np.ndarray) -> np.ndarray:
        """Arc length of the nearest chain point to each of ``x`` (V, 3), shape (V,).

        Beyond the first and last points the line is extended, so the arc goes negative
        below the chain's start and past its length beyond its end.
        """
        a, b = self.points[:-1], self.points[1:]
        d = b - a
        length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
        t = np.einsum("vij,ij->vi", x[:, None] - a, d) / length2  # (V, n)
        lo = np.where(np.arange(len(d)) == 0, -np.inf, 0.0)
        hi = np.where(np.arange(len(d)) == len(d) - 1, np.inf, 1.0)
        t_near = np.clip(t, lo, hi)
        dist = np.linalg.norm(x[:, None] - (a + t_near[..., None] * d), axis=-1)
        k = np.argmin(dist, axis=1)
        rows = np.arange(len(x))
        return self.arc[k] + t_near[rows, k] * np.sqrt(length2[k])


def humanoid(rig: Rig) -> Body | None:
    """Head, spine, legs and arms of a humanoid rest pose, or None if it is not one."""
    leaves = rig.leaves(0)
    head = max(leaves, key=lambda n: rig.pos[n, 1])
    spine = rig.path(head)
    on_spine = set(spine)
    spine_chain = Chain.along(rig, spine)
    if len(spine_chain.drivers) < 2:
        return None
    legs, arms = [], []
    for i, node in enumerate(spine):
        upper = spine_chain.project(rig.pos[[node]])[0] > 0.25 * spine_chain.arc[-1]
        for child in rig.children[node]:
            if child in on_spine:
                continue
            end = max(rig.leaves(child), key=lambda n: np.linalg.norm(rig.pos[n] - rig.pos[node]))
            # Legs branch low on the spine and reach well below it (arms may hang as low
            # in an arms-down rest pose, but branch from the chest).
            if not upper and rig.pos[end, 1] < rig.pos[node, 1] - 0.3 * rig.height:
                legs.append(rig.path(end)[i:])
            elif upper and np.linalg.norm(rig.pos[end] - rig.pos[node]) > 0.2 * rig.height:
                arms.append(rig.path(end)[i:])  # short ones are eyes, a jaw, a prop
    # Limbs need a bone out from the spine, an upper and a lower limb bone.
    if (
        len(legs) != 2
        or len(arms) != 2
        or min(len(Chain.along(rig, p).drivers) for p in legs + arms) < 3
    ):
        return None
    return Body(rig, spine, legs, arms)


class Body:
    """Body frame (x left, y up, z forward) and the humanoid's chains."""

    def __init__(self, rig: Rig, spine: list[int], legs: list[list[int]], arms: list[list[int]]):
        up = rig.pos[spine[-1]] - rig.pos[0]
        self.up = up / np.linalg.norm(up)
        toes = sum((rig.pos[p[-1]] - rig.pos[p[-2]] for p in legs), np.zeros(3))
        forward = toes - self.up * (toes @ self.up)
        if np.linalg.norm(forward) < 1e-6 * rig.height:
            forward = np.array([0.0, 0.0, 1.0]) - self.up * self.up[2]
        self.forward = forward / np.linalg.norm(forward)
        self.left = np.cross(self.up, self.forward)
        self.spine = Chain.along(rig, spine)
        self.legs = sorted((Chain.along(rig, p) for p in legs), key=self._side)
        self.arms = sorted((Chain.along(rig, p) for p in arms), key=self._side)

    def _side(self, chain: Chain) -> float:
        return -float((chain.points[-1] - chain.points[0]) @ self.left)  # left first


def upper_limb_bone(chain: Chain) -> int:
    """Index of the upper limb bone: the first of the two longest consecutive bones.

    A limb chain starts on the spine, so its first bone always reaches out to the hip or
    shoulder (pelvis, clavicle) and is never the upper limb itself: CMU's clavicle is
    longer than the forearm.
    """
    pair = np.diff(chain.arc)[1:]
    return 1 + int(np.argmax(pair[:-1] + pair[1:]))
