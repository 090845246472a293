"""Tests of replay.motion.bvh on the real CMU cmu_clips and on small hand-made fixtures."""

from __future__ import annotations

import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from conftest import require_mocap
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from replay import limits
from replay.errors import BVHError, LimitError
from replay.motion import bvh, quat
from replay.motion.skeleton import Clip, Skeleton

DATA = Path(__file__).parent / "data"
# name -> Frames: header, from SOURCES.md in the mocap folder.
CMU_FRAMES = {
    "walk_cmu_02_01.bvh": 344,
    "walk_cmu_02_02.bvh": 299,
    "run_jog_cmu_02_03.bvh": 174,
    "walk_straight_cmu_12_01.bvh": 524,
    "jump_cmu_16_01.bvh": 323,
    "idle_weight_shift_cmu_140_07.bvh": 1236,
    "stand_still_cmu_113_21.bvh": 1368,
    "squat_bend_jumpingjacks_cmu_13_29.bvh": 4593,
    "walk_start_stop_cmu3dsmax_131_01.bvh": 994,
}
MAX_FILE = "walk_start_stop_cmu3dsmax_131_01.bvh"
ARM_ZXY = {
    "LeftShoulder",
    "LeftElbow",
    "LeftWrist",
    "lhand",
    "LFingers",
    "LThumb",
    "RightShoulder",
    "RightElbow",
    "RightWrist",
    "rhand",
    "RFingers",
    "RThumb",
}


def mocap(name: str) -> Path:
    return require_mocap(name)


@pytest.fixture(scope="module")
def cmu_clips() -> dict[str, Clip]:
    return {}


def cmu(cmu_clips: dict, name: str) -> Clip:
    if name not in cmu_clips:
        cmu_clips[name] = bvh.read_bvh(mocap(name))
    return cmu_clips[name]


def scipy_rotations(skeleton: Skeleton, channels: np.ndarray) -> np.ndarray:
    """Reference local rotations (F, J, 4) w-x-y-z from scipy, joint by joint."""
    out = np.zeros((len(channels), len(skeleton), 4))
    col = 0
    for j, chans in enumerate(skeleton.channels):
        angles = np.zeros((len(channels), 3))
        order = ""
        for name in chans:
            if name.endswith("rotation"):
                angles[:, len(order)] = channels[:, col]
                order += name[0]
            col += 1
        order += "".join(a for a in "XYZ" if a not in order)
        xyzw = Rotation.from_euler(order, angles, degrees=True).as_quat()
        out[:, j] = np.roll(xyzw, 1, axis=-1)
    return out


def max_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(quat.angle_between(a, b)).max())


def wrapped(deg: np.ndarray) -> np.ndarray:
    return (deg + 180.0) % 360.0 - 180.0


# --------------------------------------------------------------------------- real cmu_clips


@pytest.mark.parametrize("name", sorted(CMU_FRAMES))
def test_reads_cmu_clip(cmu_clips, name):
    clip = cmu(cmu_clips, name)
    skel = clip.skeleton
    assert clip.frames == CMU_FRAMES[name]
    assert len(skel) == 31 and len(skel.end_sites) == 7
    assert clip.fps == pytest.approx(1 / 0.0083333)
    assert skel.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Yrotation",
        "Xrotation",
    )
    for joint, chans in zip(skel.names[1:], skel.channels[1:], strict=True):
        expected = "ZXY" if name == MAX_FILE and joint in ARM_ZXY else "ZYX"
        assert "".join(c[0] for c in chans) == expected, joint
    np.testing.assert_allclose(np.linalg.norm(clip.rotations, axis=-1), 1.0, atol=1e-12)
    # Joints without position channels sit at their OFFSET in every frame.
    np.testing.assert_array_equal(
        clip.positions[:, 1:], np.broadcast_to(skel.offsets[1:], clip.positions[:, 1:].shape)
    )


@pytest.mark.mocap
@pytest.mark.parametrize("name", ["walk_cmu_02_01.bvh", MAX_FILE])
def test_rotations_match_scipy(name):
    skel, channels, fps = bvh.read_bvh_channels(mocap(name))
    clip = bvh.clip_from_channels(skel, channels, fps)
    assert max_angle_deg(clip.rotations, scipy_rotations(skel, channels)) < 1e-9
    np.testing.assert_array_equal(clip.root_positions, channels[:, :3])


def test_mb_skeletons_share_topology(cmu_clips):
    mb = [cmu(cmu_clips, n) for n in sorted(CMU_FRAMES) if n != MAX_FILE]
    assert all(c.skeleton.same_topology(mb[0].skeleton) for c in mb)
    assert not cmu(cmu_clips, MAX_FILE).skeleton.same_topology(mb[0].skeleton)


@pytest.mark.parametrize("name", sorted(CMU_FRAMES))
def test_tpose_frame(cmu_clips, name):
    clip = cmu(cmu_clips, name)
    assert bvh.has_tpose_frame(clip) is (name != MAX_FILE)
    assert not bvh.has_tpose_frame(clip[1:])


@pytest.mark.parametrize("name", sorted(CMU_FRAMES))
def test_round_trip_cmu(cmu_clips, name, tmp_path):
    original = cmu(cmu_clips, name)
    _, channels, _ = bvh.read_bvh_channels(mocap(name))
    out = tmp_path / name
    bvh.write_bvh(out, original)
    again = bvh.read_bvh(out)
    a, b = original.skeleton, again.skeleton
    assert (a.names, a.channels) == (b.names, b.channels)
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    assert [(p, o.tolist()) for p, o in a.end_sites] == [(p, o.tolist()) for p, o in b.end_sites]
    assert again.fps == pytest.approx(original.fps, rel=1e-10)
    assert max_angle_deg(original.rotations, again.rotations) < 1e-5
    np.testing.assert_allclose(again.positions, original.positions, atol=5e-7)
    # The CMU angles keep their middle angle within +-90 deg, so the values come back as
    # written (modulo 360), to the 6 decimals written.
    _, written, _ = bvh.read_bvh_channels(out)
    assert np.abs(wrapped(written - channels)).max() < 6e-7
    # Write-read-write is stable to the digit.
    bvh.write_bvh(tmp_path / "twice.bvh", again)
    assert (tmp_path / "twice.bvh").read_bytes() == out.read_bytes()


def test_crlf_and_lf_copies_read_alike(cmu_clips):
    """140_07 is CRLF with four LF lines; 13_29 is LF only; both read to the same layout."""
    crlf = mocap("idle_weight_shift_cmu_140_07.bvh").read_bytes()
    assert b"\r\n" in crlf and re.search(rb"[^\r]\n", crlf)
    lf = bvh.parse_bvh(crlf.replace(b"\r\n", b"\n"), source="lf.bvh")
    cr = bvh.parse_bvh(crlf.replace(b"\r\n", b"\r"), source="cr.bvh")
    clip = cmu(cmu_clips, "idle_weight_shift_cmu_140_07.bvh")
    for other in (lf, cr):
        assert other.skeleton.names == clip.skeleton.names
        np.testing.assert_array_equal(other.rotations, clip.rotations)


# --------------------------------------------------------------------------- odd files


def test_odd_names_and_layouts():
    clip = bvh.read_bvh(DATA / "odd_names_and_layouts.bvh")
    skel = clip.skeleton
    assert skel.names == (
        "Pelvis",
        "Left Arm",
        "Lower Arm",
        "Slider",
        "Fixed",
        "NoChannels",
        "Twist",
    )
    np.testing.assert_array_equal(skel.parents, [-1, 0, 1, 0, 3, 4, 5])
    assert skel.channels == (
        ("Yrotation", "Xrotation", "Zrotation"),
        ("Zrotation", "Xposition", "Yrotation", "Yposition", "Xrotation", "Zposition"),
        ("Xrotation", "Yrotation"),
        ("Yposition",),
        (),
        (),
        ("Zrotation",),
    )
    assert [(p, o.tolist()) for p, o in skel.end_sites] == [(2, [0, -2, 0]), (6, [0, 0.1, 0])]
    assert clip.frames == 3  # blank data lines are not frames
    assert clip.fps == pytest.approx(1 / 0.0083333)
    assert not np.signbit(skel.offsets[0, 2]) or skel.offsets[0, 2] == 0
    # Rotation-only root stays at its OFFSET; a Yposition-only joint keeps OFFSET x and z.
    np.testing.assert_array_equal(clip.positions[:, 0], [[1, 2.5, 0]] * 3)
    np.testing.assert_array_equal(clip.positions[:, 1], [[1, 2, 3], [0, 0, 0], [-10, 0.5, -3.25]])
    np.testing.assert_array_equal(clip.positions[:, 3], [[0, 1.5, 0], [0, 0, 0], [0, -7, 0]])
    np.testing.assert_array_equal(
        clip.positions[:, 4:], np.broadcast_to(skel.offsets[4:], (3, 3, 3))
    )
    _, channels, _ = bvh.read_bvh_channels(DATA / "odd_names_and_layouts.bvh")
    assert max_angle_deg(clip.rotations, scipy_rotations(skel, channels)) < 1e-9
    np.testing.assert_array_equal(clip.rotations[:, 4:6], quat.identity((3, 2)))


def test_odd_layouts_round_trip(tmp_path):
    clip = bvh.read_bvh(DATA / "odd_names_and_layouts.bvh")
    bvh.write_bvh(tmp_path / "odd.bvh", clip)
    again = bvh.read_bvh(tmp_path / "odd.bvh")
    assert again.skeleton.names == clip.skeleton.names
    assert again.skeleton.channels == clip.skeleton.channels
    assert max_angle_deg(clip.rotations, again.rotations) < 1e-5
    np.testing.assert_allclose(again.positions, clip.positions, atol=1e-9)
    # Partial rotation layouts come back as written (mod 360) whatever the angles; the
    # full ones do where the middle angle is within +-90 deg (frames 0 and 1 here).
    _, before, _ = bvh.read_bvh_channels(DATA / "odd_names_and_layouts.bvh")
    _, after, _ = bvh.read_bvh_channels(tmp_path / "odd.bvh")
    assert np.abs(wrapped(after[:2] - before[:2])).max() < 1e-9
    assert np.abs(wrapped(after[:, 9:] - before[:, 9:])).max() < 1e-9


def test_lone_cr_line_endings():
    cr = bvh.read_bvh(DATA / "odd_cr_only.bvh")
    lf = bvh.parse_bvh((DATA / "odd_cr_only.bvh").read_bytes().replace(b"\r", b"\n"))
    assert cr.skeleton.names == ("Hips", "Spine") and cr.frames == 2
    np.testing.assert_array_equal(cr.rotations, lf.rotations)
    assert cr.fps == pytest.approx(1 / 0.0333333)


def test_parse_bvh_accepts_str_and_names_the_source():
    text = (DATA / "bad_frame_token.bvh").read_text()
    with pytest.raises(BVHError, match=r"^walk\.bvh:20: "):
        bvh.parse_bvh(text, source="walk.bvh")
    with pytest.raises(BVHError, match=r"^<string>:20: "):
        bvh.parse_bvh(text)


@pytest.mark.parametrize("newline", [b"\n", b"\r\n", b"\r"])
def test_line_numbers_count_every_line_ending(newline):
    data = (DATA / "bad_frame_token.bvh").read_bytes().replace(b"\n", newline)
    with pytest.raises(BVHError, match=r"^x\.bvh:20: expected a number on frame line 2"):
        bvh.parse_bvh(data, source="x.bvh")


# --------------------------------------------------------------------------- errors

ERRORS = {
    "bad_binary": r"^bad_binary\.bvh: expected a BVH text file, got binary data",
    "bad_no_hierarchy": r"^bad_no_hierarchy\.bvh:1: expected 'HIERARCHY' at the start of a "
    r"BVH file, got 'HIERACHY'",
    "bad_no_root": r":2: expected 'ROOT' after HIERARCHY, got 'JOINT'",
    "bad_joint_no_name": r":6: expected a joint name after JOINT, got end of line",
    "bad_missing_open_brace": r":7: expected '\{' after JOINT Spine, got 'OFFSET'",
    "bad_unclosed_brace": r":15: unbalanced braces: expected '\}' to close ROOT 'Hips' "
    r"\(opened at line 2\), got 'MOTION'",
    "bad_extra_brace": r":16: unbalanced braces: expected 'MOTION' after the ROOT block, got "
    r"an extra '\}'",
    "bad_two_offsets": r":9: expected one OFFSET in JOINT 'Spine', got a second one",
    "bad_two_channels": r":10: expected one CHANNELS line in JOINT 'Spine', got a second one",
    "bad_missing_offset": r":13: expected OFFSET in JOINT 'Spine' \(opened at line 6\), got '\}'",
    "bad_offset_count": r":8: expected 3 numbers after OFFSET, got 2 \('0.0 1.5'\)",
    "bad_offset_number": r":8: expected a finite number after OFFSET, got 'five'",
    "bad_channel_count": r":9: expected a channel count after CHANNELS, got 'three'",
    "bad_channel_names_count": r":9: expected 3 channel names after CHANNELS 3, got 2 "
    r"\('Zrotation Xrotation'\)",
    "bad_unknown_channel": r":9: expected a channel name \(Xposition, .*Zrotation\), got "
    r"'Wrotation'",
    "bad_duplicate_channel": r":9: expected each channel once per joint, got Zrotation twice",
    "bad_unknown_keyword": r":9: expected OFFSET, CHANNELS, JOINT, End Site or '\}' in JOINT "
    r"'Spine', got 'SCALE'",
    "bad_end_site_channels": r":13: expected OFFSET or '\}' in End Site of 'Spine', "
    r"got 'CHANNELS'",
    "bad_end_no_site": r":10: expected 'End Site', got 'End Effector'",
    "bad_duplicate_joint": r":6: expected unique joint names, got 'Hips' twice",
    "bad_no_channels": r":2: expected CHANNELS on at least one joint, got none",
    "bad_no_motion": r":15: expected 'MOTION' after the hierarchy, got end of file",
    "bad_motion_trailing": r":16: expected nothing after MOTION on its line, got 'Frames: 2'",
    "bad_no_frames_line": r":17: expected 'Frames: <count>' after MOTION, got 'Frame Time: "
    r"0.0333333'",
    "bad_frames_value": r":17: expected a whole number of frames after 'Frames:', got 'two'",
    "bad_no_frame_time": r":18: expected 'Frame Time: <seconds>' after 'Frames:', got '1.0 17.0",
    "bad_frame_time_value": r":18: expected a number of seconds after 'Frame Time:', got 'fast'",
    "bad_frame_time_zero": r":18: expected a Frame Time > 0 seconds, got '0.0'",
    "bad_empty_motion": r":18: expected frame data after 'Frame Time:', got no frames "
    r"\(empty MOTION section\)",
    "bad_frames_mismatch": r":17: expected 3 frames as 'Frames:' says, got 2 data lines",
    "bad_frames_huge": r":17: expected 999999999 frames as 'Frames:' says, got 2 data lines",
    "bad_frame_short": r":20: expected 9 numbers on frame line 2 \(one per channel\), got 8",
    "bad_frame_long": r":20: expected 9 numbers on frame line 2 \(one per channel\), got 10",
    "bad_frame_token": r":20: expected a number on frame line 2, got '2l.0' \(value 5\)",
    "bad_frame_nan": r":20: expected a finite number on frame line 2, got 'nan' \(value 5\)",
}


def test_every_bad_fixture_is_pinned():
    assert {p.stem for p in DATA.glob("bad_*.bvh")} == set(ERRORS)


@pytest.mark.parametrize("stem", sorted(ERRORS))
def test_bad_file(stem):
    with pytest.raises(BVHError, match=ERRORS[stem]) as info:
        bvh.read_bvh(DATA / f"{stem}.bvh")
    assert str(info.value).startswith(f"{stem}.bvh")


def test_huge_frame_count_allocates_only_for_the_data():
    tracemalloc.start()
    try:
        with pytest.raises(BVHError, match="999999999 frames"):
            bvh.read_bvh(DATA / "bad_frames_huge.bvh")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2**20


def test_missing_file():
    with pytest.raises(BVHError, match=r"^nope\.bvh: cannot read: No such file"):
        bvh.read_bvh(DATA / "nope.bvh")


def test_non_ascii_bytes_in_frames_are_a_bvh_error():
    data = (DATA / "bad_frame_token.bvh").read_bytes().replace(b"2l.0", b"2\xe9.0")
    with pytest.raises(
        BVHError,
        match=r"^u\.bvh:20: expected a number on frame line 2, "
        r"got '2\xe9.0'",
    ):
        bvh.parse_bvh(data, source="u.bvh")


# ------------------------------------------------------- writing (see test_bvh_writer)
def test_euler_written_continuously_through_the_middle_limit():
    """A sweep of the middle angle past 90 deg: the canonical branch would jump by 180 deg
    in the other two angles; the writer keeps every step small and is stable."""
    n = 200
    angles = np.stack([np.full(n, 30.0), np.linspace(60, 130, n), np.full(n, -40.0)], axis=1)
    clip = Clip(
        Skeleton(("a",), [-1], [[0, 0, 0]], [("Zrotation", "Xrotation", "Yrotation")]),
        quat.from_euler(angles, "ZXY", degrees=True)[:, None],
        np.zeros((n, 1, 3)),
        30.0,
    )
    written = bvh.channels_from_clip(clip)
    assert np.abs(np.diff(written, axis=0)).max() < 1.0
    np.testing.assert_allclose(wrapped(written - angles), 0, atol=1e-9)
    again = bvh.parse_bvh(bvh.format_bvh(clip))
    assert bvh.format_bvh(again) == bvh.format_bvh(clip)


LAYOUT = st.lists(
    st.sampled_from(["Xrotation", "Yrotation", "Zrotation", "Xposition", "Yposition", "Zposition"]),
    unique=True,
    max_size=6,
)


@settings(max_examples=60, deadline=None)
@given(
    layouts=st.lists(LAYOUT, min_size=1, max_size=4),
    seed=st.integers(0, 2**32 - 1),
    frames=st.integers(1, 5),
)
def test_random_layouts_round_trip(layouts, seed, frames):
    if not any(layouts):
        layouts = [["Yrotation"]] + layouts[1:]
    n = len(layouts)
    rng = np.random.default_rng(seed)
    skel = Skeleton(
        [f"j {i}" for i in range(n)],
        [-1] + list(range(n - 1)),
        rng.normal(size=(n, 3)).round(3),
        layouts,
        ((n - 1, np.ones(3)),),
    )
    channels = rng.uniform(-400, 400, size=(frames, sum(map(len, layouts)))).round(4)
    clip = bvh.clip_from_channels(skel, channels, 24.0)
    assert max_angle_deg(clip.rotations, scipy_rotations(skel, channels)) < 1e-9
    again = bvh.parse_bvh(bvh.format_bvh(clip, decimals=6))
    assert again.skeleton.channels == skel.channels
    np.testing.assert_array_equal(again.skeleton.offsets, skel.offsets)
    assert max_angle_deg(clip.rotations, again.rotations) < 1e-5
    np.testing.assert_allclose(again.positions, clip.positions, atol=1e-6)
    assert bvh.format_bvh(again) == bvh.format_bvh(clip)
    # Positions, and angles of joints with fewer than 3 rotation channels, come back as
    # given (mod 360); 3-angle joints may come back on the other Euler branch.
    exact = [
        name.endswith("position") or sum(c.endswith("rotation") for c in chans) < 3
        for chans in layouts
        for name in chans
    ]
    written = bvh.channels_from_clip(again)
    assert np.abs(wrapped(written - channels)[:, exact]).max(initial=0) < 1e-6


def test_bom_and_header_spellings():
    text = (DATA / "odd_cr_only.bvh").read_bytes().replace(b"\r", b"\n")
    text = text.replace(b"Frames: 2", b"frames:2").replace(b"Frame Time:", b"FRAME  TIME :")
    text = text.replace(b"ROOT Hips\n{", b"ROOT Hips{").replace(b"\t}\n}", b"\t}}")
    clip = bvh.parse_bvh(b"\xef\xbb\xbf" + text)
    assert clip.frames == 2 and clip.fps == pytest.approx(1 / 0.0333333)
    assert clip.skeleton.names == ("Hips", "Spine")


def test_tpose_needs_whole_degrees_and_a_jump():
    skel = Skeleton(
        ("a", "b"),
        [-1, 0],
        np.zeros((2, 3)),
        [("Zrotation", "Xrotation", "Yrotation"), ("Xrotation",)],
    )
    rest_then_motion = np.array([[0, 0, 0, 0], [40.25, -3.5, 2.75, 1.5], [40.5, -3.25, 3, 1.5]])
    assert bvh.has_tpose_frame(bvh.clip_from_channels(skel, rest_then_motion, 30.0))
    smooth = rest_then_motion.copy()
    smooth[0] = [1, 0, 0, 0]  # whole degrees, but frame 1 is close by
    smooth[1] = [1.25, 0.5, 0.25, 0.5]
    assert not bvh.has_tpose_frame(bvh.clip_from_channels(skel, smooth, 30.0))
    keyed = rest_then_motion.round()  # every frame whole: nothing stands out
    assert not bvh.has_tpose_frame(bvh.clip_from_channels(skel, keyed, 30.0))
    assert not bvh.has_tpose_frame(bvh.clip_from_channels(skel, rest_then_motion[:1], 30.0))


@pytest.mark.parametrize(
    ("token", "kind"),
    [
        ("1e999", "a finite number"),
        ("-inf", "a finite number"),
        ("1_0", "a number"),
        ("0x1A", "a number"),
    ],
)
def test_frame_token_kinds(token, kind):
    data = (DATA / "bad_frame_token.bvh").read_bytes().replace(b"2l.0", token.encode())
    with pytest.raises(BVHError, match=rf":20: expected {kind} on frame line 2, got '{token}'"):
        bvh.parse_bvh(data, source="t.bvh")


# ------------------------------------------------------ extreme values, long input
def nested_bvh(joints: int, *, frame_time: str = "0.033333") -> str:
    """A chain of ``joints`` joints, each nested in the one before (one frame)."""
    lines = [
        "HIERARCHY",
        "ROOT j0",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 3 Zrotation Xrotation Yrotation",
    ]
    for i in range(1, joints):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * joints
    lines += ["MOTION", "Frames: 1", f"Frame Time: {frame_time}", " ".join(["0"] * (3 * joints))]
    return "\n".join(lines) + "\n"


def test_depth_up_to_the_joint_limit_reads():
    clip = bvh.parse_bvh(nested_bvh(1000), source="deep.bvh")
    assert len(clip.skeleton) == 1000 and clip.skeleton.parents[-1] == 998


def test_more_joints_than_the_limit_are_refused_where_they_start():
    # Joint 1,001 opens on line 2 + 4 * 1000.
    with pytest.raises(
        LimitError,
        match=r"^deep\.bvh:4002: 1,001 joints or more; the limit is 1,000 joints "
        r"\(raise it with --limit joints=N\)$",
    ):
        bvh.parse_bvh(nested_bvh(1001), source="deep.bvh")
    with limits.using(joints=1001):
        assert len(bvh.parse_bvh(nested_bvh(1001)).skeleton) == 1001


def test_a_line_of_many_tokens_is_read_in_one_pass():
    # A joint name may hold spaces; 200,000 of them once took a pop(0) per token.
    name = " ".join(["x"] * 200_000)
    clip = bvh.parse_bvh(nested_bvh(2).replace("JOINT j1", f"JOINT {name}"))
    assert clip.skeleton.names[1] == name


@pytest.mark.parametrize("frame_time", ["1e-300", "0.00001"])
def test_frame_rates_past_the_limit_are_refused_at_the_frame_time(frame_time):
    with pytest.raises(LimitError, match=rf"fast\.bvh:\d+: .* fps \(Frame Time: {frame_time} s\)"):
        bvh.parse_bvh(nested_bvh(2, frame_time=frame_time), source="fast.bvh")


def test_echoed_tokens_are_cut_and_on_one_line():
    long = "x" * 1_000_000
    text = nested_bvh(2).replace("OFFSET 0 1 0", f"OFFSET 0 1 {long}", 1)
    with pytest.raises(BVHError) as err:
        bvh.parse_bvh(text, source="long.bvh")
    message = str(err.value)
    assert len(message) < 200 and "\n" not in message and "xxx…" in message
    # A CR-only file whose hierarchy is broken: the message shows a line, not the file.
    cr = nested_bvh(2).replace("OFFSET 0 1 0", "OFFSET 0 1", 1).replace("\n", "\r") * 2000
    with pytest.raises(BVHError) as err:
        bvh.parse_bvh(cr, source="cr.bvh")
    assert len(str(err.value)) < 200


def test_a_file_name_with_a_line_break_stays_on_one_line(tmp_path):
    path = tmp_path / "two\nlines.bvh"
    path.write_text("HIERARCHY\nROOT\n")
    with pytest.raises(BVHError, match=r"^two\\nlines\.bvh:2: expected a joint name") as err:
        bvh.read_bvh(path)
    assert "\n" not in str(err.value)
