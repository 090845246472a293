"""Scene files: which log, which motion catalog, and the animation settings.

A scene is a TOML file (docs/scenes.md). Every command that takes a scene also takes a
bare simulation log and then uses the defaults: the project's default catalog, 30 fps,
seed 0. Relative paths in a scene are relative to the scene file.
"""

from __future__ import annotations

import math
import os
import tomllib
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from replay import limits
from replay.animation.catalog import Catalog, load_catalog
from replay.animation.schedule import Animation, AnimationOptions, animate
from replay.errors import LimitError, OptionError, SceneError, echo, place
from replay.render.camera import AGENT_KINDS, CAMERA_KINDS
from replay.render.overlay import OverlayOptions
from replay.simlog import SpeedThresholds, Tracks, path_options, read_log
from replay.simlog.options import resolve_paths

if TYPE_CHECKING:  # shapely and scipy: imported where used, not at the CLI's start-up
    from replay.simlog.exits import Openings

SCENE_VERSION = 1
# assets/ sits beside the package in the repository (the Makefile installs it editable).
ASSETS = Path(os.environ.get("REPLAY_ASSETS", Path(__file__).resolve().parents[1] / "assets"))
CATALOGS = {"default": "catalog.toml", "cmu": "cmu_catalog.toml"}
_KEYS = {
    "version",
    "log",
    "log_format",
    "log_options",
    "catalog",
    "thresholds",
    "animation",
    "actions",
    "building",
    "render",
    "camera",
    "limits",
    "overlay",
}
MIN_HEIGHT = 0.001  # metres: thinner walls and obstacles cannot be built
COLORS = ("id", "action", "speed")


def _number(value) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class BuildingOptions:
    """[building]: a mesh file, or (without one) walls built from the log's geometry."""

    mesh: Path | None = None  # OBJ, glTF/GLB, STL, PLY
    unit_m: float = 1.0  # metres per mesh unit
    up: str = "y"  # the mesh's up axis: "y" or "z"
    wall_height_m: float = 2.5  # for walls built from the log
    obstacle_height_m: float | None = None  # None: as tall as the walls
    # Where agents leave and enter: the log's exits, inferred where it records none
    # ("auto"), only the log's ("log"), always inferred ("infer"), or none ("none") ...
    openings_from: str = "auto"
    # ... plus the scene's own ([[building.openings]]), shapely geometries, plane metres.
    openings: tuple = ()
    # Walls built from the log that face an overview or fixed camera are this tall, so
    # they hide nobody next to them; 0 keeps them whole.
    cutaway_height_m: float = 0.4

    def __post_init__(self):
        def fail(key: str, detail: str):
            raise OptionError("BuildingOptions", key, detail)

        from replay.simlog.exits import OPENING_SOURCES

        if self.openings_from not in OPENING_SOURCES:
            fail(
                "openings_from",
                f"expected one of {', '.join(OPENING_SOURCES)}, got {echo(self.openings_from)}",
            )
        if self.up not in ("y", "z"):
            fail("up", f'expected "y" or "z", got {echo(self.up)}')
        if not (_number(self.unit_m) and self.unit_m > 0):
            fail("unit_m", f"expected a positive number, got {echo(self.unit_m)}")
        if not (_number(self.cutaway_height_m) and self.cutaway_height_m >= 0):
            fail(
                "cutaway_height_m",
                f"expected a number of metres >= 0, got {echo(self.cutaway_height_m)}",
            )
        for key in ("wall_height_m", "obstacle_height_m"):
            value = getattr(self, key)
            if value is None and key == "obstacle_height_m":
                continue
            if not (_number(value) and value >= MIN_HEIGHT):
                fail(key, f"expected at least {MIN_HEIGHT} m, got {echo(value)}")
            limits.check("extent", value, where=key)


@dataclass(frozen=True)
class RenderOptions:
    """[render]: image size and quality, time range, looks."""

    width_px: int = 1280
    height_px: int = 720
    antialias: int = 2  # supersampling factor (1 = off)
    quality: float = 7.0  # MP4 quality 1..10
    start_s: float | None = None  # on the log's clock (default: its first tick)
    end_s: float | None = None  # (default: its last tick)
    backend: str | None = None  # "osmesa" (default) or "egl"; PYOPENGL_PLATFORM wins
    shadows: bool = False  # directional shadow maps (costly on a CPU rasteriser)
    contact_shadows: bool = True  # a soft dark disc under every avatar (cheap)
    background: tuple = (1.0, 1.0, 1.0)  # RGB in 0..1
    color: str = "id"  # agent shirts: "id", "action" or "speed"
    skinning: str = "linear"  # or "dual_quaternion"

    def __post_init__(self):
        def fail(key: str, detail: str):
            raise OptionError("RenderOptions", key, detail)

        if not (_number(self.quality) and 1 <= self.quality <= 10):
            fail("quality", f"expected a number in 1..10, got {echo(self.quality)}")
        for key in ("width_px", "height_px", "antialias"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                fail(key, f"expected a whole number, got {echo(value)}")
        if not self.antialias >= 1:
            fail("antialias", f"expected a whole number >= 1, got {echo(self.antialias)}")
        for key in ("start_s", "end_s"):
            value = getattr(self, key)
            if value is not None and not _number(value):
                fail(key, f"expected a finite number of seconds, got {echo(value)}")
        bg = self.background
        if (
            not isinstance(bg, tuple | list)
            or len(bg) != 3
            or not all(_number(c) and 0 <= c <= 1 for c in bg)
        ):
            fail("background", f"expected 3 numbers in 0..1 (RGB), got {echo(bg)}")
        if self.skinning not in ("linear", "dual_quaternion"):
            fail("skinning", f"expected linear or dual_quaternion, got {echo(self.skinning)}")
        if self.color not in COLORS:
            fail("color", f"expected one of {', '.join(COLORS)}, got {echo(self.color)}")
        for key in ("width_px", "height_px"):
            value = getattr(self, key)
            if value < 2 or value % 2:
                fail(key, f"expected an even number of pixels >= 2 (MP4 needs it), got {value}")
        if self.backend not in (None, "osmesa", "egl"):
            fail("backend", f"expected osmesa or egl, got {echo(self.backend)}")
        limits.check(
            "pixels",
            float(self.width_px) * self.height_px * self.antialias**2,
            where="width_px x height_px",
            asked=f"{self.width_px} x {self.height_px} at antialias {self.antialias}",
        )


@dataclass(frozen=True)
class CameraOptions:
    """[camera]: where the view comes from (replay.render.camera.view)."""

    kind: str = "overview"  # overview, top_down, fixed, orbit, follow, first_person
    world_eye_m: tuple | None = None  # for "fixed": (x, height, -y) in the world frame
    world_target_m: tuple | None = None
    agent: int | None = None  # agent id, for "follow" and "first_person"
    yfov_deg: float = 45.0
    distance_m: float = 5.0  # "follow": behind the agent ...
    height_m: float = 2.0  # ... and above it
    orbit_period_s: float = 40.0  # "orbit": one turn

    def __post_init__(self):
        def fail(key: str, detail: str):
            raise OptionError("CameraOptions", key, detail)

        if not (_number(self.yfov_deg) and 0 < self.yfov_deg < 180):
            fail("yfov_deg", f"expected degrees in (0, 180), got {echo(self.yfov_deg)}")
        for key in ("distance_m", "orbit_period_s"):
            value = getattr(self, key)
            if not (_number(value) and value > 0):
                fail(key, f"expected a number > 0, got {echo(value)}")
        if not _number(self.height_m):
            fail("height_m", f"expected a number of metres, got {echo(self.height_m)}")
        for key in ("world_eye_m", "world_target_m"):
            value = getattr(self, key)
            if value is not None and (
                not isinstance(value, tuple)
                or len(value) != 3
                or not all(_number(v) for v in value)
            ):
                fail(key, f"expected [x, y, z] in metres, got {echo(value)}")
        if self.agent is not None and (
            isinstance(self.agent, bool) or not isinstance(self.agent, int)
        ):
            fail("agent", f"expected an agent id (a whole number), got {echo(self.agent)}")
        if self.kind not in CAMERA_KINDS:
            fail("kind", f"expected one of {', '.join(CAMERA_KINDS)}, got {echo(self.kind)}")
        if self.kind == "fixed":
            for key in ("world_eye_m", "world_target_m"):
                if getattr(self, key) is None:
                    fail(key, "a fixed camera needs it ([x, y, z] in metres), got none")
        if self.kind in AGENT_KINDS and self.agent is None:
            fail("agent", f"a {self.kind} camera needs an agent id, got none")


@dataclass(frozen=True)
class Scene:
    """A parsed scene (or the defaults around a bare log)."""

    source: str
    log: Path
    log_format: str | None = None
    log_options: dict = field(default_factory=dict)
    catalog: Path = ASSETS / CATALOGS["default"]
    thresholds: SpeedThresholds = field(default_factory=SpeedThresholds)
    animation: AnimationOptions = field(default_factory=AnimationOptions)
    actions: dict = field(default_factory=dict)
    # A factory: BuildingOptions' check imports replay.simlog.exits (shapely), which the
    # CLI's start-up must not (tests/test_cli_render.py).
    building: BuildingOptions = field(default_factory=BuildingOptions)
    render: RenderOptions = RenderOptions()
    camera: CameraOptions = CameraOptions()
    limits: dict = field(default_factory=dict)  # [limits]: name -> value (replay.limits)
    overlay: OverlayOptions = field(default_factory=OverlayOptions)


def scene_limits(scene: Scene) -> AbstractContextManager[limits.Limits]:
    """The scene's ``[limits]`` in force inside the ``with`` block (the command line's
    ``--limit`` values win over them)."""
    return limits.using(scene.limits, origin=f"{place(scene.source)} [limits]", weak=True)


def load_scene(
    path: str | os.PathLike[str],
    *,
    catalog: str | None = None,
    log_format: str | None = None,
    log_options: dict | None = None,
) -> Scene:
    """A scene from a ``.toml`` file, or the default scene around a bare log file.

    ``catalog`` (a name from CATALOGS or a path) overrides the scene's catalog;
    ``log_format`` its reader and ``log_options`` (paths relative to the current folder)
    its ``[log_options]``, key by key.
    """
    path = Path(path)
    if not path.exists():
        raise SceneError(f"{path}: no such file")
    if path.suffix.lower() != ".toml":
        scene = Scene(source=str(path), log=path)
    else:
        scene = _parse(path)
    if catalog is not None:
        scene = replace(scene, catalog=_catalog_path(catalog, Path.cwd(), path.name))
    if log_format is not None or log_options:
        scene = replace(
            scene,
            log_format=log_format or scene.log_format,
            log_options={**scene.log_options, **(log_options or {})},
        )
    return scene


def _parse(path: Path) -> Scene:
    name = path.name
    try:
        spec = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SceneError(f"{name}: not valid TOML: {err}") from err
    unknown = set(spec) - _KEYS
    if unknown:
        raise SceneError(
            f"{name}: unknown key(s) {', '.join(sorted(unknown))}; known: "
            f"{', '.join(sorted(_KEYS))}"
        )
    if spec.get("version", SCENE_VERSION) != SCENE_VERSION:
        raise SceneError(
            f"{name}: scene version {echo(spec['version'])} unknown; "
            f"this reader knows {SCENE_VERSION}"
        )
    if not isinstance(spec.get("log"), str):
        found = f"{echo(spec['log'])}" if "log" in spec else "no log key"
        raise SceneError(f'{name}: expected log = "path/to/log", found {found}')
    scene_limits_ = _table(spec, "limits", name)
    with limits.using(scene_limits_, origin=f"{name} [limits]", weak=True):
        return _parse_tables(path, spec, scene_limits_)


def _parse_tables(path: Path, spec: dict, scene_limits_: dict) -> Scene:
    name = place(path)
    base = path.parent
    actions = _table(spec, "actions", name)
    for word, target in actions.items():
        if not isinstance(target, str):
            raise SceneError(f"{name}: [actions] {word} must name a motion, got {echo(target)}")
    return Scene(
        source=str(path),
        log=base / spec["log"],
        log_format=spec.get("log_format"),
        # Paths in [log_options] (a Vadere scenario, a jpscore geometry) are the scene's.
        log_options=resolve_paths(
            _table(spec, "log_options", name), base, path_options(spec.get("log_format"))
        ),
        catalog=_catalog_path(spec.get("catalog", "default"), base, name),
        thresholds=_options(SpeedThresholds, _table(spec, "thresholds", name), name, "thresholds"),
        animation=_options(AnimationOptions, _table(spec, "animation", name), name, "animation"),
        actions=actions,
        building=_building(_table(spec, "building", name), base, name),
        render=_options(RenderOptions, _table(spec, "render", name), name, "render"),
        camera=_options(CameraOptions, _table(spec, "camera", name), name, "camera"),
        limits=dict(scene_limits_),
        overlay=_overlay(_table(spec, "overlay", name), name),
    )


def _overlay(values: dict, name: str) -> OverlayOptions:
    """[overlay]: lists of names and ids, polygons and a table of named areas, shaped
    here (the generic checks know numbers, strings and lists of numbers only)."""
    values = dict(values)
    lists = {"show": str, "agents": int}
    for key, kind in lists.items():
        value = values.get(key, [])
        if not isinstance(value, list) or not all(
            isinstance(v, kind) and not isinstance(v, bool) for v in value
        ):
            what = "names" if kind is str else "agent ids"
            raise SceneError(
                f"{name}: [overlay] {key}: expected a list of {what}, got {echo(value)}"
            )
        values[key] = tuple(value)
    areas = values.get("plane_areas_m", {})
    if not isinstance(areas, dict):
        raise SceneError(
            f"{name}: [overlay] plane_areas_m: expected a table of name = [[x, y], ...], "
            f"got {echo(areas)}"
        )
    values["plane_areas_m"] = tuple((k, _points(v)) for k, v in areas.items())
    if "plane_exits_m" in values:  # the one place a scene declares exits is [building]
        raise SceneError(
            f"{name}: [overlay] plane_exits_m: exits are the scene's openings; declare each "
            "as [[building.openings]] with polygon = [[x, y], ...] (docs/scenes.md)"
        )
    shaped = {k: values.pop(k) for k in ("show", "agents", "plane_areas_m")}
    options = _options(OverlayOptions, values, name, "overlay")  # the numbers and words
    try:
        return replace(options, **shaped)
    except OptionError as err:  # the record's own checks: name the file and the key
        raise SceneError(f"{name}: [overlay] {err.key}: {err.detail}") from err


def _points(value: object) -> object:
    """A TOML list of [x, y] lists as a tuple of tuples (anything else as it is, for
    OverlayOptions to refuse with its message)."""
    if isinstance(value, list) and all(isinstance(p, list) for p in value):
        return tuple(tuple(p) for p in value)
    return value


def _building(values: dict, base: Path, name: str) -> BuildingOptions:
    values = dict(values)
    mesh = values.pop("mesh", None)
    if mesh is not None and not isinstance(mesh, str):
        raise SceneError(f"{name}: [building] mesh: expected a file path, got {echo(mesh)}")
    declared = values.pop("openings", [])
    if not isinstance(declared, list) or not all(isinstance(d, dict) for d in declared):
        raise SceneError(
            f"{name}: [[building.openings]]: expected tables (line, polygon or wkt), "
            f"got {echo(declared)}"
        )
    shapes = tuple(
        _opening(d, f"{name}: [[building.openings]] {i + 1}") for i, d in enumerate(declared)
    )
    options = _options(BuildingOptions, values, name, "building")
    options = replace(options, openings=shapes)
    return options if mesh is None else replace(options, mesh=base / mesh)


def _opening(spec: dict, where: str):
    """A scene's opening: ``line = [[x, y], ...]`` (a door along a wall), ``polygon =
    [[x, y], ...]`` (an exit area) or ``wkt = "..."``; plane metres."""
    import shapely

    keys = set(spec)
    if len(keys) != 1 or not keys <= {"line", "polygon", "wkt"}:
        raise SceneError(
            f"{where}: expected exactly one of line, polygon or wkt, got "
            f"{', '.join(sorted(keys)) or 'nothing'}"
        )
    ((key, value),) = spec.items()
    if key == "wkt":
        if not isinstance(value, str):
            raise SceneError(f"{where}: wkt: expected a string, got {echo(value)}")
        try:
            # 1e309 overflows to inf (a RuntimeWarning): refused below, naming the key.
            with np.errstate(over="ignore", invalid="ignore"):
                shape = shapely.from_wkt(value)
        except Exception as err:  # shapely raises its own GEOSException type
            raise SceneError(
                f"{where}: expected WKT such as 'LINESTRING (0 0, 1 0)', got {echo(value)}"
            ) from err
        if not np.all(np.isfinite(shapely.get_coordinates(shape))):
            raise SceneError(f"{where}: wkt: expected finite coordinates, got {echo(value)}")
        return shape
    least = 2 if key == "line" else 3
    if not (
        isinstance(value, list)
        and len(value) >= least
        and all(isinstance(p, list) and len(p) == 2 and all(_number(v) for v in p) for p in value)
    ):
        raise SceneError(
            f"{where}: {key}: expected {least} or more [x, y] points in metres, got {echo(value)}"
        )
    return shapely.LineString(value) if key == "line" else shapely.Polygon(value)


def _table(spec: dict, key: str, name: str) -> dict:
    value = spec.get(key, {})
    if not isinstance(value, dict):
        raise SceneError(f"{name}: [{key}] must be a table, got {echo(value)}")
    return value


def _options(cls, values: dict, name: str, section: str):
    """``cls(**values)`` with each value checked against the type of its default."""
    known = {f.name: f for f in fields(cls)}
    for key, value in values.items():
        if key not in known:
            raise SceneError(
                f"{name}: [{section}] unknown key {echo(key)}; known: {', '.join(known)}"
            )
        if not _fits(value, known[key].default):
            raise SceneError(
                f"{name}: [{section}] {key} must be {_kind(known[key].default)}, got {echo(value)}"
            )
    values = {k: _converted(v, known[k].default) for k, v in values.items()}
    try:
        return cls(**values)
    except LimitError as err:
        raise LimitError(f"{name}: [{section}] {err}") from err
    except OptionError as err:  # the record's own checks: name the file and the key
        raise SceneError(f"{name}: [{section}] {err.key}: {err.detail}") from err


def _converted(value, default):
    """Lists as tuples; a whole float (``720.0``) where a whole number is expected as int."""
    if isinstance(value, list):
        return tuple(value)
    if isinstance(default, int) and not isinstance(default, bool) and isinstance(value, float):
        return int(value)
    return value


# Whole numbers a float may stand for exactly (TOML writes 720.0 as readily as 720).
_EXACT = 2.0**53


def _fits(value, default) -> bool:
    """Whether ``value`` is of the kind of ``default``; numbers must be finite."""
    number = _number(value)
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int | float):
        return number and (
            not isinstance(default, int)
            or isinstance(value, int)
            or (float(value).is_integer() and abs(value) < _EXACT)
        )
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, tuple) or default is None:
        return (
            value is None
            or number
            or isinstance(value, str)
            or (isinstance(value, list) and all(_number(v) for v in value))
        )
    return isinstance(value, type(default))


def _kind(default) -> str:
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, int | float):
        return "a whole number" if isinstance(default, int) else "a finite number"
    if isinstance(default, str):
        return "a string"
    return "a finite number, a string or a list of finite numbers"


def _catalog_path(value, base: Path, name: str) -> Path:
    if not isinstance(value, str):
        raise SceneError(
            f"{name}: catalog must be a name ({', '.join(CATALOGS)}) or a path, got {echo(value)}"
        )
    if value in CATALOGS:
        return ASSETS / CATALOGS[value]
    return base / value


def load_tracks(scene: Scene) -> Tracks:
    with scene_limits(scene):
        return read_log(
            scene.log, format=scene.log_format, thresholds=scene.thresholds, **scene.log_options
        )


def load_scene_catalog(scene: Scene) -> Catalog:
    with scene_limits(scene):
        catalog = load_catalog(scene.catalog)
    for word, target in scene.actions.items():
        if target not in catalog.motions:
            raise SceneError(
                f"{Path(scene.source).name}: [actions] {word} = {echo(target)} "
                f"names no motion; motions: {', '.join(catalog.motions)}"
            )
    return replace(catalog, aliases={**catalog.aliases, **scene.actions}, _warned=set())


def scene_openings(scene: Scene, tracks: Tracks) -> Openings:
    """Where agents leave and enter in ``scene`` (its [building] openings settings)."""
    from replay.simlog.exits import openings

    b = scene.building
    return openings(tracks, source=b.openings_from, extra=b.openings)


def scene_animation(
    scene: Scene, *, tracks: Tracks | None = None, opened: Openings | None = None
) -> tuple[Tracks, Catalog, Animation]:
    """Read the log (unless ``tracks`` are given) and the catalog and schedule every
    agent, walking out by the scene's openings (``opened``, if already resolved) on the
    default avatar's body, as :class:`replay.pipeline.SceneRenderer` animates it."""
    with scene_limits(scene):
        tracks = load_tracks(scene) if tracks is None else tracks
        catalog = load_scene_catalog(scene)
        opened = scene_openings(scene, tracks) if opened is None else opened
        from replay.render.ground_contact import default_body

        body = default_body(catalog.skeleton)
        return (
            tracks,
            catalog,
            animate(tracks, catalog, scene.animation, openings=opened, body=body),
        )
