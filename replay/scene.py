"""Scene files: which log, which motion catalog, and the animation settings.

A scene is a TOML file (docs/scenes.md). Every command that takes a scene also takes a
bare simulation log and then uses the defaults: the project's default catalog, 30 fps,
seed 0. Relative paths in a scene are relative to the scene file.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from .animate import Animation, AnimationOptions, animate
from .catalog import Catalog, load_catalog
from .errors import SceneError
from .simlog import SpeedThresholds, Tracks, read_log

SCENE_VERSION = 1
# assets/ sits beside the package in the repository (the Makefile installs it editable).
ASSETS = Path(os.environ.get("REPLAY_ASSETS", Path(__file__).resolve().parents[1] / "assets"))
CATALOGS = {"default": "catalog.toml", "cmu": "cmu_catalog.toml"}
_KEYS = {"version", "log", "log_format", "log_options", "catalog", "thresholds",
         "animation", "actions"}


@dataclass(frozen=True)
class Scene:
    """A parsed scene (or the defaults around a bare log)."""

    source: str
    log: Path
    log_format: str | None = None
    log_options: dict = field(default_factory=dict)
    catalog: Path = ASSETS / CATALOGS["default"]
    thresholds: SpeedThresholds = SpeedThresholds()
    animation: AnimationOptions = AnimationOptions()
    actions: dict = field(default_factory=dict)


def load_scene(path, *, catalog: str | None = None) -> Scene:
    """A scene from a ``.toml`` file, or the default scene around a bare log file.

    ``catalog`` (a name from CATALOGS or a path) overrides the scene's catalog.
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
    return scene


def _parse(path: Path) -> Scene:
    name = path.name
    try:
        spec = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{name}: not valid TOML: {err}") from err
    unknown = set(spec) - _KEYS
    if unknown:
        raise SceneError(f"{name}: unknown key(s) {', '.join(sorted(unknown))}; known: "
                         f"{', '.join(sorted(_KEYS))}")
    if spec.get("version", SCENE_VERSION) != SCENE_VERSION:
        raise SceneError(f"{name}: scene version {spec['version']!r} unknown; this reader "
                         f"knows {SCENE_VERSION}")
    if "log" not in spec:
        raise SceneError(f"{name}: expected log = \"path/to/log\", found no log key")
    base = path.parent
    actions = _table(spec, "actions", name)
    for word, target in actions.items():
        if not isinstance(target, str):
            raise SceneError(f"{name}: [actions] {word} must name a motion, got {target!r}")
    return Scene(
        source=str(path),
        log=base / spec["log"],
        log_format=spec.get("log_format"),
        log_options=_table(spec, "log_options", name),
        catalog=_catalog_path(spec.get("catalog", "default"), base, name),
        thresholds=_options(SpeedThresholds, _table(spec, "thresholds", name), name,
                            "thresholds"),
        animation=_options(AnimationOptions, _table(spec, "animation", name), name,
                           "animation"),
        actions=actions,
    )


def _table(spec: dict, key: str, name: str) -> dict:
    value = spec.get(key, {})
    if not isinstance(value, dict):
        raise SceneError(f"{name}: [{key}] must be a table, got {value!r}")
    return value


def _options(cls, values: dict, name: str, section: str):
    known = {f.name: f for f in fields(cls)}
    for key, value in values.items():
        if key not in known:
            raise SceneError(f"{name}: [{section}] unknown key {key!r}; known: "
                             f"{', '.join(known)}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SceneError(f"{name}: [{section}] {key} must be a number, got {value!r}")
    try:
        return cls(**values)
    except Exception as err:  # the dataclass's own validation, e.g. SpeedThresholds
        raise SceneError(f"{name}: [{section}] {err}") from err


def _catalog_path(value, base: Path, name: str) -> Path:
    if not isinstance(value, str):
        raise SceneError(f"{name}: catalog must be a name ({', '.join(CATALOGS)}) or a "
                         f"path, got {value!r}")
    if value in CATALOGS:
        return ASSETS / CATALOGS[value]
    return base / value


def load_tracks(scene: Scene) -> Tracks:
    return read_log(scene.log, format=scene.log_format, thresholds=scene.thresholds,
                    **scene.log_options)


def load_scene_catalog(scene: Scene) -> Catalog:
    catalog = load_catalog(scene.catalog)
    for word, target in scene.actions.items():
        if target not in catalog.motions:
            raise SceneError(f"{Path(scene.source).name}: [actions] {word} = {target!r} "
                             f"names no motion; motions: {', '.join(catalog.motions)}")
    return replace(catalog, aliases={**catalog.aliases, **scene.actions}, _warned=set())


def scene_animation(scene: Scene) -> tuple[Tracks, Catalog, Animation]:
    """Read the log and the catalog and schedule every agent."""
    tracks = load_tracks(scene)
    catalog = load_scene_catalog(scene)
    return tracks, catalog, animate(tracks, catalog, scene.animation)
