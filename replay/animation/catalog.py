"""Motion catalog: action words to basic motions, with facts measured from the clips.

A catalog file (TOML, documented in docs/catalog.md) names clips and how to use them.
Loading it reads every clip, drops frames outside its range, converts it to metres,
retargets it onto the catalog's skeleton by joint name, resamples it to the catalog's
frame rate and, for looping motions, cuts the best loop (by pose distance) and closes it.
Then each motion is split into what the animator needs:

* local joint rotations whose root rotation has the clip's reference heading removed
  (every motion faces +Z, heading 0);
* the root's height ``(F,)`` and its horizontal sway ``(F, 2)`` (lateral x, forward z) about
  a straight line — the line's slope is the motion's travel speed, which the animator
  replaces by the simulated path.

Loop motions do not repeat their first frame at the end: frame F would equal frame 0.
Lengths are metres, times seconds.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from replay import limits
from replay.errors import MotionError, ReplayError, SceneError, echo
from replay.motion import clips, kinematics
from replay.motion.bvh import has_tpose_frame, read_bvh
from replay.motion.skeleton import Clip, Skeleton

CATALOG_VERSION = 1
DEFAULT_FPS = 60.0
MODES = ("loop", "once")
# Foot contact: a foot within this height of its lowest level and slower than this.
CONTACT_HEIGHT_M = 0.05
CONTACT_SPEED_M_S = 0.5
_ENV = re.compile(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)\}?")


class CatalogWarning(UserWarning):
    """Something in a catalog or a log that replay works around (unknown action ...)."""


@dataclass(frozen=True, eq=False)
class ClipFacts:
    """What the animator needs to know about a motion, measured from its frames.

    speed : forward root speed, m/s (0 for motions that stay in place)
    cycle_time, stride_length : gait cycle (left contact to left contact) in s and m;
        None when the feet show no repeated contacts
    contacts : (F, 2) bool, left and right foot on the ground
    loop : (start, stop) source frames of the loop cut (after the frame range), or None
    loop_error_deg : largest joint angle between the loop's last frame + 1 and its first
    height : the skeleton's rest height in metres
    foot_level : the lowest height the feet (toe joints) reach, metres
    skating : share of foot-frames with the foot low (CONTACT_HEIGHT_M) but moving faster
        than CONTACT_SPEED_M_S horizontally (the foot-skating measure of replay metrics)
    """

    speed: float
    cycle_time: float | None
    stride_length: float | None
    contacts: np.ndarray
    loop: tuple[int, int] | None
    loop_error_deg: float
    height: float
    skating: float
    foot_level: float


@dataclass(frozen=True, eq=False)
class Motion:
    """One basic motion, ready for the animator (see the module docstring)."""

    name: str
    rotations: np.ndarray  # (F, J, 4), root heading removed
    root_height: np.ndarray  # (F,) metres
    root_sway: np.ndarray  # (F, 2) metres, (lateral x, forward z) about the travel line
    fps: float
    mode: str  # "loop" or "once"
    travel: bool
    facts: ClipFacts
    source: str
    enter: Motion | None = None
    exit: Motion | None = None

    @property
    def frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        """Seconds: a loop's period, or a one-shot's first-to-last-frame time."""
        return self.frames / self.fps if self.mode == "loop" else (self.frames - 1) / self.fps


@dataclass(frozen=True, eq=False)
class Catalog:
    """Motions by name, action words mapped onto them, the speed-blended gait."""

    skeleton: Skeleton  # metres
    motions: dict[str, Motion]
    aliases: dict[str, str]
    gait: tuple[str, ...]  # travelling loop motions blended by speed, slowest first
    idle: str
    fallback: str
    fps: float
    source: str
    feet: tuple[int, int] = (0, 0)  # toe (or lowest) joint index of the left, right foot
    _warned: set = field(default_factory=set, repr=False)

    def resolve(self, action: str) -> str:
        """The motion an action word plays; unknown words fall back, warning once each."""
        name = self.aliases.get(action, action)
        if name in self.motions:
            return name
        if action not in self._warned:
            self._warned.add(action)
            warnings.warn(
                f"{Path(self.source).name}: action {echo(action)} has no motion; "
                f"using {echo(self.fallback)} (known: {', '.join(self.known())})",
                CatalogWarning,
                stacklevel=2,
            )
        return self.fallback

    @property
    def foot_level(self) -> float:
        """Height of the toe joints on the ground (the same for every motion)."""
        return self.motions[self.idle].facts.foot_level

    def known(self) -> list[str]:
        return sorted(set(self.motions) | set(self.aliases))


# ------------------------------------------------------------------------ loading
def load_catalog(path: str | os.PathLike[str]) -> Catalog:
    """Read a catalog TOML file and prepare all its motions (see docs/catalog.md)."""
    path = Path(path)
    try:
        spec = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise SceneError(f"{path}: cannot read catalog ({err.strerror})") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SceneError(f"{path.name}: not valid TOML: {err}") from err
    return build_catalog(spec, source=path)


def build_catalog(spec: dict, *, source: str | os.PathLike[str]) -> Catalog:
    """Prepare a catalog from its parsed TOML (``source`` locates relative clip paths)."""
    source = Path(source)
    name = source.name
    _known_keys(spec, CATALOG_KEYS, name)
    version = spec.get("version", CATALOG_VERSION)
    if version != CATALOG_VERSION:
        raise SceneError(
            f"{name}: catalog version {echo(version)} unknown; this reader knows {CATALOG_VERSION}"
        )
    entries = spec.get("motions")
    if not isinstance(entries, dict) or not entries:
        raise SceneError(f"{name}: expected a [motions.<name>] table per motion, found none")
    clip_dir = _clip_dir(spec.get("clip_dir", "."), source)
    fps = _number(spec.get("fps", DEFAULT_FPS), f"{name}: fps")
    if fps < 1:
        raise SceneError(f"{name}: fps: expected at least 1 frame per second, got {fps:g}")
    limits.check("fps", fps, where=f"{name}: fps")
    default_units = spec.get("units", 1.0)
    first = next(iter(entries))
    ref_name = spec.get("skeleton", first)
    if ref_name not in entries:
        raise SceneError(
            f"{name}: skeleton = {echo(ref_name)} is not a motion; motions: {', '.join(entries)}"
        )
    ref_clip, ref_units = _read_entry(
        entries[ref_name], clip_dir, default_units, f"{name}: motions.{ref_name}"
    )
    skeleton = _scaled_skeleton(ref_clip.skeleton, ref_units)
    feet = _feet(skeleton)
    build = _MotionBuilder(skeleton, feet, fps, clip_dir, default_units, name)
    motions = {m: build.motion(m, entry) for m, entry in entries.items()}
    motions = _level_feet(motions, motions[ref_name].facts.foot_level)
    aliases = _aliases(spec.get("aliases", {}), motions, name)

    def gait_motion(v: Motion) -> bool:
        return v.travel and v.mode == "loop" and bool(v.facts.cycle_time)

    gait = tuple(spec.get("gait", [m for m, v in motions.items() if gait_motion(v)]))
    for g in gait:
        if g not in motions or not gait_motion(motions[g]):
            fit = [m for m, v in motions.items() if gait_motion(v)]
            raise SceneError(
                f"{name}: gait motion {echo(g)} must be a travelling loop with a "
                f"measured gait cycle; such motions: {', '.join(fit) or 'none'}"
            )
    gait = tuple(sorted(gait, key=lambda g: motions[g].facts.speed))
    in_place = [m for m, v in motions.items() if not v.travel and v.mode == "loop"]
    idle = spec.get("idle", "idle" if "idle" in motions else (in_place or [None])[0])
    if idle is None:
        raise SceneError(
            f'{name}: no standing motion: name one with idle = "..." (an '
            f"in-place loop); motions: {', '.join(motions)}"
        )
    fallback = spec.get("fallback", idle)
    for key, value in (("idle", idle), ("fallback", fallback)):
        if value not in motions:
            raise SceneError(
                f"{name}: {key} = {echo(value)} is not a motion; motions: {', '.join(motions)}"
            )
    if motions[idle].travel:
        raise SceneError(
            f"{name}: idle = {echo(idle)} travels; standing agents need an in-place motion"
        )
    return Catalog(skeleton, motions, aliases, gait, idle, fallback, fps, str(source), feet)


CATALOG_KEYS = (
    "version",
    "clip_dir",
    "units",
    "fps",
    "skeleton",
    "idle",
    "fallback",
    "gait",
    "motions",
    "aliases",
)
MOTION_KEYS = ("file", "frames", "mode", "travel", "closed", "min_loop", "units", "enter", "exit")
PART_KEYS = ("file", "frames", "units")


def _known_keys(table: dict, known, where: str) -> None:
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise SceneError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(known)}")


def _level_feet(motions: dict, level: float) -> dict:
    """Shift each motion's root height so its feet reach the same contact level.

    Retargeted clips of other subjects keep their own root height scaled by leg length,
    which leaves their feet a few centimetres above or below the reference's.
    """

    def shifted(m: Motion | None) -> Motion | None:
        if m is None:
            return None
        delta = level - m.facts.foot_level
        return replace(
            m,
            root_height=m.root_height + delta,
            facts=replace(m.facts, foot_level=level),
            enter=shifted(m.enter),
            exit=shifted(m.exit),
        )

    return {name: shifted(m) for name, m in motions.items()}


def _clip_dir(text: str, source: Path) -> Path:
    def expand(m):
        value = os.environ.get(m.group(1))
        if value is None:
            raise SceneError(f"{source.name}: clip_dir uses ${m.group(1)}, which is not set")
        return value

    folder = Path(_ENV.sub(expand, str(text)))
    return folder if folder.is_absolute() else (source.parent / folder)


def _number(value, what: str) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise SceneError(f"{what}: expected a positive number, got {echo(value)}")
    return float(value)


def _read_entry(entry, clip_dir: Path, default_units, where: str) -> tuple[Clip, float]:
    """Read one clip of a motion entry (a table or a bare file name); frame range applied."""
    if isinstance(entry, str):
        entry = {"file": entry}
    if not isinstance(entry, dict) or "file" not in entry:
        raise SceneError(f'{where}: expected a table with file = "clip.bvh", got {echo(entry)}')
    path = clip_dir / entry["file"]
    if not path.is_file():
        raise SceneError(f"{where}: clip file {path} not found")
    try:
        clip = read_bvh(path)
    except ReplayError as err:
        raise SceneError(f"{where}: {err}") from err
    frames = entry.get("frames")
    if frames is None:
        clip = clip[1:] if has_tpose_frame(clip) else clip
    else:
        if not (
            isinstance(frames, list)
            and len(frames) == 2
            and all(isinstance(f, int) for f in frames)
        ):
            raise SceneError(
                f"{where}: frames must be [start, stop] (whole numbers, stop "
                f"exclusive, negative counts from the end), got {echo(frames)}"
            )
        clip = clip[frames[0] : frames[1]]
    if clip.frames < 2:
        raise SceneError(
            f"{where}: frames {echo(frames)} leave {clip.frames} frame(s) of "
            f"{path.name}; need at least 2"
        )
    units = entry.get("units", default_units)
    if units == "auto":
        found = kinematics.detect_units(kinematics.rest_height(clip.skeleton))
        if found is None:
            raise SceneError(
                f'{where}: units = "auto" found no unit making {path.name} '
                f"human-sized; give units (metres per file unit)"
            )
        units = found[1]
    units = _number(units, f"{where}: units")
    limits.check(
        "extent",
        kinematics.rest_height(clip.skeleton) * units,
        where=f"{where}: units",
        what="m tall skeleton",
    )
    return clip, units


def _scaled_skeleton(skeleton: Skeleton, units: float) -> Skeleton:
    ends = tuple((parent, np.asarray(offset) * units) for parent, offset in skeleton.end_sites)
    return replace(skeleton.with_offsets(skeleton.offsets * units), end_sites=ends)


def _aliases(table, motions, name: str) -> dict[str, str]:
    if not isinstance(table, dict):
        raise SceneError(f"{name}: [aliases] must map action words to motion names")
    for word, target in table.items():
        if target not in motions:
            raise SceneError(
                f"{name}: alias {word} = {echo(target)} names no motion; "
                f"motions: {', '.join(motions)}"
            )
    return dict(table)


def _feet(skeleton: Skeleton) -> tuple[int, int]:
    """Lowest rest-pose joint on each side (the toes in a CMU rig)."""
    rest = kinematics.rest_positions(skeleton)[: len(skeleton)]
    sides = kinematics.joint_sides(skeleton.names)
    feet = []
    for side in ("l", "r"):
        idx = [i for i, s in enumerate(sides) if s is not None and s[0] == side]
        if not idx:
            raise SceneError(
                f"catalog skeleton has no joints named as a left and a right side "
                f"(LeftFoot, LFoot, L_Foot, foot_l ...); cannot find the feet among "
                f"{', '.join(skeleton.names)}"
            )
        feet.append(idx[int(np.argmin(rest[idx, 1]))])
    return feet[0], feet[1]


# ------------------------------------------------------------------ preparation
class _MotionBuilder:
    def __init__(self, skeleton, feet, fps, clip_dir, default_units, name):
        self.skeleton, self.feet, self.fps = skeleton, feet, fps
        self.clip_dir, self.default_units, self.name = clip_dir, default_units, name

    def motion(self, key: str, entry) -> Motion:
        where = f"{self.name}: motions.{key}"
        if isinstance(entry, str):
            entry = {"file": entry}
        if not isinstance(entry, dict):
            raise SceneError(f"{where}: expected a table, got {echo(entry)}")
        _known_keys(entry, MOTION_KEYS, where)
        mode = entry.get("mode", "loop")
        if mode not in MODES:
            raise SceneError(f"{where}: mode must be one of {', '.join(MODES)}, got {echo(mode)}")
        travel = bool(entry.get("travel", False))
        enter = self._part(key, entry, "enter")
        exit_ = self._part(key, entry, "exit")
        return self._prepare(key, entry, mode, travel, where, enter=enter, exit=exit_)

    def _part(self, key: str, entry: dict, part: str) -> Motion | None:
        if part not in entry:
            return None
        sub = entry[part]
        sub = {"file": sub} if isinstance(sub, str) else sub
        if isinstance(sub, dict):
            _known_keys(sub, PART_KEYS, f"{self.name}: motions.{key}.{part}")
        return self._prepare(
            f"{key}.{part}", sub, "once", False, f"{self.name}: motions.{key}.{part}"
        )

    def _prepare(self, key, entry, mode, travel, where, **parts) -> Motion:
        clip, units = _read_entry(entry, self.clip_dir, self.default_units, where)
        try:
            clip = clips.retarget(clip, self.skeleton, units=units)
        except MotionError as err:
            raise SceneError(f"{where}: onto the catalog skeleton: {err}") from err
        clip = clips.resample(clip, self.fps, source=where)
        loop_range, loop_error, advance = None, 0.0, None
        if mode == "loop" and entry.get("closed", False):
            # An authored loop: frame F would equal frame 0, so nothing is cut.
            advance = (
                (clip.positions[-1, 0] - clip.positions[0, 0]) * clip.frames / (clip.frames - 1)
            )
            advance[1] = 0.0
            loop_range = (0, clip.frames)
        elif mode == "loop":
            min_loop = _number(entry.get("min_loop", 0.6), f"{where}: min_loop")
            try:
                clip, advance, loop_range, loop_error = clips.cut_loop(clip, min_seconds=min_loop)
            except MotionError as err:
                raise SceneError(f"{where}: {err}") from err
        rotations, height, sway, speed = clips.split_root(clip, travel=travel, advance=advance)
        facts = measure_clip(
            clip,
            self.feet,
            speed=speed,
            loop=loop_range,
            loop_error=loop_error,
            looped=mode == "loop",
        )
        m = Motion(
            key,
            rotations,
            height,
            sway,
            self.fps,
            mode,
            travel,
            facts,
            str(entry.get("file")),
            **parts,
        )
        return with_phase_origin(m) if travel else m


def measure_clip(
    clip: Clip,
    feet: Sequence[int],
    *,
    speed: float,
    loop: tuple[int, int] | None,
    loop_error: float,
    looped: bool,
) -> ClipFacts:
    """Foot contacts, gait cycle, stride and the clip's own foot skating."""
    pos = kinematics.global_positions(clip)[:, list(feet)]  # (F, 2, 3)
    ground = pos[..., 1].min()
    velocity = np.gradient(pos[..., [0, 2]], axis=0) * clip.fps
    hspeed = np.linalg.norm(velocity, axis=-1)
    low = pos[..., 1] < ground + CONTACT_HEIGHT_M
    contacts = low & (hspeed < CONTACT_SPEED_M_S)
    skating = float(np.mean(low & ~contacts))  # the metric replay metrics reports
    left = contacts[:, 0]
    previous = np.roll(left, 1) if looped else np.r_[left[:1], left[:-1]]
    starts = np.flatnonzero(left & ~previous)
    cycle = None
    if looped and len(starts) >= 1:
        cycle = clip.frames / clip.fps / len(starts)  # left contacts per loop period
    elif len(starts) >= 2 and speed > 0:
        cycle = float(np.median(np.diff(starts))) / clip.fps
    stride = speed * cycle if cycle else None
    height = float(kinematics.rest_height(clip.skeleton))
    return ClipFacts(
        speed, cycle, stride, contacts, loop, loop_error, height, skating, float(ground)
    )


def with_phase_origin(m: Motion) -> Motion:
    """A gait loop rotated so frame 0 is a left-foot contact start (gait phase 0).

    Everything in a closed loop is periodic, so rolling the frames changes nothing else.
    """
    left = m.facts.contacts[:, 0]
    starts = np.flatnonzero(left & ~np.roll(left, 1))
    if m.mode != "loop" or len(starts) == 0:
        return m
    k = int(starts[0])

    def roll(a):
        return np.roll(a, -k, axis=0)

    facts = replace(m.facts, contacts=roll(m.facts.contacts))
    return replace(
        m,
        rotations=roll(m.rotations),
        root_height=roll(m.root_height),
        root_sway=roll(m.root_sway),
        facts=facts,
    )
