"""Generate the project's default basic motions (``assets/motions/*.bvh``).

Run ``.venv/bin/python assets/motions/generate.py``: it rewrites every clip, byte for
byte the same each time (no randomness, no clock). What each clip is, where its numbers
come from and the conventions are in ``assets/motions/README.md``.

How a clip is made:

* Poses are designed on a *neutral* copy of the skeleton whose rest pose is a person
  standing upright, legs straight down, arms hanging, every joint frame aligned with the
  world (X to the person's left, Y up, Z forward). Anatomical angles are local rotations
  there: pitch about X (flexion), roll about Z (ab/adduction), yaw about Y.
* Walking and running use published hip, knee and ankle curves (a few Fourier
  harmonics). A first root keeps the lowest sole point of the stance foot still (a
  rolling contact); the pelvis then follows a smoothed version of it, each foot rolls on
  its own sole from where it lands, and two-bone IK re-aims the legs to the feet.
* Standing, crouching and jumping keep both feet flat (ankle angle from hip, knee and
  pelvis); the rolling contact places the root. The crawl swings its thighs as pendulums
  and reaches planted palms by two-bone IK.
* The neutral pose is converted to the CMU-style rig (``L_j = N_p^-1 a_j N_j``, ``N`` the
  neutral global orientations), whose rest directions are CMU MB's, so local rotations
  copy between this skeleton and CMU clips by joint name.

Units: metres, seconds; degrees only in the BVH file.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from replay.motion import quat
from replay.motion.bvh import format_bvh, write_bvh
from replay.motion.curves import smootherstep
from replay.motion.ik import two_bone_ik
from replay.motion.kinematics import forward_kinematics
from replay.motion.skeleton import Clip, Skeleton

FPS = 60.0
DECIMALS = 4
HERE = Path(__file__).resolve().parent
GRAVITY = 9.81
MAX_REACH = 0.995  # of the leg's length: knees never lock fully straight
SPEED_SWING = 0.15  # most a gait's root speed departs from its mean, as a fraction
TOE_MAX = 45.0  # most toe (MTP) extension used to keep the toes flat; beyond, they pivot

# ------------------------------------------------------------------------ skeleton
# CMU MB hierarchy (see ../shared/mocap/SOURCES.md), in the order its files list it.
_JOINTS = [
    ("Hips", None),
    ("LHipJoint", "Hips"),
    ("LeftUpLeg", "LHipJoint"),
    ("LeftLeg", "LeftUpLeg"),
    ("LeftFoot", "LeftLeg"),
    ("LeftToeBase", "LeftFoot"),
    ("RHipJoint", "Hips"),
    ("RightUpLeg", "RHipJoint"),
    ("RightLeg", "RightUpLeg"),
    ("RightFoot", "RightLeg"),
    ("RightToeBase", "RightFoot"),
    ("LowerBack", "Hips"),
    ("Spine", "LowerBack"),
    ("Spine1", "Spine"),
    ("Neck", "Spine1"),
    ("Neck1", "Neck"),
    ("Head", "Neck1"),
    ("LeftShoulder", "Spine1"),
    ("LeftArm", "LeftShoulder"),
    ("LeftForeArm", "LeftArm"),
    ("LeftHand", "LeftForeArm"),
    ("LeftFingerBase", "LeftHand"),
    ("LeftHandIndex1", "LeftFingerBase"),
    ("LThumb", "LeftHand"),
    ("RightShoulder", "Spine1"),
    ("RightArm", "RightShoulder"),
    ("RightForeArm", "RightArm"),
    ("RightHand", "RightForeArm"),
    ("RightFingerBase", "RightHand"),
    ("RightHandIndex1", "RightFingerBase"),
    ("RThumb", "RightHand"),
]
NAMES = tuple(n for n, _ in _JOINTS)
PARENTS = np.array([-1 if p is None else NAMES.index(p) for _, p in _JOINTS])
J = len(NAMES)
IX = {n: i for i, n in enumerate(NAMES)}

HEIGHT = 1.75
# Segment lengths, metres: Winter (2009) Fig. 4.1 proportions of the height H (thigh
# 0.245 H, shank 0.246 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, foot length
# 0.152 H, shoulder height 0.818 H, biacromial width 0.259 H), for H = 1.75 m.
THIGH, SHANK = 0.43, 0.43
UPPER_ARM, FOREARM = 0.3255, 0.2555
FOOT, TOE = 0.14, 0.06  # ankle -> toe base, toe base -> tip
SOLE = 0.02  # toe-base joint centre above the sole (CMU walks: 2.0-2.3 cm, measured)
# Rest-pose directions of CMU MB subject 02 (its OFFSET lines, file units).
_LEG_DIR = np.array([2.5972, -7.1358, 0.0])
_FOOT_DIR = np.array([0.197, -0.5414, 2.1458])
_LEG_TILT = np.arctan2(_LEG_DIR[0], -_LEG_DIR[1])  # CMU thighs splay ~20 deg at rest
_ARM_HANG = np.radians(85.0)  # arms down at the sides, 5 deg of abduction


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _rig_offsets() -> tuple[np.ndarray, list]:
    """Offsets (J, 3) of the CMU-style rig and its End Sites."""
    off = np.zeros((J, 3))
    hip = np.array([0.0921, -0.1017, 0.0352])  # CMU S02 pelvis x 0.0564, made symmetric
    leg, foot = _unit(_LEG_DIR), _unit(_FOOT_DIR)
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        m = np.array([s, 1.0, 1.0])
        off[IX[f"{side}UpLeg"]] = hip * m
        off[IX[f"{side}Leg"]] = THIGH * leg * m
        off[IX[f"{side}Foot"]] = SHANK * leg * m
        off[IX[f"{side}ToeBase"]] = FOOT * foot * m
        off[IX[f"{side}Arm"]] = np.array([0.195, 0.114, -0.01]) * m
        off[IX[f"{side}ForeArm"]] = [s * UPPER_ARM, 0.0, 0.0]
        off[IX[f"{side}Hand"]] = [s * FOREARM, 0.0, 0.0]
        off[IX[f"{side}HandIndex1"]] = [s * 0.10, 0.0, 0.0]
    off[IX["Spine"]] = 0.13 * _unit([0.0, 2.0545, -0.1411])
    off[IX["Spine1"]] = 0.17 * _unit([0.0, 2.0644, -0.0592])
    off[IX["Neck1"]] = 0.19 * _unit([0.0, 1.5671, 0.1497])
    off[IX["Head"]] = 0.09 * _unit([0.0, 1.5604, -0.1001])
    ankle = SOLE + FOOT * np.hypot(_FOOT_DIR[0], _FOOT_DIR[1]) / np.linalg.norm(_FOOT_DIR)
    standing_root = ankle + THIGH + SHANK - hip[1]
    head_top = (
        HEIGHT - standing_root - off[[IX["Spine"], IX["Spine1"], IX["Neck1"], IX["Head"]], 1].sum()
    )
    ends = [
        (IX["LeftToeBase"], np.array([0.0, 0.0, TOE])),
        (IX["RightToeBase"], np.array([0.0, 0.0, TOE])),
        (IX["Head"], np.array([0.0, head_top, -0.005])),
        (IX["LeftHandIndex1"], np.array([0.089, 0.0, 0.0])),
        (IX["LThumb"], np.array([0.04, 0.0, 0.04])),
        (IX["RightHandIndex1"], np.array([-0.089, 0.0, 0.0])),
        (IX["RThumb"], np.array([-0.04, 0.0, 0.04])),
    ]
    return off, ends


def _euler(yaw=0.0, pitch=0.0, roll=0.0) -> np.ndarray:
    """Rotation ``Ry(yaw) Rx(pitch) Rz(roll)`` from degrees; arrays broadcast."""
    yaw, pitch, roll = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (yaw, pitch, roll))
    )
    return quat.from_euler(np.stack([yaw, pitch, roll], axis=-1), "YXZ", degrees=True)


def _neutral_globals() -> np.ndarray:
    """Global orientation (J, 4) of each rig joint in the neutral standing pose."""
    ng = quat.identity(J)
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        leg = quat.from_euler([0.0, 0.0, -s * _LEG_TILT], "XYZ")
        for part in ("UpLeg", "Leg", "Foot", "ToeBase"):
            ng[IX[side + part]] = leg
        arm = quat.from_euler([0.0, 0.0, -s * _ARM_HANG], "XYZ")
        for part in ("Arm", "ForeArm", "Hand", "FingerBase", "HandIndex1"):
            ng[IX[side + part]] = arm
        ng[IX[("L" if s > 0 else "R") + "Thumb"]] = arm
    return ng


RIG_OFFSETS, END_SITES = _rig_offsets()
NEUTRAL = _neutral_globals()
# The neutral skeleton: offsets expressed in world-aligned frames.
N_OFFSETS = RIG_OFFSETS.copy()
N_OFFSETS[1:] = quat.apply(NEUTRAL[PARENTS[1:]], RIG_OFFSETS[1:])
ANKLE_H = -(N_OFFSETS[IX["LeftToeBase"], 1]) + SOLE
CHANNELS = tuple(
    ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    if j == 0
    else ("Zrotation", "Yrotation", "Xrotation")
    for j in range(J)
)


def skeleton() -> Skeleton:
    """The default catalog's skeleton (CMU MB names and rest directions, metres)."""
    return Skeleton(NAMES, PARENTS, RIG_OFFSETS, CHANNELS, tuple(END_SITES))


def to_clip(local_anat, root, *, fps: float = FPS) -> Clip:
    """Rig clip from neutral-skeleton local rotations (F, J, 4) and root positions (F, 3)."""
    local_anat = np.asarray(local_anat)
    rig = quat.mul(quat.mul(quat.inv(NEUTRAL[PARENTS[1:]]), local_anat[:, 1:]), NEUTRAL[1:])
    rot = np.concatenate([quat.mul(local_anat[:, :1], NEUTRAL[:1]), rig], axis=1)
    pos = np.repeat(RIG_OFFSETS[None], len(rot), axis=0)
    pos[:, 0] = root
    return Clip(skeleton(), quat.unroll(quat.normalize(rot)), pos, fps)


def neutral_fk(local_anat, root=None):
    """Global rotations and positions on the neutral skeleton."""
    pos = np.repeat(N_OFFSETS[None], len(local_anat), axis=0)
    pos[:, 0] = 0.0 if root is None else root
    return forward_kinematics(PARENTS, local_anat, pos)


# ----------------------------------------------------------------- ground contacts
def _sole_points() -> list[tuple[str, np.ndarray]]:
    """Points of one (left) sole in neutral joint frames: rounded heel to toe tip."""
    pts = []
    phi = np.radians([90.0, 60.0, 30.0, 0.0])
    for p in phi:  # heel arc, radius 3 cm, centre 4 cm behind the ankle
        pts.append(
            ("Foot", np.array([0.0, -ANKLE_H + 0.03 * (1 - np.cos(p)), -0.04 - 0.03 * np.sin(p)]))
        )
    ball_z = N_OFFSETS[IX["LeftToeBase"], 2]
    for z in np.linspace(0.0, ball_z, 5)[:-1]:
        pts.append(("Foot", np.array([0.0, -ANKLE_H, z])))
    for z in np.linspace(0.0, TOE - 0.01, 4):
        pts.append(("ToeBase", np.array([0.0, -SOLE, z])))
    pts.append(("ToeBase", np.array([0.0, -SOLE + 0.01, TOE])))
    return pts


SOLE_POINTS = _sole_points()


def contact_points(grot, gpos, side: str, points=SOLE_POINTS) -> np.ndarray:
    """World positions (F, K, 3) of one side's contact points."""
    idx = [IX[side + part] for part, _ in points]
    local = np.stack([p for _, p in points])
    if side == "Right":
        local = local * np.array([-1.0, 1.0, 1.0])
    return gpos[:, idx] + quat.apply(grot[:, idx], local)


def rolling_root(points, *, periodic: bool) -> np.ndarray:
    """Root offsets (F, 3) keeping the lowest of ``points`` (F, K, 3) fixed on y = 0.

    Between frames t and t+1 the point that is lowest at t must not slide, so the root
    moves by minus that point's displacement; vertically the lowest point touches the
    ground. ``periodic``: frame F follows frame F-1 as frame 0 does (a loop).
    """
    f = len(points)
    low = np.argmin(points[..., 1], axis=1)
    nxt = np.roll(points, -1, axis=0) if periodic else np.concatenate([points[1:], points[-1:]])
    rows = np.arange(f)
    step = -(nxt[rows, low] - points[rows, low])
    root = np.zeros((f, 3))
    root[1:, [0, 2]] = np.cumsum(step[:-1, [0, 2]], axis=0)
    root[:, 1] = -points[rows, low, 1]
    return root


# --------------------------------------------------------------- curves and easing
def fourier_curve(keys, *, harmonics: int = 6):
    """Periodic curve through ``keys`` [(percent of cycle, degrees), ...].

    A periodic cubic spline through the published key values, reduced to its first
    ``harmonics`` Fourier terms (smooth, exactly periodic, C-infinity at the loop).
    """
    x, y = np.array(keys, dtype=np.float64).T
    x, y = np.append(x, 100.0) / 100.0, np.append(y, y[0])
    grid = np.arange(256) / 256.0
    coef = np.fft.rfft(CubicSpline(x, y, bc_type="periodic")(grid)) / 256.0
    coef[harmonics + 1 :] = 0.0

    def curve(phase):
        k = np.arange(harmonics + 1)
        arg = 2j * np.pi * np.multiply.outer(np.asarray(phase) % 1.0, k)
        terms = coef[: harmonics + 1] * np.exp(arg)
        return terms[..., 0].real + 2.0 * terms[..., 1:].real.sum(axis=-1)

    return curve


# ------------------------------------------------------------------ pose building
@dataclass
class Pose:
    """Anatomical angles per frame, degrees, by joint name: (yaw, pitch, roll) arrays."""

    frames: int

    def __post_init__(self):
        self.angles = np.zeros((self.frames, J, 3))

    def set(self, name: str, *, yaw=None, pitch=None, roll=None) -> None:
        for k, v in enumerate((yaw, pitch, roll)):
            if v is not None:
                self.angles[:, IX[name], k] = v

    def add(self, name: str, *, yaw=0.0, pitch=0.0, roll=0.0) -> None:
        self.angles[:, IX[name]] += np.stack(
            np.broadcast_arrays(np.asarray(yaw, float) + np.zeros(self.frames), pitch, roll),
            axis=-1,
        )

    def local(self) -> np.ndarray:
        a = self.angles
        return _euler(a[..., 0], a[..., 1], a[..., 2])


def trunk_and_arms(
    pose: Pose,
    *,
    lean,
    pelvis_pitch,
    pelvis_yaw,
    thorax_yaw,
    shoulder,
    elbow,
    arm_abd=0.0,
    breathe=0.0,
) -> None:
    """Spine shares lean and counter-rotation; neck and head keep the gaze level.

    ``lean``, ``thorax_yaw``: the thorax's world pitch (forward +) and yaw; the pelvis's
    are ``pelvis_pitch``, ``pelvis_yaw``. ``shoulder``/``elbow`` are (left, right)
    flexion arrays in degrees.
    """
    for name in ("LowerBack", "Spine", "Spine1"):
        pose.add(
            name, yaw=(thorax_yaw - pelvis_yaw) / 3.0, pitch=(lean - pelvis_pitch - breathe) / 3.0
        )
    pose.add("Neck1", yaw=-thorax_yaw / 2.0, pitch=-lean / 2.0)
    pose.add("Head", yaw=-thorax_yaw / 2.0, pitch=-lean / 2.0 + breathe / 3)
    for (side, s), sh, el in zip((("Left", 1.0), ("Right", -1.0)), shoulder, elbow, strict=True):
        pose.add(f"{side}Shoulder", roll=s * breathe / 2)
        pose.add(f"{side}Arm", pitch=-sh, roll=s * arm_abd)
        pose.add(f"{side}ForeArm", pitch=-el)


def build_clip(pose: Pose, root) -> Clip:
    return to_clip(pose.local(), root)


# ---------------------------------------------------------------- walk and run
# Sagittal joint angles over the gait cycle from the left heel strike (0 %), degrees,
# read at the curves' key events (hip + flexion, knee + flexion, ankle + dorsiflexion).
# Walk: the normative natural-cadence curves of Winter (1991, 2009) and Perry &
# Burnfield (2010), with the swing keys raised a little for toe clearance (README).
# Run: the jogging curves of Novacheck (1998), toe-off at 36 % of the cycle.
WALK = {
    "hip": [(0, 30), (10, 28), (30, 12), (50, -10), (60, -2), (70, 20), (85, 35), (93, 33)],
    "knee": [
        (0, 4),
        (12, 18),
        (22, 14),
        (40, 5),
        (50, 9),
        (60, 40),
        (70, 64),
        (78, 60),
        (87, 38),
        (95, 8),
    ],
    "ankle": [(0, 0), (7, -6), (20, 4), (45, 10), (55, 0), (62, -16), (70, -2), (78, 6), (88, 6)],
}
RUN = {
    "hip": [(0, 38), (15, 27), (36, -12), (50, 2), (70, 40), (85, 50), (95, 43)],
    "knee": [(0, 18), (15, 40), (36, 18), (55, 65), (72, 95), (90, 35)],
    "ankle": [(0, 5), (15, 20), (36, -25), (50, -10), (65, 5), (85, 8)],
}


@dataclass(frozen=True)
class Gait:
    """Everything that makes one gait: curves, timing (in phase of the cycle) and the
    pelvis, trunk and arm motion, angles in degrees."""

    curves: dict
    frames: int  # one cycle (two steps)
    pelvis_yaw: float
    pelvis_roll: float
    pelvis_tilt: float  # amplitude of the twice-a-cycle tilt oscillation
    mean_tilt: float  # anterior tilt the published hip angles are measured from
    lean: float
    thorax_yaw: float
    shoulder: tuple[float, float]  # mean, amplitude of flexion
    elbow: tuple[float, float]
    arm_abd: float
    toe_window: tuple[float, float, float]  # toes may extend (late stance): from, to, ramp
    stance: float  # duty factor: each foot is on the ground for phases [0, stance)
    flat: tuple = ((0.04, 0.06), (0.34, 0.06))  # (start, ramp) of foot-flat, heel-off
    swing_toe: float = 0.0  # toe extension in mid-swing (clearance), degrees
    ease: float = 0.3  # share of the swing spent leaving and reaching the ground spots


WALK_GAIT = Gait(
    WALK,
    66,
    pelvis_yaw=4.0,
    pelvis_roll=2.0,
    pelvis_tilt=1.5,
    mean_tilt=7.0,
    lean=3.0,
    thorax_yaw=3.0,
    shoulder=(-4.0, 14.0),
    elbow=(22.0, 8.0),
    arm_abd=3.0,
    toe_window=(0.3, 0.64, 0.12),
    stance=0.62,
    swing_toe=15.0,
)
RUN_GAIT = Gait(
    RUN,
    42,
    pelvis_yaw=5.0,
    pelvis_roll=4.0,
    pelvis_tilt=2.0,
    mean_tilt=15.0,
    lean=8.0,
    thorax_yaw=6.0,
    shoulder=(0.0, 28.0),
    elbow=(85.0, 12.0),
    arm_abd=10.0,
    toe_window=(0.15, 0.38, 0.3),
    stance=0.36,
    flat=((-0.06, 0.06), (0.14, 0.05)),
    ease=0.2,
)  # lands on a flat foot


def gait_pose(g: Gait, phase, toe=(0.0, 0.0)) -> Pose:
    """Pose of a gait at left-leg ``phase`` (F,); ``toe`` = (left, right) extension."""
    pose = Pose(len(phase))
    hip, knee, ankle = (fourier_curve(g.curves[k]) for k in ("hip", "knee", "ankle"))
    cyc = 2 * np.pi * phase
    roll = g.pelvis_roll * np.sin(cyc + 0.3)  # stance side up, swing side drops
    yaw = -g.pelvis_yaw * np.cos(cyc)  # the swing-side hip leads
    tilt = g.mean_tilt + g.pelvis_tilt * np.cos(2 * cyc)
    pose.set("Hips", yaw=yaw, pitch=tilt, roll=roll)
    for (side, shift), t in zip((("Left", 0.0), ("Right", 0.5)), toe, strict=True):
        p = phase + shift
        pose.set(f"{side}UpLeg", pitch=-hip(p), roll=-roll)
        pose.set(f"{side}Leg", pitch=knee(p))
        pose.set(f"{side}Foot", pitch=-ankle(p))
        pose.set(f"{side}ToeBase", pitch=-np.asarray(t))
    # The arm swings with the opposite leg: the left arm is forward at right heel strike.
    sh = [g.shoulder[0] + g.shoulder[1] * np.cos(cyc - np.pi * (s + 1)) for s in (0, 1)]
    el = [g.elbow[0] + g.elbow[1] * np.cos(cyc - np.pi * (s + 1)) for s in (0, 1)]
    trunk_and_arms(
        pose,
        lean=g.lean,
        pelvis_pitch=tilt,
        pelvis_yaw=yaw,
        thorax_yaw=g.thorax_yaw * np.cos(cyc),
        shoulder=sh,
        elbow=el,
        arm_abd=g.arm_abd,
    )
    return pose


def _toe_extension(g: Gait, phase) -> tuple[np.ndarray, np.ndarray]:
    """MTP extension that keeps the toes flat while the heel rises (late stance)."""
    grot, _ = neutral_fk(gait_pose(g, phase).local())
    out = []
    for side, shift in (("Left", 0.0), ("Right", 0.5)):
        fwd = quat.apply(grot[:, IX[f"{side}Foot"]], [0.0, 0.0, 1.0])
        # The toe segment lies along the foot frame's Z axis, level in the neutral pose.
        down = np.degrees(np.arctan2(-fwd[:, 1], fwd[:, 2]))
        p = (phase + shift) % 1.0
        a, b, fall = g.toe_window
        window = smootherstep((p - a) / 0.08) * (1.0 - smootherstep((p - b) / fall))
        swing = np.sin(np.pi * np.clip((p - g.stance) / (1.0 - g.stance), 0.0, 1.0)) ** 2
        out.append(np.clip(down, 0.0, TOE_MAX) * window + g.swing_toe * swing)
    return out[0], out[1]


def _flatten_feet(g: Gait, pose: Pose, phase) -> None:
    """Correct the ankles (in place) so each foot lies flat between foot-flat and
    heel-off (``g.flat``); the published curves leave it a few degrees off, which would
    lift the toes by 1-2 cm in mid-stance."""
    a, b = g.flat
    for _ in range(2):  # pelvis roll and yaw couple in slightly: one more pass
        grot, _ = neutral_fk(pose.local())
        for side, shift in (("Left", 0.0), ("Right", 0.5)):
            fwd = quat.apply(grot[:, IX[f"{side}Foot"]], [0.0, 0.0, 1.0])
            toes_down = np.degrees(np.arctan2(-fwd[:, 1], np.hypot(fwd[:, 0], fwd[:, 2])))
            p = (phase + shift + 0.5) % 1.0 - 0.5  # in [-0.5, 0.5): windows may start early
            w = smootherstep((p - a[0]) / a[1]) * (1.0 - smootherstep((p - b[0]) / b[1]))
            pose.angles[:, IX[f"{side}Foot"], 1] -= w * toes_down


def _stance_masks(g: Gait, phase) -> tuple[np.ndarray, np.ndarray]:
    return phase % 1.0 < g.stance, (phase + 0.5) % 1.0 < g.stance


def _bridge_flight(step, y, stance) -> tuple[np.ndarray, np.ndarray]:
    """Replace flight frames: constant acceleration horizontally, cubic Hermite in y.

    ``step`` (F, 2) per-frame horizontal root increments, ``y`` (F,) root height, both
    periodic; ``stance`` (F,) bool. Each flight keeps take-off and landing position and
    velocity, so the root is C1 across the flight.
    """
    f = len(y)
    step, y = step.copy(), y.copy()
    starts = np.flatnonzero(stance & ~np.roll(stance, -1))  # last stance frame
    for a in starts:
        b = a + 1
        while not stance[b % f]:
            b += 1
        n = b - a
        va, vb = step[(a - 1) % f], step[b % f]
        s = np.arange(n + 1)[:, None]
        p = va * s + (vb - va) * s**2 / (2.0 * n)
        step[np.arange(a, b) % f] = np.diff(p, axis=0)
        ya, yb = y[a % f], y[b % f]
        dya, dyb = y[a % f] - y[(a - 1) % f], y[(b + 1) % f] - y[b % f]
        u = np.arange(1, n) / n
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        y[np.arange(a + 1, b) % f] = h00 * ya + h10 * n * dya + h01 * yb + h11 * n * dyb
    return step, y


def _rolling_gait_root(g: Gait, grot, gpos, phase) -> tuple[np.ndarray, np.ndarray]:
    """Root (F, 3) that keeps the lowest sole point of the stance feet still, and the
    stride (3,) it travels per cycle."""
    ls, rs = _stance_masks(g, phase)
    pts = np.concatenate([contact_points(grot, gpos, s) for s in ("Left", "Right")], axis=1)
    k = len(SOLE_POINTS)
    height = np.where(np.repeat(np.stack([ls, rs], axis=1), k, axis=1), pts[..., 1], np.inf)
    low = np.argmin(height, axis=1)
    rows = np.arange(g.frames)
    nxt = np.roll(pts, -1, axis=0)
    step = -(nxt[rows, low] - pts[rows, low])[:, [0, 2]]
    y = -pts[rows, low, 1]
    if not np.all(ls | rs):
        step, y = _bridge_flight(step, y, ls | rs)
    root = np.zeros((g.frames, 3))
    root[1:, [0, 2]] = np.cumsum(step[:-1], axis=0)
    root[:, 1] = y
    total = step.sum(axis=0)
    return root, np.array([total[0], 0.0, total[1]])


def _lowpass(x, harmonics: int) -> np.ndarray:
    """Periodic signal (F, ...) keeping its mean and first ``harmonics`` harmonics."""
    c = np.fft.rfft(x, axis=0)
    c[harmonics + 1 :] = 0.0
    return np.fft.irfft(c, n=len(x), axis=0)


def _smooth_root(g: Gait, root, stride, phase) -> np.ndarray:
    """The pelvis path: the rolling root without its kinks, keeping the stride and the
    rhythm.

    Horizontally the deviation from constant speed keeps its first two harmonics (the
    step rhythm), scaled down so the speed varies by at most SPEED_SWING of its mean
    (the roots of CMU walks 02_01 and 12_01 vary by 12-22 %, measured). Vertically
    walking keeps four harmonics of the rolling height (two bumps a cycle); running
    follows a sinusoid at step frequency, lowest at mid-stance and highest in mid-flight,
    whose peak acceleration A (4 pi / T)^2 is g (free fall).
    """
    ramp = stride[None] * phase[:, None]
    dev = _lowpass(root - ramp, 2)
    speed = np.linalg.norm(stride) * FPS / g.frames
    dv = np.abs(np.diff(dev[:, 2], append=dev[:1, 2])).max() * FPS
    out = ramp + dev * min(1.0, SPEED_SWING * speed / dv)
    if g.stance >= 0.5:
        out[:, 1] = _lowpass(root[:, 1], 4)
    else:
        t_cycle = g.frames / FPS
        amp = GRAVITY / (4 * np.pi / t_cycle) ** 2
        flight_mid = 0.5 * (g.stance + 0.5)
        out[:, 1] = root[:, 1].mean() - 0.01 + amp * np.cos(4 * np.pi * (phase - flight_mid))
    return out


def _leg_ik(local, grot, gpos, new_root, ankles, side: str) -> None:
    """Re-aim one leg (in place in ``local``) so its ankle reaches ``ankles`` (F, 3) from
    the hip at ``new_root``; the foot keeps its world orientation."""
    _limb_ik(
        local,
        grot,
        gpos,
        new_root,
        ankles,
        tuple(IX[side + p] for p in ("UpLeg", "Leg", "Foot")),
        1.0,
    )


def _limb_ik(local, grot, gpos, new_root, ends, joints, sign) -> None:
    """Two-bone IK in place: joints (root-side, hinge, end) reach ``ends`` (F, 3) once
    the pose is moved by ``new_root - gpos[:, 0]``; the end keeps its world orientation.

    The hinge bends about its X axis (``sign``: +1 when a positive angle flexes it, as
    the knee; -1 as the elbow) by the angle the triangle needs, and the whole limb then
    turns by the shortest arc onto the target (:func:`replay.motion.ik.two_bone_ik`), so
    the limb's plane and twist change as little as possible.
    """
    top, mid, end = joints
    shift = (new_root - gpos[:, 0])[:, None]
    axis = sign * quat.apply(grot[:, mid], [1.0, 0.0, 0.0])
    rotations = grot[:, [PARENTS[top], top, mid, end]]
    local[:, [top, mid, end]] = two_bone_ik(
        gpos[:, [top, mid, end]] + shift, rotations, ends, axis=axis
    )


def _unit_rows(v) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _planted_ankles(
    grot, rolled, carried, side: str, stance, phase, duty, stride, ease
) -> np.ndarray:
    """Ankle targets (F, 3) for one foot of a gait loop.

    In stance the foot rolls on its own sole from where it landed in the rolling-root
    solution (``rolled`` joint positions): the lowest sole point stays still and
    touches the ground (y = 0), so the foot is planted whatever the other foot does. In
    swing the foot goes where the leg's angles carry it (``carried``, joint positions
    with the smoothed pelvis), eased over the first and last ``ease`` of the swing from
    and to the stance positions.
    """
    f = len(stance)
    ankle_j = IX[side + "Foot"]
    rel = contact_points(grot, carried, side) - carried[:, ankle_j, None]  # sole - ankle
    low = np.argmin(rel[..., 1], axis=1)
    target = carried[:, ankle_j].copy()
    start = int(np.flatnonzero(stance & ~np.roll(stance, 1))[0])  # heel strike
    n = int(stance.sum())
    idx = (start + np.arange(n)) % f
    # From frame a to the next b the sole point lowest at a stays put, so the ankle
    # moves by that point's offset at a minus its offset at b.
    a, b = idx[:-1], idx[1:]
    steps = rel[a, low[a]] - rel[b, low[a]]
    ankle = rolled[idx[0], ankle_j] + np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    ankle[:, 1] = -rel[idx, low[idx], 1]
    ankle[idx < start] -= stride  # stance running past the loop's end: next cycle
    target[idx] = ankle
    # Swing: eased from the toe-off position onto the carried path over the first
    # ``ease`` of it (starting at rest, so the lifting foot does not slide) and from it
    # onto the next landing spot over the last ``ease`` (arriving at rest).
    u = np.clip((phase % 1.0 - duty) / (1.0 - duty), 0.0, 1.0)[:, None]
    leave, land = smootherstep(u / ease), smootherstep((u - 1.0 + ease) / ease)
    swing = ~stance
    after = (np.arange(f) > start)[:, None]  # swing after the stance: lands next cycle
    lift_off, touch_down = target[idx[-1]], target[start] + after * stride
    path = (1.0 - leave) * lift_off + leave * carried[:, ankle_j]
    path = (1.0 - land) * path + land * touch_down
    # Vertically the foot keeps the carried path's speed (it lifts off at once): only
    # the height offsets at lift-off and touch-down fade.
    c_y = carried[:, ankle_j, 1]
    path[:, 1] = (
        c_y
        + (1.0 - leave[:, 0]) * (lift_off[1] - c_y[idx[-1]])
        + land[:, 0] * (touch_down[:, 1] - c_y[start])
    )
    target[swing] = path[swing]
    return target


def gait_clip(g: Gait) -> Clip:
    """One gait cycle from the published angles.

    1. The rolling root keeps the lowest stance sole point still but jerks (rigid sole
       pivots) and lets the other foot slide in double support.
    2. The pelvis follows a smoothed version of it (:func:`_smooth_root`), lowered where
       a leg could not reach.
    3. Each foot rolls on its own sole from where it lands (:func:`_planted_ankles`) and
       two-bone IK re-aims both legs to the feet; the knees change by a few degrees.
    """
    phase = np.arange(g.frames) / g.frames
    pose = gait_pose(g, phase, toe=_toe_extension(g, phase))
    _flatten_feet(g, pose, phase)
    local = pose.local()
    grot, gpos = neutral_fk(local)
    root, stride = _rolling_gait_root(g, grot, gpos, phase)
    smooth = _smooth_root(g, root, stride, phase)
    rolled, carried = gpos + root[:, None], gpos + smooth[:, None]
    targets = {
        side: _planted_ankles(
            grot,
            rolled,
            carried,
            side,
            (phase + shift) % 1.0 < g.stance,
            phase + shift,
            g.stance,
            stride,
            g.ease,
        )
        for side, shift in (("Left", 0.0), ("Right", 0.5))
    }
    # Lower the pelvis where a leg would have to over-stretch (the feet stay put: the
    # knees bend a little more).
    for _ in range(4):
        reach = np.stack(
            [
                np.linalg.norm(targets[s] - (gpos[:, IX[s + "UpLeg"]] + smooth), axis=-1)
                for s in targets
            ]
        )
        excess = np.clip(reach.max(axis=0) - MAX_REACH * (THIGH + SHANK), 0.0, None)
        smooth[:, 1] -= np.maximum(_lowpass(excess, 4), excess)
    carried = gpos + smooth[:, None]
    for side in ("Left", "Right"):
        _leg_ik(local, grot, carried, smooth, targets[side], side)
    return to_clip(local, smooth)


# --------------------------------------------------- standing, crouching, jumping
def stand_pose(
    frames: int,
    *,
    pelvis=0.0,
    hip=0.0,
    knee=0.0,
    lean=0.0,
    sway=0.0,
    shoulder=-2.0,
    elbow=10.0,
    arm_abd=0.0,
    breathe=0.0,
    toe=None,
) -> Pose:
    """Both feet flat on the ground: ankle dorsiflexion = pelvis - hip + knee (sagittal)
    and, for a lateral ``sway`` of both legs, ankle roll = -sway (a parallelogram)."""
    pose = Pose(frames)
    pelvis, hip, knee, sway = (
        np.broadcast_to(np.asarray(a, float), (frames,)) for a in (pelvis, hip, knee, sway)
    )
    pose.set("Hips", pitch=pelvis)
    dorsi = pelvis - hip + knee
    for side in ("Left", "Right"):
        pose.set(f"{side}UpLeg", pitch=-hip, roll=sway)
        pose.set(f"{side}Leg", pitch=knee)
        pose.set(f"{side}Foot", pitch=-dorsi, roll=-sway)
        if toe is not None:
            pose.set(f"{side}ToeBase", pitch=-np.asarray(toe))
    trunk_and_arms(
        pose,
        lean=lean,
        pelvis_pitch=pelvis,
        pelvis_yaw=0.0,
        thorax_yaw=0.0,
        shoulder=(shoulder, shoulder),
        elbow=(elbow, elbow),
        arm_abd=arm_abd,
        breathe=breathe,
    )
    return pose


def grounded_root(pose: Pose, *, periodic: bool = False) -> np.ndarray:
    grot, gpos = neutral_fk(pose.local())
    pts = np.concatenate([contact_points(grot, gpos, s) for s in ("Left", "Right")], axis=1)
    return rolling_root(pts, periodic=periodic)


IDLE_FRAMES = 240  # 4 s: one weight shift and one breath (15 breaths a minute)


def idle_pose(frames: int = IDLE_FRAMES) -> Pose:
    """Quiet standing: slow lateral weight shift (1.5 deg of both legs, ~2 cm of pelvis
    travel) and breathing, a loop of ``frames``; frame 0 is the neutral stand."""
    u = 2 * np.pi * np.arange(frames) / frames
    bend = 2.0 + np.sin(u) ** 2  # knees and hips soften a little as the weight shifts
    breathe = 1.2 * (np.sin(u - 0.5) + np.sin(0.5))  # 0 at frame 0: the neutral stand
    return stand_pose(
        frames,
        sway=1.5 * np.sin(u),
        knee=bend,
        hip=bend,
        breathe=breathe,
        shoulder=-2.0,
        elbow=10.0,
    )


def idle() -> Clip:
    pose = idle_pose()
    return build_clip(pose, grounded_root(pose, periodic=True))


CROUCH = dict(
    pelvis=30.0, hip=95.0, knee=100.0, lean=40.0, shoulder=35.0, elbow=55.0, arm_abd=8.0
)  # dorsiflexion 35 deg: a deep crouch with heels down
STAND = dict(pelvis=0.0, hip=2.0, knee=2.0, lean=0.0, shoulder=-2.0, elbow=10.0, arm_abd=0.0)
CROUCH_S = 1.0  # down and up, seconds
HOLD_FRAMES = 120


def _crouch_sequence() -> tuple[Pose, int, int]:
    """crouch_down + crouch_hold + crouch_up as one pose track, with the two cut points."""
    nd = int(CROUCH_S * FPS) + 1
    u = smootherstep(np.arange(nd) / (nd - 1))
    down = {k: STAND[k] + u * (CROUCH[k] - STAND[k]) for k in STAND}
    breath = 1.0 * np.sin(2 * np.pi * np.arange(HOLD_FRAMES) / HOLD_FRAMES)
    hold = {k: np.full(HOLD_FRAMES, CROUCH[k]) for k in CROUCH}
    seq = {k: np.concatenate([down[k], hold[k], down[k][::-1]]) for k in STAND}
    breathe = np.concatenate([np.zeros(nd), breath, np.zeros(nd)])
    pose = stand_pose(len(breathe), breathe=breathe, **seq)
    return pose, nd, nd + HOLD_FRAMES


def crouch_clips() -> dict[str, Clip]:
    """The crouch as three clips cut from one track, so that they join exactly: the last
    frame of crouch_down and the first of crouch_up are crouch_hold's frame 0."""
    pose, a, b = _crouch_sequence()
    clip = build_clip(pose, grounded_root(pose))
    return {"crouch_down": clip[:a], "crouch_hold": clip[a:b], "crouch_up": clip[b:]}


JUMP_KEYS = (0.0, 0.15, 0.6, 0.9)  # s: idle, start down, lowest, take-off
JUMP_LOW = dict(
    pelvis=40.0, hip=95.0, knee=80.0, lean=45.0, shoulder=-45.0, elbow=20.0, arm_abd=5.0
)
JUMP_UP = dict(pelvis=5.0, hip=8.0, knee=10.0, lean=5.0, shoulder=130.0, elbow=15.0, arm_abd=10.0)


def _jump_prefix() -> dict:
    """Angles from idle to take-off: smooth countermovement, accelerating push-off."""
    n = round(JUMP_KEYS[-1] * FPS) + 1
    t = np.arange(n) / FPS
    u1 = smootherstep((t - JUMP_KEYS[1]) / (JUMP_KEYS[2] - JUMP_KEYS[1]))
    u2 = np.clip((t - JUMP_KEYS[2]) / (JUMP_KEYS[3] - JUMP_KEYS[2]), 0.0, 1.0) ** 2
    out = {
        k: STAND[k] + u1 * (JUMP_LOW[k] - STAND[k]) + u2 * (JUMP_UP[k] - JUMP_LOW[k]) for k in STAND
    }
    out["heel"] = 40.0 * u2  # plantarflexion on top of the flat-foot ankle: onto the toes
    return out


def _jump_pose(keys: dict) -> Pose:
    heel = keys.pop("heel")
    pose = stand_pose(len(heel), toe=heel, **keys)
    pose.add("LeftFoot", pitch=heel)
    pose.add("RightFoot", pitch=heel)
    return pose


def _jump_push(local, ground) -> tuple[np.ndarray, np.ndarray, float]:
    """Re-time the push-off: the pelvis rises with constant acceleration (fastest at
    take-off) and comes over the feet with zero horizontal speed at take-off; the legs
    follow by IK with the feet where the angle-driven, rolling solution planted them.
    Returns local rotations, root (F, 3) and the take-off vertical speed (m/s)."""
    grot, gpos = neutral_fk(local)
    low = round(JUMP_KEYS[2] * FPS)
    n = len(ground)
    u = (np.arange(n) - low).clip(0) / (n - 1 - low)
    root = ground.copy()
    root[:, 1] = np.where(
        u > 0, ground[low, 1] + (ground[-1, 1] - ground[low, 1]) * u**2, ground[:, 1]
    )
    for k in (0, 2):
        root[:, k] = np.where(
            u > 0, ground[low, k] + (ground[-1, k] - ground[low, k]) * smootherstep(u), ground[:, k]
        )
    rolled = gpos + ground[:, None]
    local = local.copy()
    for side in ("Left", "Right"):
        _leg_ik(local, grot, rolled, root, rolled[:, IX[side + "Foot"]], side)
    vy = 2.0 * (ground[-1, 1] - ground[low, 1]) / (JUMP_KEYS[3] - JUMP_KEYS[2])
    return local, root, vy


def jump() -> Clip:
    """Counter-movement jump on the spot: idle, down, push, flight, the mirror back.

    The flight is ballistic (take-off speed from the push, time 2 v / g); the landing
    and recovery are the take-off played backwards, so the clip starts and ends in the
    idle pose with the feet on the same spot.
    """
    pre = _jump_prefix()
    pose = _jump_pose(dict(pre))
    local, ground, vy = _jump_push(pose.local(), grounded_root(pose))
    n_air = round(2.0 * vy / GRAVITY * FPS)
    s = np.arange(1, n_air) / FPS
    tuck = np.sin(np.pi * s / (n_air / FPS)) ** 2
    air = {k: np.full(n_air - 1, pre[k][-1]) for k in pre}
    air["hip"] = air["hip"] + 30.0 * tuck
    air["knee"] = air["knee"] + 45.0 * tuck
    air["pelvis"] = air["pelvis"] + 5.0 * tuck
    air_local = _jump_pose(air).local()
    root_air = np.repeat(ground[-1:], n_air - 1, axis=0)
    root_air[:, 1] = ground[-1, 1] + vy * s - 0.5 * GRAVITY * s**2
    local = np.concatenate([local, air_local, local[::-1]])
    root = np.concatenate([ground, root_air, ground[::-1]])
    return to_clip(local, root)


# ------------------------------------------------------------------------- crawl
# Hands and knees, trot-like (each knee moves with the opposite hand), duty factor 0.7,
# 0.4 m/s at one cycle a second: within the adult ranges of Patrick, Noah & Yang (2009).
CRAWL_FRAMES, CRAWL_SPEED, CRAWL_DUTY = 60, 0.4, 0.7
CRAWL_PHASE = {"LeftLeg": 0.0, "RightHand": 0.0, "RightLeg": 0.5, "LeftHand": 0.5}
_PELVIS_PITCH, _THORAX_PITCH = 75.0, 90.0  # tipped forward, degrees from upright
_KNEE_LIFT = 25.0  # hip abduction in mid-swing, degrees
_SHIN_RISE = 15.0  # shank rises backwards from the knee, feet off the floor, degrees
_PATELLA = np.array([0.0, -0.03, 0.05])  # knee contact in the shank's neutral frame
_PALM = np.array([-0.015, -0.07, 0.0])  # palm centre in the (left) hand's neutral frame


def _sweep(phase) -> tuple[np.ndarray, np.ndarray]:
    """Contact offset along the body (metres, + forward) and swing progress 0..1."""
    p = phase % 1.0
    half = 0.5 * CRAWL_SPEED * CRAWL_DUTY * CRAWL_FRAMES / FPS
    stance = p < CRAWL_DUTY
    u = np.clip((p - CRAWL_DUTY) / (1.0 - CRAWL_DUTY), 0.0, 1.0)
    # Swing: cubic Hermite from -half to +half leaving and arriving at stance velocity.
    m = -CRAWL_SPEED * (1.0 - CRAWL_DUTY) * CRAWL_FRAMES / FPS
    swing = (
        (2 * u**3 - 3 * u**2 + 1) * -half
        + (u**3 - 2 * u**2 + u) * m
        + (-2 * u**3 + 3 * u**2) * half
        + (u**3 - u**2) * m
    )
    return np.where(stance, half - 2 * half * p / CRAWL_DUTY, swing), np.where(stance, 0, u)


def crawl_pose() -> tuple[Pose, dict]:
    """Crawl angles (arms roughly placed, to be finished by IK) and per-limb sweeps."""
    phase = np.arange(CRAWL_FRAMES) / CRAWL_FRAMES
    pose = Pose(CRAWL_FRAMES)
    limbs = {}
    for joint, shift in CRAWL_PHASE.items():
        x, u = _sweep(phase + shift)
        lift = np.sin(np.pi * u) ** 2
        limbs[joint] = (x, lift)
        side = "Left" if joint.startswith("Left") else "Right"
        if joint.endswith("Leg"):
            # Pendulum thigh: the knee's horizontal offset under the hip is x.
            theta = np.degrees(np.arcsin(x / THIGH))
            # The knee passes under the hip in mid-swing, where a pendulum thigh is at
            # its lowest: abduction lifts it clear (L (1 - cos a) ~ 4 cm at 25 deg).
            s = 1.0 if side == "Left" else -1.0
            pose.set(f"{side}UpLeg", pitch=-(_PELVIS_PITCH + theta), roll=s * _KNEE_LIFT * lift)
            pose.set(f"{side}Leg", pitch=90.0 + theta + _SHIN_RISE + 10.0 * lift)
            pose.set(f"{side}Foot", pitch=35.0)
        else:
            pose.set(f"{side}Arm", pitch=-(_THORAX_PITCH - 20.0))
            pose.set(f"{side}ForeArm", pitch=-30.0)
    pose.set("Hips", pitch=_PELVIS_PITCH)
    for name in ("LowerBack", "Spine", "Spine1"):
        pose.add(name, pitch=(_THORAX_PITCH - _PELVIS_PITCH) / 3.0)
    pose.add("Neck1", pitch=-45.0)
    pose.add("Head", pitch=-35.0)
    return pose, limbs


def _flat(side: str) -> np.ndarray:
    """World orientation of a hand lying flat, fingers forward, palm down."""
    s = 1.0 if side == "Left" else -1.0
    return quat.mul(
        quat.from_euler([0.0, 0.0, s * 90.0], "XYZ", degrees=True),
        quat.from_euler([-90.0, 0.0, 0.0], "XYZ", degrees=True),
    )


def crawl() -> Clip:
    """A crawl cycle. The root moves at constant speed; the thighs swing as pendulums
    under the hips, and the arms reach planted palms by two-bone IK."""
    pose, limbs = crawl_pose()
    local = pose.local()
    grot, gpos = neutral_fk(local)
    phase = np.arange(CRAWL_FRAMES) / CRAWL_FRAMES
    heights = []
    for side in ("Left", "Right"):
        knee = contact_points(grot, gpos, side, [("Leg", _PATELLA)])[:, 0, 1]
        stance = (phase + CRAWL_PHASE[f"{side}Leg"]) % 1.0 < CRAWL_DUTY
        heights.append(np.where(stance, knee, np.inf))
    root = np.zeros((CRAWL_FRAMES, 3))
    # The pendulum knees are lowest under the hips; the lowest stance knee sets the
    # height, low-passed so the pelvis does not jump when a knee lifts off (the stance
    # knees then float or press by up to ~1 cm).
    root[:, 1] = _lowpass(-np.min(heights, axis=0), 4)
    root[:, 2] = CRAWL_SPEED * phase * CRAWL_FRAMES / FPS
    moved = gpos + root[:, None]
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        x, lift = limbs[f"{side}Hand"]
        shoulder = moved[:, IX[f"{side}Arm"]]
        # Palms under the shoulders, a little forward; planted while x sweeps back.
        palm = np.stack(
            [shoulder[:, 0], 0.05 * lift, root[:, 2] + (shoulder[0, 2] - root[0, 2]) + 0.05 + x],
            axis=-1,
        )
        wrist = palm - quat.apply(_flat(side), _PALM * [s, 1.0, 1.0])
        joints = tuple(IX[side + p] for p in ("Arm", "ForeArm", "Hand"))
        _limb_ik(local, grot, moved, root, wrist, joints, -1.0)
        parent = neutral_fk(local)[0][:, IX[f"{side}ForeArm"]]
        local[:, IX[f"{side}Hand"]] = quat.mul(quat.inv(parent), _flat(side))
    return to_clip(local, root)


# --------------------------------------------------------------------------- files
def all_clips() -> dict[str, Clip]:
    """Every default clip by file stem, in README order."""
    return {
        "idle": idle(),
        "walk": gait_clip(WALK_GAIT),
        "run": gait_clip(RUN_GAIT),
        **crouch_clips(),
        "crawl": crawl(),
        "jump": jump(),
    }


def texts() -> dict[str, str]:
    """The BVH text of every clip, as written to ``<stem>.bvh``."""
    return {name: format_bvh(clip, decimals=DECIMALS) for name, clip in all_clips().items()}


def main(out_dir: Path = HERE) -> int:
    for name, clip in all_clips().items():
        path = out_dir / f"{name}.bvh"
        write_bvh(path, clip, decimals=DECIMALS)
        print(f"wrote {path} ({path.stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
