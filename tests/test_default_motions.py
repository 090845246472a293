"""The project's default basic motions (assets/motions, written by generate.py).

Checks the committed files themselves: that they read, regenerate byte for byte, loop
cleanly, travel at the speed assets/motions/README.md states, keep planted feet still,
stay within human joint ranges and describe a person about 1.75 m tall.
"""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import require_mocap

from replay.motion import quat
from replay.motion.bvh import has_tpose_frame, read_bvh
from replay.motion.clips import resample
from replay.motion.kinematics import (
    UNIT_SCALES,
    forward_kinematics,
    heading,
    rest_forward,
    rest_height,
)
from replay.motion.skeleton import Clip

REPO = Path(__file__).resolve().parents[1]
MOTIONS = REPO / "assets" / "motions"
CLIPS = ("idle", "walk", "run", "crouch_down", "crouch_hold", "crouch_up", "crawl", "jump")
LOOPS = ("idle", "walk", "run", "crouch_hold", "crawl")
# Speeds (m/s) stated in assets/motions/README.md.
TRAVEL = {"walk": 1.28, "run": 3.01, "crawl": 0.40}
CMU_NAMES = (
    "Hips",
    "LHipJoint",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RHipJoint",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "LowerBack",
    "Spine",
    "Spine1",
    "Neck",
    "Neck1",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftFingerBase",
    "LeftHandIndex1",
    "LThumb",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightFingerBase",
    "RightHandIndex1",
    "RThumb",
)


@pytest.fixture(scope="module")
def clips():
    return {name: read_bvh(MOTIONS / f"{name}.bvh") for name in CLIPS}


@pytest.fixture(scope="module")
def generator():
    spec = importlib.util.spec_from_file_location(
        "default_motions_generate", MOTIONS / "generate.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while building
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    return module


def mocap_dir() -> Path:
    return require_mocap("walk_cmu_02_01.bvh").parent


def stride(clip) -> np.ndarray:
    """Ground-plane displacement per loop (README: the step after the last frame is the
    mean of the first and last steps)."""
    r = clip.root_positions
    d = r[-1] - r[0] + 0.5 * ((r[1] - r[0]) + (r[-1] - r[-2]))
    return d * [1.0, 0.0, 1.0]


def world(clip):
    """Global rotations and positions (F, J, ...) and End Site positions (F, E, 3)."""
    grot, gpos = forward_kinematics(clip.skeleton.parents, clip.rotations, clip.positions)
    ends = np.stack(
        [gpos[:, p] + quat.apply(grot[:, p], off) for p, off in clip.skeleton.end_sites], axis=1
    )
    return grot, gpos, ends


def horizontal_speed(clip, gpos, *, loop: bool) -> np.ndarray:
    """Speed (F, J) from frame t to t+1 on the ground plane; a loop's last frame goes on
    to frame 0 moved by the stride."""
    nxt = np.concatenate([gpos[1:], gpos[:1] + stride(clip)] if loop else [gpos[1:], gpos[-1:]])
    return np.linalg.norm((nxt - gpos)[..., [0, 2]], axis=-1) * clip.fps


# ------------------------------------------------------------------- files, skeleton
@pytest.mark.parametrize("name", CLIPS)
def test_file_reads_as_a_60_fps_clip_without_a_tpose_frame(clips, name):
    clip = clips[name]
    assert clip.fps == pytest.approx(60.0)
    assert 30 <= clip.frames <= 300
    assert not has_tpose_frame(clip)  # the catalog would otherwise drop frame 0
    assert (MOTIONS / f"{name}.bvh").stat().st_size < 200_000


def test_skeleton_follows_cmu_names_and_channel_layout(clips):
    skel = clips["walk"].skeleton
    assert skel.names == CMU_NAMES
    assert skel.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Yrotation",
        "Xrotation",
    )
    assert set(skel.channels[1:]) == {("Zrotation", "Yrotation", "Xrotation")}
    assert len(skel.end_sites) == 7
    for clip in clips.values():
        assert clip.skeleton.same_topology(skel)
        np.testing.assert_array_equal(clip.skeleton.offsets, skel.offsets)


@pytest.mark.mocap
def test_rest_directions_match_cmu_so_rotations_copy_by_name(clips):
    """Bones point where CMU MB's do at rest, so a CMU clip's local rotations put this
    skeleton's limbs in the same directions."""
    cmu = read_bvh(mocap_dir() / "walk_cmu_02_01.bvh").skeleton
    ours = clips["walk"].skeleton
    assert ours.same_topology(cmu)
    for name in (
        "LeftLeg",
        "LeftFoot",
        "LeftToeBase",
        "RightLeg",
        "RightFoot",
        "RightToeBase",
        "LeftForeArm",
        "LeftHand",
        "RightForeArm",
        "RightHand",
        "LeftHandIndex1",
        "RightHandIndex1",
    ):
        a, b = ours.offsets[ours.index(name)], cmu.offsets[cmu.index(name)]
        cos = a @ b / np.linalg.norm(a) / np.linalg.norm(b)
        assert cos > 0.999, name


@pytest.mark.mocap
def test_cmu_rotations_copied_by_name_point_the_bones_the_same_way(clips):
    cmu = read_bvh(mocap_dir() / "walk_cmu_02_01.bvh")[1:]
    ours = clips["walk"].skeleton
    moved = Clip(ours, cmu.rotations, np.repeat(ours.offsets[None], cmu.frames, axis=0), cmu.fps)
    _, theirs_pos = forward_kinematics(cmu.skeleton.parents, cmu.rotations, cmu.positions)
    _, ours_pos = forward_kinematics(ours.parents, moved.rotations, moved.positions)
    for a, b in (
        ("LeftUpLeg", "LeftLeg"),
        ("LeftLeg", "LeftFoot"),
        ("RightLeg", "RightFoot"),
        ("LeftArm", "LeftForeArm"),
        ("RightForeArm", "RightHand"),
    ):
        i, j = ours.index(a), ours.index(b)
        u, v = ours_pos[:, j] - ours_pos[:, i], theirs_pos[:, j] - theirs_pos[:, i]
        cos = np.sum(u * v, axis=-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 2.0, (a, b)


def test_height_units_and_facing(clips):
    clip = clips["idle"]
    skel = clip.skeleton
    _, gpos, ends = world(clip[:1])
    head = [k for k, (p, _) in enumerate(skel.end_sites) if p == skel.index("Head")]
    lowest = min(gpos[0, :, 1].min(), ends[0, :, 1].min())
    assert 1.70 <= ends[0, head[0], 1] <= 1.80  # top of the head, metres above y = 0
    assert 0.0 <= lowest <= 0.03
    assert 1.6 <= rest_height(clip.skeleton) <= 1.8
    np.testing.assert_allclose(rest_forward(clip.skeleton), [0.0, 0.0, 1.0], atol=1e-6)


def test_files_regenerate_identically(generator):
    texts = generator.texts()
    assert sorted(texts) == sorted(CLIPS)
    for name, text in texts.items():
        committed = (MOTIONS / f"{name}.bvh").read_text(encoding="utf-8")
        if committed != text:  # say how far apart they are, to tell drift from a bug
            a, b = (
                np.array(t.split("Frame Time:")[1].split()[1:], dtype=float)
                for t in (committed, text)
            )
            diff = np.abs(a - b).max() if a.shape == b.shape else f"{a.size} vs {b.size}"
            pytest.fail(
                f"{name}.bvh differs from what generate.py writes now (largest "
                f"channel difference {diff}); run assets/motions/generate.py"
            )


# ------------------------------------------------------------------------- loops
def _steps(q):
    """Per-joint rotation steps frame to frame as log vectors (F-1, J, 3)."""
    return quat.log(quat.mul(quat.inv(q[:-1]), q[1:]))


@pytest.mark.parametrize("name", LOOPS)
def test_loop_closes_with_continuous_rotation_velocity(clips, name):
    q = quat.unroll(clips[name].rotations)
    inner = _steps(q)
    wrap = _steps(np.stack([q[-1], q[0]]))[0]
    step = np.degrees(2 * np.linalg.norm(inner, axis=-1)).max()
    assert np.degrees(2 * np.linalg.norm(wrap, axis=-1)).max() <= 1.2 * step + 1e-3
    # Angular velocity across the loop point changes no more than inside the clip.
    accel = np.linalg.norm(np.diff(inner, axis=0), axis=-1).max()
    assert np.linalg.norm(wrap - inner[-1], axis=-1).max() <= 1.2 * accel + 1e-6
    assert np.linalg.norm(inner[0] - wrap, axis=-1).max() <= 1.2 * accel + 1e-6


@pytest.mark.parametrize("name", LOOPS)
def test_loop_root_velocity_is_continuous(clips, name):
    clip = clips[name]
    r = clip.root_positions
    steps = np.diff(r, axis=0)
    wrap = r[0] + stride(clip) - r[-1]
    accel = np.linalg.norm(np.diff(steps, axis=0), axis=-1).max()
    assert np.linalg.norm(wrap - steps[-1]) <= 1.2 * accel + 1e-4
    assert np.linalg.norm(steps[0] - wrap) <= 1.2 * accel + 1e-4


@pytest.mark.parametrize("name", ["idle", "crouch_hold"])
def test_on_the_spot_loops_do_not_travel(clips, name):
    assert np.linalg.norm(stride(clips[name])) < 0.005


# --------------------------------------------------------------------- travelling
@pytest.mark.parametrize("name", sorted(TRAVEL))
def test_travels_forward_at_the_stated_speed(clips, name):
    clip = clips[name]
    d = stride(clip)
    speed = np.linalg.norm(d) * clip.fps / clip.frames
    assert speed == pytest.approx(TRAVEL[name], abs=0.02)
    assert abs(d[0]) < 0.01 and d[2] > 0  # along +Z, the way the skeleton faces
    yaw = np.degrees(heading(clip))
    assert abs(yaw.mean()) < 1.0 and np.abs(yaw).max() < 10.0


@pytest.mark.parametrize("name", ["walk", "run"])
def test_feet_do_not_skate_in_stance(clips, name):
    """A foot joint resting on the ground (toe joint below 3 cm, ankle within 5 mm of its
    planted height, and not lifting or landing: under 0.1 m/s vertically) moves less
    than 0.3 m/s on the ground plane (forward kinematics)."""
    clip = clips[name]
    skel = clip.skeleton
    _, gpos, _ = world(clip)
    speed = horizontal_speed(clip, gpos, loop=True)
    rise = np.abs(np.diff(gpos[..., 1], axis=0, append=gpos[:1, :, 1])) * clip.fps
    for side in ("Left", "Right"):
        toe, ankle = skel.index(f"{side}ToeBase"), skel.index(f"{side}Foot")
        resting = (gpos[:, toe, 1] < 0.03) & (rise[:, toe] < 0.1)
        assert resting.mean() > 0.15  # there is a stance phase to test
        assert speed[resting, toe].max() < 0.3
        low = gpos[:, ankle, 1] < gpos[:, ankle, 1].min() + 0.005
        assert low.mean() > 0.1
        assert speed[low & (rise[:, ankle] < 0.1), ankle].max() < 0.3


def _skating_ratio(clip, *, loop: bool) -> float:
    """The issue's foot-skating measure: share of frames where a foot joint (ankle or
    toe) below 5 cm moves faster than 0.5 m/s on the ground plane."""
    skel = clip.skeleton
    _, gpos, _ = world(clip)
    speed = horizontal_speed(clip, gpos, loop=loop)
    feet = [skel.index(n) for n in ("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")]
    return float(((gpos[:, feet, 1] < 0.05) & (speed[:, feet] > 0.5)).any(axis=1).mean())


@pytest.mark.mocap
@pytest.mark.parametrize(
    ("name", "source"), [("walk", "walk_cmu_02_01.bvh"), ("run", "run_jog_cmu_02_03.bvh")]
)
def test_skating_ratio_is_no_worse_than_real_capture(clips, name, source):
    """No more than 0.02 above a real CMU clip of the same motion (the issue's target
    for the animator), measured the same way at the same frame rate."""
    real = read_bvh(mocap_dir() / source)[1:]  # frame 0 is CMU's T-pose
    real = resample(replace(real, positions=real.positions * UNIT_SCALES["cmu"]), 60.0)
    assert _skating_ratio(clips[name], loop=True) <= _skating_ratio(real, loop=False) + 0.02


def test_run_has_a_flight_phase_and_walk_has_none(clips):
    for name, flight in (("run", True), ("walk", False)):
        clip = clips[name]
        skel = clip.skeleton
        _, gpos, ends = world(clip)
        toes = [skel.index("LeftToeBase"), skel.index("RightToeBase")]
        feet = np.concatenate(
            [gpos[:, toes + [skel.index("LeftFoot"), skel.index("RightFoot")], 1], ends[:, :2, 1]],
            axis=1,
        )
        airborne = feet.min(axis=1) > 0.03
        assert (airborne.mean() >= 0.1) if flight else not airborne.any()


def test_crawl_plants_knees_and_hands(clips):
    clip = clips["crawl"]
    skel = clip.skeleton
    _, gpos, _ = world(clip)
    speed = horizontal_speed(clip, gpos, loop=True)
    for name in ("LeftLeg", "RightLeg", "LeftHand", "RightHand"):
        j = skel.index(name)
        low = gpos[:, j, 1] < gpos[:, j, 1].min() + 0.005
        assert low.mean() > 0.3, name
        assert speed[low, j].max() < 0.3, name
    # Body low and horizontal: hips under 0.6 m, the head above them.
    assert clip.root_positions[:, 1].max() < 0.6
    assert (gpos[:, skel.index("Head"), 1] > gpos[:, 0, 1]).all()


# -------------------------------------------------------------- on the spot, joins
@pytest.mark.parametrize("name", ["idle", "crouch_down", "crouch_hold", "crouch_up", "jump"])
def test_feet_stay_on_one_spot(clips, name):
    clip = clips[name]
    skel = clip.skeleton
    _, gpos, _ = world(clip)
    for foot in ("LeftToeBase", "RightToeBase"):
        j = skel.index(foot)
        on_ground = gpos[:, j, 1] < 0.025
        spot = gpos[on_ground, j][:, [0, 2]]
        assert np.ptp(spot, axis=0).max() < 0.005, foot


def _same_pose(a, b, *, tol_deg=0.01, tol_m=1e-4):
    angle = np.degrees(quat.angle_between(a.rotations[0], b.rotations[0])).max()
    return angle <= tol_deg and np.abs(a.root_positions[0] - b.root_positions[0]).max() <= tol_m


def test_crouch_clips_join_exactly_and_start_from_idle(clips):
    down, hold, up, idle = (clips[n] for n in ("crouch_down", "crouch_hold", "crouch_up", "idle"))
    assert _same_pose(down[-1:], hold[:1]) and _same_pose(up[:1], hold[:1])
    assert _same_pose(down[:1], idle[:1]) and _same_pose(up[-1:], idle[:1])
    assert idle.root_positions[0, 1] - hold.root_positions[0, 1] > 0.25  # a real crouch


def test_jump_starts_and_ends_in_the_idle_pose_and_flies(clips):
    jump, idle = clips["jump"], clips["idle"]
    assert _same_pose(jump[:1], idle[:1]) and _same_pose(jump[-1:], idle[:1])
    skel = jump.skeleton
    _, gpos, _ = world(jump)
    toes = gpos[:, [skel.index("LeftToeBase"), skel.index("RightToeBase")], 1].min(axis=1)
    air = toes > 0.05
    assert air.sum() >= 0.25 * jump.fps  # a quarter of a second off the ground
    rise = jump.root_positions[:, 1].max() - idle.root_positions[0, 1]
    assert 0.15 < rise < 0.5
    # Free fall while airborne: the root's vertical acceleration is -g.
    y = jump.root_positions[:, 1]
    acc = np.diff(y, 2) * jump.fps**2
    inner = air[1:-1] & air[:-2] & air[2:]
    # (positions are written to 0.1 mm: +-0.4 m/s^2 of rounding noise at 60 fps)
    assert inner.sum() >= 10
    np.testing.assert_allclose(acc[inner], -9.81, atol=0.5)
    assert acc[inner].mean() == pytest.approx(-9.81, abs=0.05)


# ------------------------------------------------------------------ joint ranges
# Anatomical angles (degrees) relative to the neutral standing pose, as intrinsic X-Z-Y
# Euler angles (flexion first, then ab/adduction, then twist): (joint, component, low,
# high); component 0 = about X (- is flexion of hip, shoulder and elbow, ankle
# dorsiflexion and toe extension; + is knee flexion), 1 = about Z, 2 = about Y.
LIMITS = [
    ("UpLeg", 0, -130.0, 30.0),
    ("UpLeg", 1, -45.0, 45.0),
    ("UpLeg", 2, -45.0, 45.0),
    ("Leg", 0, -5.0, 150.0),
    ("Leg", 1, -5.0, 5.0),
    ("Leg", 2, -5.0, 5.0),
    ("Foot", 0, -40.0, 55.0),
    ("ToeBase", 0, -60.0, 10.0),
    ("Arm", 0, -180.0, 60.0),
    ("ForeArm", 0, -150.0, 5.0),
    ("ForeArm", 1, -5.0, 5.0),
]


@pytest.mark.parametrize("name", CLIPS)
def test_joint_angles_within_human_limits(clips, generator, name):
    clip = clips[name]
    skel = clip.skeleton
    neutral = generator.NEUTRAL
    par = skel.parents[1:]
    anat = quat.mul(quat.mul(neutral[par], clip.rotations[:, 1:]), quat.inv(neutral[1:]))
    euler = quat.to_euler(anat, "XZY", degrees=True)
    for side in ("Left", "Right"):
        for part, comp, low, high in LIMITS:
            j = skel.index(side + part) - 1
            values = euler[:, j, comp]
            assert low <= values.min() and values.max() <= high, (side + part, comp)
    spine = [skel.index(n) - 1 for n in ("LowerBack", "Spine", "Spine1", "Neck1", "Head")]
    assert np.degrees(quat.angle(anat[:, spine])).max() <= 50.0
