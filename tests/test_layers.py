"""The layer rule: a stage never imports a higher one, and only the render stage imports
the GL and video libraries. Every module of the package is parsed (ast), so imports
inside functions count too.

Stages, lowest first: errors/files < motion < simlog < animation < render <
scene/pipeline/explain/view < cli.
"""

import ast
from pathlib import Path

import pytest
from conftest import ROOT

PACKAGE = ROOT / "replay"
STAGES = {
    "errors": 0,
    "limits": 0,
    "files": 0,
    "motion": 1,
    "simlog": 2,
    "animation": 3,
    "render": 4,
    "scene": 5,
    "pipeline": 5,
    "parallel": 5,  # one render over worker processes (pipeline below it)
    "cluster": 5,  # the same over Dask
    "explain": 5,  # reads an animation and the log; no GL
    "view": 5,  # the viewer's server: scenes, pipelines and explain
    "cli": 6,
    "__main__": 6,
}
# Only replay/render/ may import these (docs/rendering.md).
RENDER_ONLY = ("pyrender", "OpenGL", "imageio", "imageio_ffmpeg")
MODULES = sorted(PACKAGE.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def stage(module: str) -> int | None:
    """The stage of ``replay.X...`` (None for the package root and its attributes)."""
    parts = module.split(".")
    return STAGES.get(parts[1]) if len(parts) > 1 else None


def imports(source: str, name: str, *, is_package: bool) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the source of module ``name``."""
    found = []
    package = name if is_package else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = node.module or ""
            if node.level:  # relative: resolve against the module's package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            found.append((node.lineno, target))
            # `from replay import render` imports the stage the alias names
            found += [(node.lineno, f"{target}.{a.name}") for a in node.names if target == "replay"]
    return sorted(found)


def violations(source: str, name: str, *, is_package: bool = False) -> list[str]:
    own = stage(name)
    in_render = name.split(".")[1:2] == ["render"]
    problems = []
    for line, target in imports(source, name, is_package=is_package):
        if target.split(".")[0] in RENDER_ONLY and not in_render:
            problems.append(f"{name}:{line}: imports {target} (only replay/render/ may)")
        theirs = stage(target) if target.startswith("replay.") else None
        if own is not None and theirs is not None and theirs > own:
            problems.append(f"{name}:{line}: stage {own} imports {target} (stage {theirs})")
    return problems


def test_every_module_belongs_to_a_known_stage():
    unknown = [
        module_name(p)
        for p in MODULES
        if module_name(p) != "replay" and stage(module_name(p)) is None
    ]
    assert not unknown, f"add their stage to STAGES: {unknown}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_higher_stage_or_gl_outside_render(path):
    source = path.read_text(encoding="utf-8")
    problems = violations(source, module_name(path), is_package=path.name == "__init__.py")
    assert not problems, "\n".join(problems)


def test_the_checker_catches_each_kind_of_violation():
    # The rule can fail: lazy, relative and package-alias imports all count.
    source = (
        "import numpy\n"
        "def f():\n"
        "    import pyrender\n"
        "    from replay.render import renderer\n"
        "from ..animation import schedule\n"
        "from replay import scene, __version__\n"
        "from replay.errors import MotionError\n"
    )
    problems = violations(source, "replay.motion.probe")
    assert problems == [
        "replay.motion.probe:3: imports pyrender (only replay/render/ may)",
        "replay.motion.probe:4: stage 1 imports replay.render (stage 4)",
        "replay.motion.probe:5: stage 1 imports replay.animation (stage 3)",
        "replay.motion.probe:6: stage 1 imports replay.scene (stage 5)",
    ]
    assert violations("import OpenGL.GL\nimport imageio.v3\n", "replay.render.video") == []
    assert violations("from replay.render import camera\n", "replay.scene") == []
