"""Writing BVH files (replay.motion.bvh.writer): text layout, atomic writes, checks."""

from pathlib import Path

import numpy as np
import pytest

from replay.errors import BVHError
from replay.motion import bvh, quat
from replay.motion.skeleton import Clip, Skeleton

DATA = Path(__file__).parent / "data"


def small_clip() -> Clip:
    return bvh.read_bvh(DATA / "odd_cr_only.bvh")


def test_write_failure_leaves_target_and_folder_untouched(tmp_path):
    target = tmp_path / "keep.bvh"
    target.write_text("precious")
    with pytest.raises(BVHError, match="expected decimals as a whole number 0-17, got -1"):
        bvh.write_bvh(target, small_clip(), decimals=-1)
    clip = small_clip()
    bad = Skeleton(
        ("Hips", "Sp{ne"), clip.skeleton.parents, clip.skeleton.offsets, clip.skeleton.channels
    )
    with pytest.raises(
        BVHError,
        match=r"expected joint names that read back the same .*"
        r"'Sp\{ne'",
    ):
        bvh.write_bvh(target, Clip(bad, clip.rotations, clip.positions, clip.fps))
    assert target.read_text() == "precious"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.bvh"]


def test_write_into_missing_folder(tmp_path):
    with pytest.raises(BVHError, match=r"^x\.bvh: cannot write: No such file"):
        bvh.write_bvh(tmp_path / "missing" / "x.bvh", small_clip())


def test_write_needs_frames_channels_and_finite_values(tmp_path):
    clip = small_clip()
    with pytest.raises(BVHError, match="expected a clip with at least one frame, got none"):
        bvh.write_bvh(tmp_path / "x.bvh", clip[0:0])
    still = Skeleton(clip.skeleton.names, clip.skeleton.parents, clip.skeleton.offsets, ((), ()))
    with pytest.raises(BVHError, match="expected a skeleton with at least one channel"):
        bvh.write_bvh(tmp_path / "x.bvh", Clip(still, clip.rotations, clip.positions, 30.0))
    rotations = clip.rotations.copy()
    rotations[1, 1, 0] = np.nan
    with pytest.raises(BVHError, match="got NaN or inf at frame 1, joint 'Spine'"):
        bvh.write_bvh(tmp_path / "x.bvh", Clip(clip.skeleton, rotations, clip.positions, 30.0))
    assert not list(tmp_path.iterdir())


def test_write_decimals():
    text = bvh.format_bvh(small_clip(), decimals=2)
    assert text.splitlines()[-1] == "1.50 17.10 -2.50 11.00 21.00 31.00 -6.00 16.00 26.00"


def test_format_writes_the_hierarchy_depth_first_with_end_sites():
    skel = Skeleton(
        ("Hips", "Left Leg", "Spine"),
        [-1, 0, 0],
        [[0, 0, 0], [1, -2, 0], [0, 3, 0]],
        [
            ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
            (),
            ("Yrotation",),
        ],
        ((1, np.array([0.0, -1.0, 0.0])), (2, np.array([0.0, 1.0, 0.0]))),
    )
    rot = quat.identity((2, 3))
    rot[1, 2] = quat.from_euler([0.0, 90.0, 0.0], "XYZ", degrees=True)
    pos = np.broadcast_to(skel.offsets, (2, 3, 3)).copy()
    pos[:, 0] = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    text = bvh.format_bvh(Clip(skel, rot, pos, 25.0), decimals=3)
    lines = [line.strip() for line in text.splitlines()]
    assert lines[:3] == ["HIERARCHY", "ROOT Hips", "{"]
    assert lines.index("JOINT Left Leg") < lines.index("End Site") < lines.index("JOINT Spine")
    assert "CHANNELS 0" in lines  # a joint without channels keeps its (empty) layout
    assert lines[lines.index("MOTION") + 1 :] == [
        "Frames: 2",
        "Frame Time: 0.04",
        "1.000 2.000 3.000 0.000 0.000 0.000 0.000",
        "4.000 5.000 6.000 0.000 0.000 0.000 90.000",
    ]
    again = bvh.parse_bvh(text)
    assert again.skeleton.names == skel.names and again.skeleton.channels == skel.channels
    assert np.all(quat.angle_between(again.rotations, rot) < 1e-9)


def test_write_is_atomic_and_reads_back(tmp_path):
    clip = small_clip()
    path = tmp_path / "out.bvh"
    path.write_text("old")
    bvh.write_bvh(path, clip)
    assert [p.name for p in tmp_path.iterdir()] == ["out.bvh"]  # no temporary left
    again = bvh.read_bvh(path)
    assert again.frames == clip.frames and again.skeleton.names == clip.skeleton.names
    np.testing.assert_allclose(again.positions, clip.positions, atol=1e-6)
