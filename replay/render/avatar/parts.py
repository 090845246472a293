"""Body parts of the default avatar on a humanoid rig, and a capsule per bone for the
rest, each with its skin weights: a smooth partition of unity along the part's bone
chain (see the package docstring)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from replay.motion.curves import smoothstep
from replay.render.avatar.mesh import capsule, frame, loft, rounded
from replay.render.avatar.proportions import LIMB_RADII_M, PART_NAMES, REFERENCE_HEIGHT_M
from replay.render.avatar.rig import Body, Chain, Rig, upper_limb_bone


@dataclass
class Piece:
    vertices: np.ndarray
    faces: np.ndarray
    part: str
    weights: np.ndarray  # (V, J)
    labels: np.ndarray | None = None  # per-vertex PART_NAMES indices, overriding part


def _weights(chain: Chain, x, n_joints: int, widths, *, keep=None, lo=None, hi=None):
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
    ramp = smoothstep((s[:, None] - breaks + width) / (2.0 * width))  # (V, n)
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


def _joint_at(rig: Rig, chain: Chain, bone: int) -> int:
    """The joint at the end of ``bone``: it rotates the hand or foot that starts there."""
    node = chain.nodes[bone]
    return node if node < rig.n_joints else int(chain.drivers[bone])


def human_parts(rig: Rig, body: Body) -> list[Piece]:
    k = rig.height / REFERENCE_HEIGHT_M
    pieces = _torso_and_head(rig, body, k)
    for leg in body.legs:
        pieces += _leg(rig, body, leg, k)
    for arm in body.arms:
        pieces += _arm(rig, body, arm, k)
    covered = {n for chain in [body.spine, *body.legs, *body.arms] for n in chain.nodes}
    for chain in [*body.legs, *body.arms]:  # hands and feet cover fingers and toes
        covered |= set(rig.subtree(chain.nodes[upper_limb_bone(chain) + 1]))
    extra = [(p, n) for p, n in rig.segments if n not in covered]
    return pieces + bone_parts(rig, extra, radius_scale=0.6)


def _leg(rig, body, leg, k):
    i = upper_limb_bone(leg)
    hip, knee, ankle = leg.points[i], leg.points[i + 1], leg.points[i + 2]
    radii = {name: np.array(r) * k for name, r in LIMB_RADII_M.items()}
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
        v, f = capsule(a, b, radii[name], body.forward)
        out.append(Piece(v, f, name, _weights(leg, v, rig.n_joints, widths, **tip)))
    v, f = _foot(body, leg, i + 2, k)
    # The whole foot, heel included, follows the joint at the ankle; toes may bend.
    out.append(
        Piece(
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
    close = rounded(t, 4.0)
    floor_point = ankle - body.up * (ankle @ body.up - sole)
    base = floor_point + (t * length - heel_back)[:, None] * body.forward
    half_h = 0.5 * height * np.sqrt(close)
    centres = base + half_h[:, None] * body.up
    start = floor_point - heel_back * body.forward + 0.35 * rise * body.up
    end = floor_point + tip * body.forward + 0.15 * rise * body.up
    return loft(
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
    i = upper_limb_bone(arm)
    shoulder, elbow, wrist = arm.points[i], arm.points[i + 1], arm.points[i + 2]
    radii = {name: np.array(r) * k for name, r in LIMB_RADII_M.items()}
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
        v, f = capsule(a, b, radii[name], body.forward)
        out.append(Piece(v, f, name, _weights(arm, v, rig.n_joints, widths, **tip)))
    v, f = _hand(body, arm, i + 2, k)
    out.append(Piece(v, f, "hand", _weights(arm, v, rig.n_joints, widths, **tip)))
    return out


def _hand(body, arm, wrist_index, k):
    wrist = arm.points[wrist_index]
    reach = arm.points[-1] - wrist
    if np.linalg.norm(reach) < 0.02 * k:
        reach = wrist - arm.points[wrist_index - 1]
    axis = reach / np.linalg.norm(reach)
    u, v = frame(axis, body.forward)  # palm width across the forward direction
    length = 0.19 * k
    t = np.linspace(0.0, 1.0, 12)[1:-1]
    close = rounded(t, 3.0)
    half_w = 0.044 * k * np.interp(t, [0.0, 0.25, 0.55, 1.0], [0.62, 0.95, 1.0, 0.8]) * close
    half_t = 0.021 * k * np.interp(t, [0.0, 0.4, 1.0], [1.0, 0.95, 0.6]) * close
    start = wrist - 0.01 * k * axis
    centres = start + (t * length)[:, None] * axis
    return loft(centres, u, v, half_w, half_t, start, start + length * axis, around=16, power=2.4)


def _torso_and_head(rig, body, k):
    spine, up = body.spine, body.up
    hips = np.array([leg.points[upper_limb_bone(leg)] for leg in body.legs])
    shoulders = np.array([arm.points[upper_limb_bone(arm)] for arm in body.arms])
    y_hip = float((hips @ up).mean())
    y_sh = float((shoulders @ up).mean())
    r_thigh, r_arm = LIMB_RADII_M["thigh"][0] * k, LIMB_RADII_M["upper_arm"][0] * k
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
    v, f = loft(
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
    torso = Piece(
        v,
        f,
        "torso",
        _weights(spine, v, rig.n_joints, widths, keep=(0.0, s_top), lo=(0, widths)),
        labels,
    )
    return [torso, *_neck_and_head(rig, body, k, y_sh, r_arm)]


def _spine_at(spine: Chain, y, up):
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
    v, f = loft(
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
    head = Piece(
        v,
        f,
        "head",
        _weights(spine, v, rig.n_joints, widths, keep=(-np.inf, s_chin), hi=(head_driver, widths)),
        labels,
    )
    # A nose shows which way the figure faces.
    tip = centre + 0.09 * k * fwd - 0.12 * half_h * up
    nose = capsule(
        tip - 0.018 * k * up + 0.004 * k * fwd,
        tip + 0.012 * k * up - 0.006 * k * fwd,
        np.array([0.011, 0.01, 0.007]) * k,
        body.left,
        around=10,
        cap_rings=2,
        body_rings=3,
    )
    base = _spine_at(spine, np.array([y_sh - r_arm]), up)[0]
    neck = capsule(
        base,
        chin + 0.3 * half_h * up,
        np.array([0.058, 0.05, 0.05]) * k,
        fwd,
        around=14,
        cap_rings=2,
        body_rings=4,
    )
    return [head] + [
        Piece(
            nv,
            nf,
            name,
            _weights(
                spine, nv, rig.n_joints, widths, keep=(-np.inf, s_chin), hi=(head_driver, widths)
            ),
        )
        for name, (nv, nf) in (("head", nose), ("neck", neck))
    ]


def bone_parts(
    rig: Rig, segments: Sequence[tuple[int, int]], *, radius_scale: float = 1.0
) -> list[Piece]:
    """A capsule along each (parent, node) bone, weighted to it and its neighbours."""
    out = []
    for parent, node in segments:
        a, b = rig.pos[parent], rig.pos[node]
        length = np.linalg.norm(b - a)
        r = radius_scale * np.clip(0.16 * length, 0.008 * rig.height, 0.05 * rig.height)
        v, f = capsule(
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
        chain = Chain(
            np.stack([2 * a - b, a, b, 2 * b - a]),
            np.array([rig.incoming(parent), parent, after]),
            [parent, node, -1],
        )
        out.append(Piece(v, f, "bone", _weights(chain, v, rig.n_joints, 0.8 * r)))
    return out
