import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from capped import refused, run_capped
from clips import release_2008
from conftest import require_mocap

from replay.cli import main
from replay.motion import demo, joins, quat
from replay.motion.bvh import has_tpose_frame, read_bvh, write_bvh
from replay.motion.skeleton import Clip, Skeleton

ROOT = Path(__file__).resolve().parents[1]
WALK, JUMP = "walk_cmu_02_01.bvh", "jump_cmu_16_01.bvh"
RUN, WALK2 = "run_jog_cmu_02_03.bvh", "walk_cmu_02_02.bvh"
MAX3DS = "walk_start_stop_cmu3dsmax_131_01.bvh"


def cmu(name: str) -> str:
    return str(require_mocap(name))


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def metre_clip(frames=20) -> Clip:
    """A 1.75 m stick figure in metres: hips, spine, head; legs either side."""
    names = ["Hips", "Spine", "Head", "LeftLeg", "RightLeg"]
    offsets = [[0, 0, 0], [0, 0.3, 0], [0, 0.45, 0], [0.1, -0.5, 0], [-0.1, -0.5, 0]]
    channels = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")] + [
        ("Zrotation", "Xrotation", "Yrotation")
    ] * 4
    skel = Skeleton(
        names,
        [-1, 0, 1, 0, 0],
        offsets,
        channels,
        end_sites=(
            (2, np.array([0, 0.2, 0.0])),
            (3, np.array([0, -0.3, 0.0])),
            (4, np.array([0, -0.3, 0.0])),
        ),
    )
    t = np.arange(frames) / 30.0
    rot = quat.from_euler(
        np.stack([0.2 * np.sin(3 * t)] * 3, -1)[:, None] * np.ones((1, 5, 1)), "ZXY"
    )
    pos = np.broadcast_to(skel.offsets, (frames, 5, 3)).copy()
    pos[:, 0] = np.stack([0 * t, 0.8 + 0 * t, 1.2 * t], -1)
    return Clip(skel, rot, pos, 30.0)


# ------------------------------------------------------------------------------ info
@pytest.mark.mocap
def test_info_text(capsys):
    code, out, err = run(capsys, "bvh", "info", cmu(WALK))
    assert code == 0 and err == ""
    assert "walk_cmu_02_01.bvh: 31 joints, 7 End Sites, 96 channels" in out
    assert "frames: 344 at 120 fps (2.858 s)" in out
    assert "height: 1.42 m (25.22 units of 0.0564444 m, cmu)" in out
    assert "T-pose frame 0: yes" in out


@pytest.mark.mocap
def test_info_json(capsys):
    code, out, _ = run(capsys, "bvh", "info", cmu(JUMP), "--json")
    facts = json.loads(out)
    assert code == 0
    assert facts["joints"] == 31 and facts["channels"] == 96 and facts["frames"] == 323
    assert facts["fps"] == pytest.approx(120.0, rel=1e-5)
    assert facts["duration_seconds"] == pytest.approx(322 / facts["fps"])
    assert facts["units"] == "cmu" and 1.3 < facts["height_m"] < 1.9
    assert facts["has_tpose_frame"] is True and facts["joint_names"][0] == "Hips"


def test_info_detects_metres_and_accepts_a_given_scale(tmp_path, capsys):
    path = tmp_path / "stick.bvh"
    write_bvh(path, metre_clip())
    facts = json.loads(run(capsys, "bvh", "info", path, "--json")[1])
    assert facts["units"] == "m" and facts["height_m"] == pytest.approx(1.75)
    assert facts["has_tpose_frame"] is False
    given = json.loads(run(capsys, "bvh", "info", path, "--json", "--metres-per-unit", "2")[1])
    assert given["units"] == "given" and given["height_m"] == pytest.approx(3.5)


# ------------------------------------------------------------------- join, blend, ...
@pytest.mark.mocap
def test_join_walk_jump_writes_a_clip_that_reads_back(tmp_path, capsys):
    out_path = tmp_path / "walk_jump.bvh"
    code, out, err = run(capsys, "bvh", "join", cmu(WALK), cmu(JUMP), "-o", out_path)
    assert code == 0 and err == ""
    back = read_bvh(out_path)
    fade = round(joins.DEFAULT_TRANSITION * back.fps)
    assert back.frames == 343 + 322 - fade
    assert f"wrote {out_path}: {back.frames} frames at 120 fps" in out
    assert "jump_cmu_16_01.bvh from 1.858 s: fade 1.000 s; root step" in out
    expected, _ = joins.join_seams(read_bvh(cmu(WALK)), read_bvh(cmu(JUMP)))
    assert np.all(quat.angle_between(back.rotations, expected.rotations) < 1e-5)
    assert np.allclose(back.positions, expected.positions, atol=1e-5)
    text = out_path.read_text()
    assert text.startswith("HIERARCHY\nROOT Hips\n") and f"\nFrames: {back.frames}\n" in text
    assert not [p for p in tmp_path.iterdir() if p.name != "walk_jump.bvh"]  # no temp file


@pytest.mark.mocap
def test_join_three_clips_with_fps_and_transition(tmp_path, capsys):
    out_path = tmp_path / "wrw.bvh"
    code, out, _ = run(
        capsys,
        "bvh",
        "join",
        cmu(WALK),
        cmu(RUN),
        cmu(WALK2),
        "-o",
        out_path,
        "--fps",
        "30",
        "--transition",
        "0.5",
    )
    assert code == 0 and out.count(" from ") == 2
    back = read_bvh(out_path)
    assert back.fps == pytest.approx(30.0)
    assert back.duration == pytest.approx((343 + 173 + 298 - 3 - 120) / 120.00048, abs=0.04)


@pytest.mark.mocap
def test_join_hard_cut(tmp_path, capsys):
    out_path = tmp_path / "cut.bvh"
    assert (
        run(capsys, "bvh", "join", cmu(WALK), cmu(JUMP), "-o", out_path, "--transition", "0")[0]
        == 0
    )
    assert read_bvh(out_path).frames == 343 + 322


@pytest.mark.mocap
def test_blend_writes_shortest_length(tmp_path, capsys):
    out_path = tmp_path / "blend.bvh"
    code, out, _ = run(
        capsys,
        "bvh",
        "blend",
        cmu(WALK),
        cmu(WALK2),
        cmu(RUN),
        "--weights",
        "0.5,0.3,0.2",
        "-o",
        out_path,
    )
    assert code == 0
    back = read_bvh(out_path)
    assert back.frames == 173 and not has_tpose_frame(back)
    assert "wrote" in out


@pytest.mark.mocap
def test_resample_keeps_or_drops_the_tpose(tmp_path, capsys):
    kept, dropped = tmp_path / "kept.bvh", tmp_path / "dropped.bvh"
    assert run(capsys, "bvh", "resample", cmu(WALK), "--fps", "30", "-o", kept)[0] == 0
    assert (
        run(capsys, "bvh", "resample", cmu(WALK), "--fps", "30", "-o", dropped, "--drop-tpose")[0]
        == 0
    )
    a, b = read_bvh(kept), read_bvh(dropped)
    assert a.fps == pytest.approx(30.0) and b.frames == 86 and a.frames == 87
    assert has_tpose_frame(a) and not has_tpose_frame(b)
    walk = read_bvh(cmu(WALK))
    assert np.all(quat.angle_between(b.rotations[1], walk.rotations[5]) < 1e-5)


# ---------------------------------------------------------------------------- errors
@pytest.mark.mocap
def test_join_other_topology_is_one_line_exit_1(tmp_path, capsys):
    code, out, err = run(capsys, "bvh", "join", cmu(WALK), cmu(MAX3DS), "-o", tmp_path / "x.bvh")
    assert code == 1 and out == ""
    assert err.count("\n") == 1
    assert err.startswith(
        "replay: error: MotionError: walk_start_stop_cmu3dsmax_131_01.bvh "
        "has a different skeleton from walk_cmu_02_01.bvh and cannot be mapped by joint "
        "name: only 9 of 31 joints found by name"
    )
    assert not (tmp_path / "x.bvh").exists()


@pytest.mark.mocap
def test_join_and_blend_across_database_releases_map_joints_by_name(tmp_path, capsys):
    # A 2008-release-style clip (finger leaves named LFingers, a thumb missing, an extra
    # toe tip) made from a real take: joined and blended onto the older release's rig.
    other = tmp_path / "jump_2008.bvh"
    write_bvh(other, release_2008(read_bvh(cmu(JUMP))))
    expected = (
        "mapped jump_2008.bvh onto walk_cmu_02_01.bvh's skeleton by joint name: 28 of 31 "
        "joints matched; at rest: LeftHandIndex1, RightHandIndex1, RThumb; dropped: "
        "LeftToeTip, LFingers, RFingers; root scaled x"
    )
    code, out, err = run(capsys, "bvh", "join", cmu(WALK), other, "-o", tmp_path / "j.bvh")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith(expected) and lines[1].startswith("wrote ")
    joined = read_bvh(tmp_path / "j.bvh")
    assert joined.skeleton.names == read_bvh(cmu(WALK)).skeleton.names
    assert "seam figures not measured" not in out
    code, out, err = run(
        capsys, "bvh", "blend", cmu(WALK), other, "--weights", "0.5,0.5", "-o", tmp_path / "b.bvh"
    )
    assert code == 0, err
    assert out.splitlines()[0].startswith(expected)
    assert read_bvh(tmp_path / "b.bvh").frames == read_bvh(cmu(JUMP)).frames - 1


@pytest.mark.mocap
def test_bad_bvh_names_file_and_line(tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    code, _, err = run(capsys, "bvh", "join", bad, cmu(WALK), "-o", tmp_path / "o.bvh")
    assert code == 1 and "BVHError: bad.bvh:4:" in err and err.count("\n") == 1


@pytest.mark.mocap
def test_missing_input_and_missing_output_folder(tmp_path, capsys):
    code, _, err = run(capsys, "bvh", "info", tmp_path / "nope.bvh")
    assert code == 1 and "nope.bvh: cannot read" in err
    code, _, err = run(
        capsys,
        "bvh",
        "resample",
        cmu(WALK),
        "--fps",
        "30",
        "-o",
        tmp_path / "no" / "such" / "dir.bvh",
    )
    assert code == 1 and "OutputError: dir.bvh: folder " in err and "does not exist" in err


@pytest.mark.mocap
def test_never_overwrites_input_or_existing_output(tmp_path, capsys):
    src = tmp_path / "walk.bvh"
    shutil.copyfile(cmu(WALK), src)
    before = src.read_bytes()
    code, _, err = run(capsys, "bvh", "resample", src, "--fps", "30", "-o", src, "--force")
    assert code == 1 and "walk.bvh: the output is an input file" in err
    assert src.read_bytes() == before
    out = tmp_path / "out.bvh"
    out.write_text("mine")
    code, _, err = run(capsys, "bvh", "resample", src, "--fps", "30", "-o", out)
    assert code == 1 and "out.bvh: exists; pass --force to replace it" in err
    assert out.read_text() == "mine"
    assert run(capsys, "bvh", "resample", src, "--fps", "30", "-o", out, "--force")[0] == 0
    assert read_bvh(out).fps == pytest.approx(30.0)


@pytest.mark.mocap
@pytest.mark.parametrize(
    "weights, code, message",
    [
        ("0.5,x", 2, "expected comma-separated numbers such as 0.5,0.5, got '0.5,x'"),
        ("0.5", 1, "--weights gives 1 numbers for 2 clips; give one per clip"),
        ("1,-1", 1, "MotionError: blend: weights must be >= 0, got -1"),
        ("0,0", 1, "MotionError: blend: weights must not all be zero"),
    ],
)
def test_blend_weight_errors(tmp_path, capsys, weights, code, message):
    args = ["bvh", "blend", cmu(WALK), cmu(WALK2), "--weights", weights, "-o", tmp_path / "b.bvh"]
    if code == 2:
        with pytest.raises(SystemExit) as exit_info:
            main([str(a) for a in args])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
    else:
        got, _, err = run(capsys, *args)
        assert got == code
    assert message in err


@pytest.mark.mocap
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--transition", "-1"], "expected seconds >= 0, got '-1'"),
        (["--fps", "0"], "expected a positive number, got '0'"),
    ],
)
def test_join_usage_errors_exit_2(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["bvh", "join", cmu(WALK), cmu(JUMP), "-o", str(tmp_path / "o.bvh"), *argv])
    assert exit_info.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.mocap
def test_join_needs_two_clips(tmp_path, capsys):
    code, _, err = run(capsys, "bvh", "join", cmu(WALK), "-o", tmp_path / "o.bvh")
    assert code == 1 and "join needs at least two clips, got 1" in err


# --------------------------------------------------------------- installed script
@pytest.mark.slow
@pytest.mark.mocap
def test_console_script_info_json():
    script = Path(sys.executable).with_name("replay")
    if not script.exists():
        found = shutil.which("replay")
        assert found, "the replay console script is not installed (pip install -e .)"
        script = Path(found)
    result = subprocess.run(
        [str(script), "bvh", "info", "--json", cmu(WALK)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["frames"] == 344
    bad = subprocess.run(
        [str(script), "bvh", "info", "/no/such/file.bvh"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    assert (
        bad.stderr.strip() == "replay: error: BVHError: file.bvh: cannot read: "
        "No such file or directory"
    )


# ------------------------------------------------------------------------ the demo
@pytest.mark.mocap
def test_demo_writes_walk_jump_and_prints_metrics(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("REPLAY_MOCAP_DIR", str(Path(cmu(WALK)).parent))
    assert demo.main([str(tmp_path / "renders")]) == 0
    out = capsys.readouterr().out
    back = read_bvh(tmp_path / "renders" / "walk_jump.bvh")
    assert f"walk_jump.bvh: walk_cmu_02_01.bvh then jump_cmu_16_01.bvh, {back.frames} frames" in out
    assert "ground speed change (% of walk speed)" in out and "facing step" in out


def test_demo_names_a_missing_mocap_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("REPLAY_MOCAP_DIR", str(tmp_path / "nowhere"))
    assert demo.main([str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert (
        f"motion capture folder {tmp_path / 'nowhere'}: folder not found; set "
        f"REPLAY_MOCAP_DIR" in err
    )
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------ sizes the input implies
def two_frame_bvh(frame_time: str) -> str:
    return (
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 3\n"
        f"Frame Time: {frame_time}\n0 1 0 0 0 0\n0 1 1 1 0 0\n0 1 2 2 0 0\n"
    )


def test_time_and_rate_past_the_limits_are_refused_within_a_memory_cap(tmp_path):
    # Each of these once allocated gigabytes (or raised numpy's size errors).
    (tmp_path / "ok.bvh").write_text(two_frame_bvh("0.04"))
    (tmp_path / "slow.bvh").write_text(two_frame_bvh("1e6"))  # 2,000,000 s long
    (tmp_path / "fast.bvh").write_text(two_frame_bvh("1e-300"))
    out = tmp_path / "out.bvh"
    results = run_capped(
        ["bvh", "join", tmp_path / "ok.bvh", tmp_path / "slow.bvh", "-o", out],
        ["bvh", "join", tmp_path / "fast.bvh", tmp_path / "ok.bvh", "-o", out],
        ["bvh", "resample", tmp_path / "ok.bvh", "--fps", "1e300", "-o", out],
        ["bvh", "resample", tmp_path / "ok.bvh", "--fps", "1e9", "-o", out],
        ["bvh", "resample", tmp_path / "slow.bvh", "--fps", "30", "-o", out],
    )
    patterns = [
        r"LimitError: slow\.bvh: 50,000,001 frames \(2,000,000 s at 25 fps\); the limit is "
        r"1,000,000 frames \(raise it with --limit frames=N\)$",
        r"LimitError: fast\.bvh:13: 1e\+300 fps \(Frame Time: 1e-300 s\); the limit is 10,000",
        r"LimitError: ok\.bvh: 1e\+300 fps \(resampling rate\)",
        r"LimitError: ok\.bvh: 1,000,000,000 fps",
        r"LimitError: slow\.bvh: 60,000,001 frames",
    ]
    for result, pattern in zip(results, patterns, strict=True):
        assert refused(result, pattern), result
    assert not out.exists()
