import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, require_mocap

from replay.animation.catalog import CatalogWarning, build_catalog, load_catalog
from replay.errors import LimitError, SceneError
from replay.motion import kinematics, quat
from replay.motion.bvh import read_bvh, write_bvh
from replay.motion.skeleton import Clip

CMU = ROOT / "assets" / "cmu_catalog.toml"
DEFAULT = ROOT / "assets" / "catalog.toml"


@pytest.fixture(scope="module")
def cmu_catalog():
    require_mocap()
    return load_catalog(CMU)


@pytest.fixture(scope="module")
def default():
    return load_catalog(DEFAULT)


def test_cmu_catalog_facts_are_measured_and_plausible(cmu_catalog):
    walk, run = cmu_catalog.motions["walk"].facts, cmu_catalog.motions["run"].facts
    assert cmu_catalog.gait == ("walk", "run")
    assert 1.0 < walk.speed < 1.6 and 2.0 < run.speed < 4.0
    assert 0.9 < walk.cycle_time < 1.3 and 0.5 < run.cycle_time < 0.9
    assert walk.stride_length == pytest.approx(walk.speed * walk.cycle_time)
    assert cmu_catalog.motions["idle"].facts.speed == 0.0
    # Subject 02 is 1.4 m head joint to toe joint in CMU units x 0.0564.
    assert 1.3 < walk.height < 1.6
    assert [cmu_catalog.skeleton.names[i] for i in cmu_catalog.feet] == [
        "LeftToeBase",
        "RightToeBase",
    ]
    # Every motion's feet reach one contact level after retargeting.
    levels = {m.facts.foot_level for m in cmu_catalog.motions.values()}
    assert len(levels) == 1


@pytest.mark.parametrize("name", ["walk", "run", "idle"])
def test_loops_close(cmu_catalog, name):
    m = cmu_catalog.motions[name]
    # Frame F would be frame 0: the wrap step is no larger than the clip's own steps.
    rot = quat.unroll(m.rotations, axis=0)
    steps = quat.angle_between(rot[1:], rot[:-1]).max(axis=-1)
    wrap = quat.angle_between(rot[0], rot[-1]).max()
    assert wrap <= 1.5 * steps.max()
    assert np.allclose(m.root_sway.mean(axis=0), 0.0, atol=1e-9)
    assert abs(m.root_height[0] - m.root_height[-1]) < 0.02


def test_gait_loops_start_at_left_contact(cmu_catalog):
    for name in cmu_catalog.gait:
        contacts = cmu_catalog.motions[name].facts.contacts
        assert contacts[0, 0] and not contacts[-1, 0]


@pytest.mark.mocap
def test_tpose_frame_dropped_without_a_range(tmp_path):
    clip = require_mocap("walk_cmu_02_01.bvh")
    spec = {
        "clip_dir": str(clip.parent),
        "units": 0.056444,
        "motions": {
            "walk": {"file": clip.name, "mode": "once", "travel": True},
            "stand": {"file": "stand_still_cmu_113_21.bvh", "frames": [1, 200]},
        },
    }
    cat = build_catalog(spec, source=tmp_path / "c.toml")
    raw = read_bvh(clip)
    # 344 frames with the T-pose, 343 without, then resampled from ~120 to 60 fps.
    assert cat.motions["walk"].frames == int(np.floor((raw.frames - 2) / raw.fps * 60 + 1e-6)) + 1


@pytest.mark.mocap
def test_a_catalog_needs_a_standing_motion(tmp_path):
    clip = require_mocap("walk_cmu_02_01.bvh")
    spec = {
        "clip_dir": str(clip.parent),
        "units": 0.056444,
        "motions": {"walk": {"file": clip.name, "travel": True}},
    }
    with pytest.raises(SceneError, match="no standing motion: name one with idle"):
        build_catalog(spec, source=tmp_path / "c.toml")


def test_unknown_action_falls_back_with_one_warning(cmu_catalog):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cat = build_catalog(
            {
                "clip_dir": str(require_mocap()),
                "units": 0.056444,
                "motions": {"idle": {"file": "stand_still_cmu_113_21.bvh", "frames": [1, 200]}},
            },
            source=Path("x.toml"),
        )
        assert cat.resolve("dance") == "idle"
        assert cat.resolve("dance") == "idle"
        assert cat.resolve("idle") == "idle"
    msgs = [str(w.message) for w in caught if issubclass(w.category, CatalogWarning)]
    assert msgs == ["x.toml: action 'dance' has no motion; using 'idle' (known: idle)"]


def test_default_catalog_has_the_basic_motions(default):
    for name in ("idle", "walk", "run", "crouch", "crawl", "jump"):
        assert name in default.motions
    assert default.motions["crouch"].enter is not None
    assert default.motions["crouch"].exit is not None
    assert default.motions["crawl"].travel and default.motions["crawl"].facts.speed > 0.1
    assert 1.6 < default.motions["walk"].facts.height < 1.9


def write(tmp_path, text):
    path = tmp_path / "cat.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "version = 7\n[motions.a]\nfile='a.bvh'",
            "catalog version 7 unknown; this reader knows 1",
        ),
        ("version = 1", "expected a \\[motions.<name>\\] table per motion, found none"),
        ("[motions.a]\nfile = 'missing.bvh'", "motions.a: clip file .*missing.bvh not found"),
        ("motions = [", "not valid TOML"),
        (
            "clip_dir = '${REPLAY_NO_SUCH_VAR}'\n[motions.a]\nfile='a.bvh'",
            "clip_dir uses \\$REPLAY_NO_SUCH_VAR, which is not set",
        ),
    ],
)
def test_bad_catalogs(tmp_path, text, message):
    with pytest.raises(SceneError, match=message):
        load_catalog(write(tmp_path, text))


@pytest.mark.mocap
@pytest.mark.parametrize(
    ("head", "entry", "tail", "message"),
    [
        ("", "mode = 'sometimes'", "", "mode must be one of loop, once, got 'sometimes'"),
        ("", "speed = 3", "", "motions.a: unknown key\\(s\\) speed; known: file, frames"),
        ("bogus = 3", "", "", "cat.toml: unknown key\\(s\\) bogus; known: version"),
        ("", "frames = [1]", "", "frames must be \\[start, stop\\]"),
        ("", "mode = 'once'\nframes = [5, 6]", "", "leave 1 frame\\(s\\) .* need at least 2"),
        ("", "mode = 'once'\nunits = -1", "", "units: expected a positive number, got -1"),
        ("", "", "[aliases]\nwalk = 'stroll'", "alias walk = 'stroll' names no motion; motions: a"),
        (
            "gait = ['a']",
            "",
            "",
            "gait motion 'a' must be a travelling loop with a measured "
            "gait cycle; such motions: none",
        ),
        (
            "idle = 'a'",
            "travel = true",
            "",
            "idle = 'a' travels; standing agents need an in-place motion",
        ),
        ("fallback = 'dance'", "", "", "fallback = 'dance' is not a motion; motions: a"),
        ("fps = 1e-9", "", "", r"cat\.toml: fps: expected at least 1 frame per second, got 1e-09"),
        ("fps = inf", "", "", r"cat\.toml: fps: expected a positive number, got inf"),
        ("", "mode = 'once'\nunits = nan", "", "units: expected a positive number, got nan"),
    ],
)
def test_bad_catalog_entries(tmp_path, head, entry, tail, message):
    clip = require_mocap("stand_still_cmu_113_21.bvh")
    text = (
        f"clip_dir = '{clip.parent}'\nunits = 0.056444\n{head}\n"
        f"[motions.a]\nfile = '{clip.name}'\n{entry}\n{tail}\n"
    )
    with pytest.raises(SceneError, match=message):
        load_catalog(write(tmp_path, text))


@pytest.mark.mocap
@pytest.mark.parametrize(
    ("head", "entry", "message"),
    [
        ("fps = 1e9", "", r"cat\.toml: fps: 1,000,000,000 fps; the limit is 10,000 fps"),
        ("", "units = 1e300", r"motions\.a: units: .* m tall skeleton; the limit is 10,000,000 m"),
    ],
)
def test_catalog_sizes_past_the_limits(tmp_path, head, entry, message):
    clip = require_mocap("stand_still_cmu_113_21.bvh")
    text = (
        f"clip_dir = '{clip.parent}'\nunits = 0.056444\n{head}\n"
        f"[motions.a]\nfile = '{clip.name}'\n{entry}\n"
    )
    with pytest.raises(LimitError, match=message):
        load_catalog(write(tmp_path, text))


def _renamed(name: str, convention: str) -> str:
    """A CMU-style joint name in another rig's left/right convention."""
    for word, letter in (("Left", "L"), ("Right", "R")):
        for prefix in (word, letter):
            if name.startswith(prefix) and name[len(prefix) : len(prefix) + 1].isupper():
                rest = name[len(prefix) :]
                return {
                    "LFoot": letter + rest,
                    "Left_Foot": f"{word}_{rest}",
                    "L_Foot": f"{letter}_{rest}",
                    "foot_l": f"{rest.lower()}_{letter.lower()}",
                    "lfoot": (letter + rest).lower(),
                    "mixamorig:LeftFoot": f"mixamorig:{word}{rest}",
                }[convention]
    return name.lower() if convention in ("lfoot", "foot_l") else name


@pytest.mark.parametrize(
    "convention", ["LFoot", "Left_Foot", "L_Foot", "foot_l", "lfoot", "mixamorig:LeftFoot"]
)
def test_rigs_of_other_left_right_conventions_load(tmp_path, convention):
    # The same clip with its joints renamed: the feet must be found on either side.
    clip = read_bvh(ROOT / "assets" / "motions" / "idle.bvh")
    names = tuple(_renamed(n, convention) for n in clip.skeleton.names)
    assert len(set(names)) == len(names) and names != clip.skeleton.names
    skeleton = replace(clip.skeleton, names=names)
    write_bvh(tmp_path / "idle.bvh", Clip(skeleton, clip.rotations, clip.positions, clip.fps))
    spec = {"motions": {"idle": {"file": "idle.bvh", "mode": "loop", "closed": True}}}
    cat = build_catalog(spec, source=tmp_path / "c.toml")
    left, right = (names[i] for i in cat.feet)
    assert (left, right) == (
        _renamed("LeftToeBase", convention),
        _renamed("RightToeBase", convention),
    )
    np.testing.assert_allclose(kinematics.rest_forward(skeleton), [0.0, 0.0, 1.0], atol=1e-6)


def test_a_rig_without_sides_is_named_in_the_error(tmp_path):
    clip = read_bvh(ROOT / "assets" / "motions" / "idle.bvh")
    names = tuple(f"joint{i}" for i in range(len(clip.skeleton)))
    skeleton = replace(clip.skeleton, names=names)
    write_bvh(tmp_path / "idle.bvh", Clip(skeleton, clip.rotations, clip.positions, clip.fps))
    spec = {"motions": {"idle": {"file": "idle.bvh", "mode": "loop", "closed": True}}}
    with pytest.raises(SceneError, match=r"no joints named as a left and a right side .*joint0"):
        build_catalog(spec, source=tmp_path / "c.toml")
