"""The default avatar: a clean human figure built for any skeleton, with skin weights.

The figure is a mannequin made of smooth closed parts (torso, neck, head, upper arms,
forearms, hands, thighs, shins, feet) placed on the skeleton's rest pose. Parts are found
from the skeleton's *shape*, not its joint names, so CMU, Mixamo-style and other humanoid
rigs all get a body: the highest leaf is the head, the path to it the spine, subtrees
branching from the spine's lowest quarter and reaching well below it are legs, long ones
branching from the rest are arms; on each limb the two longest consecutive bones after
the one leaving the spine are upper and lower limb. Toes give the forward
direction (a mirrored rig cannot be told apart otherwise). A skeleton that is not a
humanoid by these rules gets a capsule along every bone instead.

Skin weights are a smooth partition of unity *along* each part's bone chain: the joint
that drives the bone under a vertex gets weight 1, blended with the next bone's joint by
a smoothstep a little wider than the limb around each joint. Weights are >= 0, sum to 1
and never have more than 4 influences (in practice 2).

Conventions: metres (``scale`` metres per skeleton unit), the rest pose has identity
global rotations and its root at the origin; poses given to the skinning stage must use
the same units (multiply clip positions by ``Avatar.scale``). See docs/avatar.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.errors import MotionError, SceneError
from replay.motion import kinematics
from replay.motion.skeleton import Skeleton

PART_NAMES = (
    "torso",
    "neck",
    "head",
    "upper_arm",
    "forearm",
    "hand",
    "thigh",
    "shin",
    "foot",
    "bone",
    "hair",
    "pelvis",
)
MAX_INFLUENCES = 4
_REFERENCE_HEIGHT = 1.75  # metres; the part sizes below are for a figure this tall
# Radii in metres for the reference figure: (start, middle, end) of each limb bone.
_LIMB_RADII = {
    "thigh": (0.094, 0.082, 0.056),
    "shin": (0.054, 0.060, 0.036),
    "upper_arm": (0.050, 0.044, 0.037),
    "forearm": (0.038, 0.038, 0.027),
}
_TUBE_AROUND = 16


@dataclass(frozen=True, eq=False)
class Avatar:
    """A skinned mesh in its skeleton's rest pose.

    Attributes
    ----------
    skeleton : Skeleton
    vertices : ndarray, shape (V, 3)
        Rest-pose positions in metres (root joint at the origin).
    faces : ndarray of int32, shape (Fc, 3)
        Counter-clockwise seen from outside.
    normals : ndarray, shape (V, 3)
        Unit vertex normals.
    weights : ndarray of float32, shape (V, J)
        Dense skin weights, rows >= 0 summing to 1, at most 4 non-zero per row.
    joints, joint_weights : ndarray of int32 / float32, shape (V, 4)
        The same weights as (joint index, weight) pairs, heaviest first, zero-padded.
    bind_matrices : ndarray, shape (J, 4, 4)
        Inverse rest-pose global transforms (world to joint space).
    parts : ndarray of int8, shape (V,)
        Index into ``PART_NAMES`` per vertex (for colouring).
    scale : float
        Metres per skeleton unit used to build it.
    """

    skeleton: Skeleton
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    joint_weights: np.ndarray
    bind_matrices: np.ndarray
    parts: np.ndarray
    scale: float

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[0]


# ------------------------------------------------------------------ public entry
def default_avatar(skeleton: Skeleton, *, scale: float | None = None) -> Avatar:
    """Build the default figure for ``skeleton``.

    Parameters
    ----------
    skeleton : Skeleton
    scale : float, optional, keyword-only
        Metres per skeleton unit; by default detected from the rest height
        (:func:`replay.motion.kinematics.detect_units`: CMU files come out at 0.0564).

    Returns
    -------
    Avatar
    """
    scale = _scale(skeleton, scale)
    rig = _Rig(skeleton, scale)
    body = _humanoid(rig)
    pieces = _human_parts(rig, body) if body is not None else _bone_parts(rig, rig.segments)
    vertices, faces, parts, weights = _merge(pieces, len(skeleton))
    joints, joint_weights, dense = _influences(weights)
    bind = np.tile(np.eye(4), (len(skeleton), 1, 1))
    bind[:, :3, 3] = -rig.pos[: len(skeleton)]
    return Avatar(
        skeleton,
        vertices,
        faces,
        vertex_normals(vertices, faces),
        dense,
        joints,
        joint_weights,
        bind,
        parts,
        scale,
    )


def _scale(skeleton: Skeleton, scale) -> float:
    if len(skeleton) == 0:
        raise MotionError("cannot build an avatar for a skeleton without joints")
    height = kinematics.rest_height(skeleton)
    if scale is None:
        found = kinematics.detect_units(height)
        if found is None:
            raise SceneError(
                f"cannot tell the skeleton's units from its rest height "
                f"{height:.4g}; give the avatar a scale (metres per unit)"
            )
        return float(found[1])
    if not (np.isfinite(scale) and scale > 0):
        raise SceneError(
            f"avatar scale must be a positive number of metres per unit, got {scale!r}"
        )
    if height * scale <= 0:
        raise MotionError(
            "cannot build an avatar: every joint of the rest pose is at the same point"
        )
    return float(scale)


def vertex_normals(vertices, faces) -> np.ndarray:
    """Area-weighted unit vertex normals, shape (V, 3)."""
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def default_colors(
    avatar: Avatar,
    *,
    shirt=(70, 110, 180),
    trousers=(55, 60, 75),
    skin=(224, 182, 150),
    shoes=(40, 36, 34),
    hair=(62, 46, 36),
) -> np.ndarray:
    """Per-vertex RGBA colours, shape (V, 4) uint8: clothes by part."""
    by_part = {
        "torso": shirt,
        "upper_arm": shirt,
        "forearm": skin,
        "neck": skin,
        "head": skin,
        "hand": skin,
        "thigh": trousers,
        "shin": trousers,
        "foot": shoes,
        "bone": shirt,
        "hair": hair,
        "pelvis": trousers,
    }
    table = np.array([(*by_part[name], 255) for name in PART_NAMES], dtype=np.uint8)
    return table[avatar.parts]


# ------------------------------------------------------------------ skeleton analysis
class _Rig:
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
        self.children = [[] for _ in range(len(self.pos))]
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
class _Chain:
    """A polyline of bones (root first) with the joint driving each bone."""

    points: np.ndarray  # (n + 1, 3)
    drivers: np.ndarray  # (n,)
    nodes: list  # node at the end of each bone

    @classmethod
    def along(cls, rig: _Rig, path: list[int]) -> _Chain:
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

    def project(self, x) -> np.ndarray:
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


def _humanoid(rig: _Rig):
    """Head, spine, legs and arms of a humanoid rest pose, or None if it is not one."""
    leaves = rig.leaves(0)
    head = max(leaves, key=lambda n: rig.pos[n, 1])
    spine = rig.path(head)
    on_spine = set(spine)
    spine_chain = _Chain.along(rig, spine)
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
        or min(len(_Chain.along(rig, p).drivers) for p in legs + arms) < 3
    ):
        return None
    return _Body(rig, spine, legs, arms)


class _Body:
    """Body frame (x left, y up, z forward) and the humanoid's chains."""

    def __init__(self, rig, spine, legs, arms):
        up = rig.pos[spine[-1]] - rig.pos[0]
        self.up = up / np.linalg.norm(up)
        toes = sum((rig.pos[p[-1]] - rig.pos[p[-2]] for p in legs), np.zeros(3))
        forward = toes - self.up * (toes @ self.up)
        if np.linalg.norm(forward) < 1e-6 * rig.height:
            forward = np.array([0.0, 0.0, 1.0]) - self.up * self.up[2]
        self.forward = forward / np.linalg.norm(forward)
        self.left = np.cross(self.up, self.forward)
        self.spine = _Chain.along(rig, spine)
        self.legs = sorted((_Chain.along(rig, p) for p in legs), key=self._side)
        self.arms = sorted((_Chain.along(rig, p) for p in arms), key=self._side)

    def _side(self, chain: _Chain) -> float:
        return -float((chain.points[-1] - chain.points[0]) @ self.left)  # left first


def _limb(chain: _Chain) -> int:
    """Index of the upper limb bone: the first of the two longest consecutive bones.

    A limb chain starts on the spine, so its first bone always reaches out to the hip or
    shoulder (pelvis, clavicle) and is never the upper limb itself: CMU's clavicle is
    longer than the forearm.
    """
    pair = np.diff(chain.arc)[1:]
    return 1 + int(np.argmax(pair[:-1] + pair[1:]))


# ----------------------------------------------------------------- geometry builders
def _frame(axis, hint):
    """Unit (u, v) perpendicular to ``axis`` with u as close to ``hint`` as possible."""
    u = hint - axis * (hint @ axis)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def _loft(centres, u, v, half_u, half_v, start, end, *, around: int, power: float = 2.0):
    """Closed tube through rings (superellipse cross-sections) capped by two poles.

    ``centres`` (K, 3), ``u``/``v`` (3,) or (K, 3) with (u, v, start->end) right-handed,
    ``half_u``/``half_v`` (K,). Returns vertices (K * around + 2, 3) and faces.
    """
    theta = np.linspace(0.0, 2.0 * np.pi, around, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    cu = np.sign(c) * np.abs(c) ** (2.0 / power)
    sv = np.sign(s) * np.abs(s) ** (2.0 / power)
    u, v = np.broadcast_to(u, centres.shape), np.broadcast_to(v, centres.shape)
    rings = (
        centres[:, None]
        + (half_u[:, None] * cu)[..., None] * u[:, None]
        + (half_v[:, None] * sv)[..., None] * v[:, None]
    )
    verts = np.concatenate([rings.reshape(-1, 3), [start, end]])
    k = len(centres)
    i = np.arange(around)
    j = (i + 1) % around
    ring = np.arange(k - 1)[:, None] * around
    a, b = ring + i, ring + j  # this ring
    quads = np.stack([a, b, b + around, a, b + around, a + around], axis=-1).reshape(-1, 3)
    pole0, pole1 = k * around, k * around + 1
    cap0 = np.stack([np.full(around, pole0), j, i], axis=-1)
    cap1 = np.stack([np.full(around, pole1), (k - 1) * around + i, (k - 1) * around + j], -1)
    return verts, np.concatenate([quads, cap0, cap1]).astype(np.int32)


def _capsule(a, b, radii, hint, *, around=_TUBE_AROUND, cap_rings=3, body_rings=5):
    """Tapered capsule from ``a`` to ``b``; ``radii`` (start, middle, end) in metres."""
    axis = (b - a) / np.linalg.norm(b - a)
    u, v = _frame(axis, hint)
    phi = np.linspace(0.0, 0.5 * np.pi, cap_rings + 1)[1:]  # from the pole to the equator
    t = np.linspace(0.0, 1.0, body_rings)
    r_body = np.interp(t, [0.0, 0.35, 1.0], radii)
    length = np.linalg.norm(b - a)
    along = np.concatenate(
        [-radii[0] * np.cos(phi), t * length, length + radii[2] * np.cos(phi[::-1])]
    )
    r = np.concatenate([radii[0] * np.sin(phi), r_body, radii[2] * np.sin(phi[::-1])])
    centres = a + along[:, None] * axis
    return _loft(centres, u, v, r, r, a - radii[0] * axis, b + radii[2] * axis, around=around)


def _rounded(length_t, power: float):
    """1 across the middle of [0, 1], falling to 0 at both ends (rounded closures)."""
    return (1.0 - np.abs(2.0 * length_t - 1.0) ** power) ** (1.0 / power)


# ------------------------------------------------------------------ body parts
@dataclass
class _Piece:
    vertices: np.ndarray
    faces: np.ndarray
    part: str
    weights: np.ndarray  # (V, J)
    labels: np.ndarray | None = None  # per-vertex PART_NAMES indices, overriding part


def _weights(chain: _Chain, x, n_joints: int, widths, *, keep=None, lo=None, hi=None):
    """Smooth partition of unity along ``chain`` for points ``x``, shape (V, J).

    The driver of each bone owns its stretch of arc length; at each joint the owners
    cross-fade with a smoothstep ``widths`` (per joint, metres) wide on either side.
    ``keep`` (lo, hi) arc range: outside it the nearest inside owner is kept, so a part
    does not follow bones beyond it (a torso ignores the head); ``lo``/``hi`` name other
    owners for below/above the range (the hand beyond the wrist).
    """
    arc = chain.arc
    breaks, owners = arc[1:-1], list(chain.drivers)  # owners[i] holds [arc[i], arc[i+1])
    width = np.broadcast_to(np.asarray(widths, dtype=np.float64), breaks.shape)
    if keep is not None:
        inside = (breaks > keep[0]) & (breaks < keep[1])
        first = min(int(np.searchsorted(breaks, keep[0], side="right")), len(owners) - 1)
        owners = owners[first : first + int(inside.sum()) + 1]
        breaks, width = breaks[inside], width[inside]
        if lo is not None:
            breaks, width, owners = np.r_[keep[0], breaks], np.r_[lo[1], width], [lo[0], *owners]
        if hi is not None:
            breaks, width, owners = np.r_[breaks, keep[1]], np.r_[width, hi[1]], [*owners, hi[0]]
    # Keep neighbouring fades apart so that every weight stays >= 0.
    gaps = np.diff(np.r_[-np.inf, breaks, np.inf])
    width = np.maximum(np.minimum(width, 0.45 * np.minimum(gaps[:-1], gaps[1:])), 1e-9)
    s = chain.project(x)
    ramp = _smoothstep((s[:, None] - breaks + width) / (2.0 * width))  # (V, n)
    cdf = np.concatenate([np.ones((len(s), 1)), ramp, np.zeros((len(s), 1))], axis=1)
    out = np.zeros((len(s), n_joints))
    np.add.at(out.T, np.asarray(owners), (cdf[:, :-1] - cdf[:, 1:]).T)
    return out


def _joint_widths(n_bones: int, limb: int, default: float, at_joints) -> np.ndarray:
    """Fade widths per joint of a limb chain: ``at_joints`` for its hip/shoulder, knee/
    elbow and ankle/wrist (the joints before, inside and after bones limb, limb + 1)."""
    widths = np.full(n_bones - 1, default)
    for index, width in zip((limb - 1, limb, limb + 1), at_joints, strict=True):
        if 0 <= index < len(widths):
            widths[index] = width
    return widths


def _joint_at(rig: _Rig, chain: _Chain, bone: int) -> int:
    """The joint at the end of ``bone``: it rotates the hand or foot that starts there."""
    node = chain.nodes[bone]
    return node if node < rig.n_joints else int(chain.drivers[bone])


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _human_parts(rig: _Rig, body: _Body) -> list[_Piece]:
    k = rig.height / _REFERENCE_HEIGHT
    pieces = _torso_and_head(rig, body, k)
    for leg in body.legs:
        pieces += _leg(rig, body, leg, k)
    for arm in body.arms:
        pieces += _arm(rig, body, arm, k)
    covered = {n for chain in [body.spine, *body.legs, *body.arms] for n in chain.nodes}
    for chain in [*body.legs, *body.arms]:  # hands and feet cover fingers and toes
        covered |= set(rig.subtree(chain.nodes[_limb(chain) + 1]))
    extra = [(p, n) for p, n in rig.segments if n not in covered]
    return pieces + _bone_parts(rig, extra, radius_scale=0.6)


def _leg(rig, body, leg, k):
    i = _limb(leg)
    hip, knee, ankle = leg.points[i], leg.points[i + 1], leg.points[i + 2]
    radii = {name: np.array(r) * k for name, r in _LIMB_RADII.items()}
    widths = _joint_widths(
        len(leg.drivers),
        i,
        0.03 * k,
        (0.7 * radii["thigh"][0], 0.9 * radii["shin"][0], 0.8 * radii["shin"][2]),
    )
    # Beyond the ankle the joint there leads, never the toe bones ahead of it.
    tip = dict(
        keep=(-np.inf, leg.arc[i + 2] - rig.eps),
        hi=(_joint_at(rig, leg, i + 1), 0.8 * radii["shin"][2]),
    )
    out = []
    for name, a, b in (("thigh", hip, knee), ("shin", knee, ankle)):
        v, f = _capsule(a, b, radii[name], body.forward)
        out.append(_Piece(v, f, name, _weights(leg, v, rig.n_joints, widths, **tip)))
    v, f = _foot(body, leg, i + 2, k)
    # The whole foot, heel included, follows the joint at the ankle; toes may bend.
    out.append(
        _Piece(
            v,
            f,
            "foot",
            _weights(
                leg,
                v,
                rig.n_joints,
                widths,
                keep=(leg.arc[i + 2], np.inf),
                lo=(_joint_at(rig, leg, i + 1), 1e-9),
            ),
        )
    )
    return out


def _foot(body, leg, ankle_index, k):
    ankle = leg.points[ankle_index]
    rel = leg.points[ankle_index:] - ankle
    ahead = rel @ body.forward
    sole = float((leg.points[ankle_index:] @ body.up).min()) - 0.012 * k
    heel_back, tip = 0.055 * k, max(float(ahead.max()) + 0.012 * k, 0.16 * k)
    length = heel_back + tip
    t = np.linspace(0.0, 1.0, 14)[1:-1]
    rise = ankle @ body.up - sole
    t_ankle = heel_back / length
    height = np.interp(
        t,
        [0.0, t_ankle, t_ankle + 0.3 * (1 - t_ankle), 1.0],
        [0.75 * rise, 1.15 * rise, 0.6 * rise, 0.35 * rise],
    )
    half_w = 0.046 * k * np.interp(t, [0.0, 0.3, 0.7, 1.0], [0.72, 0.82, 1.0, 0.85])
    close = _rounded(t, 4.0)
    floor_point = ankle - body.up * (ankle @ body.up - sole)
    base = floor_point + (t * length - heel_back)[:, None] * body.forward
    half_h = 0.5 * height * np.sqrt(close)
    centres = base + half_h[:, None] * body.up
    start = floor_point - heel_back * body.forward + 0.35 * rise * body.up
    end = floor_point + tip * body.forward + 0.15 * rise * body.up
    return _loft(
        centres,
        body.left,
        np.cross(body.forward, body.left),
        half_w * close,
        half_h,
        start,
        end,
        around=20,
        power=3.0,
    )


def _arm(rig, body, arm, k):
    i = _limb(arm)
    shoulder, elbow, wrist = arm.points[i], arm.points[i + 1], arm.points[i + 2]
    radii = {name: np.array(r) * k for name, r in _LIMB_RADII.items()}
    widths = _joint_widths(
        len(arm.drivers),
        i,
        0.02 * k,
        (0.8 * radii["upper_arm"][0], 0.9 * radii["forearm"][0], 0.6 * radii["forearm"][2]),
    )
    tip = dict(
        keep=(-np.inf, arm.arc[i + 2] - rig.eps),
        hi=(_joint_at(rig, arm, i + 1), 0.5 * radii["forearm"][2]),
    )
    out = []
    for name, a, b in (("upper_arm", shoulder, elbow), ("forearm", elbow, wrist)):
        v, f = _capsule(a, b, radii[name], body.forward)
        out.append(_Piece(v, f, name, _weights(arm, v, rig.n_joints, widths, **tip)))
    v, f = _hand(body, arm, i + 2, k)
    out.append(_Piece(v, f, "hand", _weights(arm, v, rig.n_joints, widths, **tip)))
    return out


def _hand(body, arm, wrist_index, k):
    wrist = arm.points[wrist_index]
    reach = arm.points[-1] - wrist
    if np.linalg.norm(reach) < 0.02 * k:
        reach = wrist - arm.points[wrist_index - 1]
    axis = reach / np.linalg.norm(reach)
    u, v = _frame(axis, body.forward)  # palm width across the forward direction
    length = 0.19 * k
    t = np.linspace(0.0, 1.0, 12)[1:-1]
    close = _rounded(t, 3.0)
    half_w = 0.044 * k * np.interp(t, [0.0, 0.25, 0.55, 1.0], [0.62, 0.95, 1.0, 0.8]) * close
    half_t = 0.021 * k * np.interp(t, [0.0, 0.4, 1.0], [1.0, 0.95, 0.6]) * close
    start = wrist - 0.01 * k * axis
    centres = start + (t * length)[:, None] * axis
    return _loft(centres, u, v, half_w, half_t, start, start + length * axis, around=16, power=2.4)


def _torso_and_head(rig, body, k):
    spine, up = body.spine, body.up
    hips = np.array([leg.points[_limb(leg)] for leg in body.legs])
    shoulders = np.array([arm.points[_limb(arm)] for arm in body.arms])
    y_hip = float((hips @ up).mean())
    y_sh = float((shoulders @ up).mean())
    r_thigh, r_arm = _LIMB_RADII["thigh"][0] * k, _LIMB_RADII["upper_arm"][0] * k
    hip_w = 0.5 * float(np.ptp(hips @ body.left)) + 0.8 * r_thigh
    sh_w = 0.5 * float(np.ptp(shoulders @ body.left)) - 0.1 * r_arm
    y0 = float(rig.pos[0] @ up)
    # (height, half width, half depth) down to up: crotch, hip joints, pelvis top, waist,
    # chest, armpits, shoulder tops, base of the neck.
    ys = np.array(
        [
            y_hip - 1.0 * r_thigh,
            y_hip,
            y0 + 0.12 * (y_sh - y0),
            y0 + 0.45 * (y_sh - y0),
            y0 + 0.78 * (y_sh - y0),
            y_sh - 0.35 * r_arm,
            y_sh + 0.7 * r_arm,
            y_sh + 1.2 * r_arm,
        ]
    )
    # The shoulder line reaches out over the top of the upper arm (the deltoid).
    hw = np.array(
        [
            0.42 * hip_w,
            0.98 * hip_w,
            0.95 * hip_w,
            0.74 * max(hip_w, sh_w),
            0.9 * sh_w,
            sh_w,
            sh_w - 0.3 * r_arm,
            0.34 * sh_w,
        ]
    )
    hd = k * np.array([0.075, 0.105, 0.1, 0.092, 0.115, 0.095, 0.07, 0.05])
    y = np.linspace(ys[0], ys[-1], 18)
    centres = _spine_at(spine, y, up)
    v, f = _loft(
        centres,
        body.left,
        np.cross(up, body.left),
        np.interp(y, ys, hw),
        np.interp(y, ys, hd),
        centres[0] - 0.02 * k * up,
        centres[-1] + 0.01 * k * up,
        around=28,
        power=2.6,
    )
    # The torso follows the spine up to the neck base (where the arms branch), not the neck.
    s_top = float(spine.project(np.array([arm.points[0] for arm in body.arms])).min()) - rig.eps
    widths = 0.06 * k
    # Trousers come up to the top of the pelvis; below the spine's first joint (the
    # pelvis) the root joint leads.
    labels = np.where(v @ up < ys[2], PART_NAMES.index("pelvis"), PART_NAMES.index("torso"))
    torso = _Piece(
        v,
        f,
        "torso",
        _weights(spine, v, rig.n_joints, widths, keep=(0.0, s_top), lo=(0, widths)),
        labels,
    )
    return [torso, *_neck_and_head(rig, body, k, y_sh, r_arm)]


def _spine_at(spine: _Chain, y, up):
    """Points on the spine polyline at heights ``y`` (clamped to its ends), (K, 3)."""
    h = spine.points @ up
    order = np.argsort(h)
    pts = np.stack([np.interp(y, h[order], spine.points[order, d]) for d in range(3)], -1)
    return pts + (y - pts @ up)[:, None] * up


def _neck_and_head(rig, body, k, y_sh, r_arm):
    spine, up, fwd = body.spine, body.up, body.forward
    top = spine.points[-1]
    half_h = 0.066 * rig.height  # a head is about 1/7.5 of a body
    leaf = body.spine.nodes[-1]
    # The head is rigid on the joint under it: the head-top bone's driver, or, when the
    # top leaf is too low to be the crown (a head joint without a head-top End Site),
    # that leaf joint itself with the crown put above it.
    head_driver = spine.drivers[-1]
    if float(top @ up) < y_sh + 2.2 * half_h:
        top = top + up * (y_sh + 2.2 * half_h - float(top @ up))
        head_driver = leaf if leaf < rig.n_joints else head_driver
    centre = top - half_h * up + 0.012 * k * fwd
    chin = centre - 0.7 * half_h * up
    s_chin = float(spine.project(chin[None])[0])
    widths = 0.04 * k
    t = np.linspace(0.0, 1.0, 16)[1:-1]
    phi = np.pi * t
    centres = centre + (-np.cos(phi) * half_h)[:, None] * up
    jaw = np.interp(t, [0.0, 0.3, 1.0], [0.8, 1.0, 1.0])
    v, f = _loft(
        centres,
        body.left,
        np.cross(up, body.left),
        0.074 * k * np.sin(phi) * jaw,
        0.094 * k * np.sin(phi),
        centre - half_h * up,
        centre + half_h * up,
        around=22,
    )
    # Hair: over the crown, down to the hairline in front and the nape behind.
    d = v - centre
    hairline = half_h * np.interp(
        d @ fwd / (0.094 * k), [-1.0, -0.2, 0.4, 1.0], [-0.45, -0.3, 0.3, 0.42]
    )
    labels = np.where(d @ up > hairline, PART_NAMES.index("hair"), PART_NAMES.index("head"))
    head = _Piece(
        v,
        f,
        "head",
        _weights(spine, v, rig.n_joints, widths, keep=(-np.inf, s_chin), hi=(head_driver, widths)),
        labels,
    )
    # A nose shows which way the figure faces.
    tip = centre + 0.09 * k * fwd - 0.12 * half_h * up
    nose = _capsule(
        tip - 0.018 * k * up + 0.004 * k * fwd,
        tip + 0.012 * k * up - 0.006 * k * fwd,
        np.array([0.011, 0.01, 0.007]) * k,
        body.left,
        around=10,
        cap_rings=2,
        body_rings=3,
    )
    base = _spine_at(spine, np.array([y_sh - r_arm]), up)[0]
    neck = _capsule(
        base,
        chin + 0.3 * half_h * up,
        np.array([0.058, 0.05, 0.05]) * k,
        fwd,
        around=14,
        cap_rings=2,
        body_rings=4,
    )
    return [head] + [
        _Piece(
            nv,
            nf,
            name,
            _weights(
                spine, nv, rig.n_joints, widths, keep=(-np.inf, s_chin), hi=(head_driver, widths)
            ),
        )
        for name, (nv, nf) in (("head", nose), ("neck", neck))
    ]


def _bone_parts(rig: _Rig, segments, *, radius_scale: float = 1.0) -> list[_Piece]:
    """A capsule along each (parent, node) bone, weighted to it and its neighbours."""
    out = []
    for parent, node in segments:
        a, b = rig.pos[parent], rig.pos[node]
        length = np.linalg.norm(b - a)
        r = radius_scale * np.clip(0.16 * length, 0.008 * rig.height, 0.05 * rig.height)
        v, f = _capsule(
            a,
            b,
            np.array([r, 0.9 * r, 0.8 * r]),
            np.array([0.0, 0.0, 1.0]),
            around=12,
            cap_rings=2,
            body_rings=3,
        )
        after = node if node < rig.n_joints else parent
        # Before the bone its parent bone's joint leads, after it the node's own joint.
        chain = _Chain(
            np.stack([2 * a - b, a, b, 2 * b - a]),
            np.array([rig.incoming(parent), parent, after]),
            [parent, node, -1],
        )
        out.append(_Piece(v, f, "bone", _weights(chain, v, rig.n_joints, 0.8 * r)))
    return out


# ------------------------------------------------------------------ assembly
def _merge(pieces: list[_Piece], n_joints: int):
    if not pieces:
        raise MotionError("cannot build an avatar: the skeleton has no bone longer than zero")
    offsets = np.cumsum([0] + [len(p.vertices) for p in pieces])
    vertices = np.concatenate([p.vertices for p in pieces])
    faces = np.concatenate([p.faces + o for p, o in zip(pieces, offsets, strict=False)])
    parts = np.concatenate(
        [
            np.full(len(p.vertices), PART_NAMES.index(p.part), np.int8)
            if p.labels is None
            else p.labels.astype(np.int8)
            for p in pieces
        ]
    )
    weights = np.concatenate([p.weights for p in pieces]).reshape(-1, n_joints)
    return vertices, faces.astype(np.int32), parts, weights


def _influences(weights):
    """Top ``MAX_INFLUENCES`` weights per vertex, renormalised: (joints, weights, dense)."""
    w = np.where(weights > 1e-6, weights, 0.0)
    top = np.argsort(-w, axis=1, kind="stable")[:, :MAX_INFLUENCES]
    tw = np.take_along_axis(w, top, axis=1)
    tw /= tw.sum(axis=1, keepdims=True)
    dense = np.zeros_like(w)
    np.put_along_axis(dense, top, tw, axis=1)
    return top.astype(np.int32), tw.astype(np.float32), dense.astype(np.float32)
