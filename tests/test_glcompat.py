"""The backend choice and the two upstream fixes in replay.render.glcompat.

A GL platform can be chosen once per process, so every GL check runs in a fresh
subprocess (``sys.executable``), with and without the fix: the unfixed run shows the
probe really detects the upstream bug, the fixed run shows the fix removes it.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from replay.errors import RenderError
from replay.render import glcompat

pytestmark = pytest.mark.gl  # every test here draws with a headless GL context

ROOT = Path(__file__).resolve().parents[1]

# Renders a lit box with raw pyrender; prints per-frame program counts and RSS (MiB).
CACHE_PROBE = """
import json, os, sys
fix, frames = sys.argv[1] == "fix", int(sys.argv[2])
from replay.render import glcompat
if fix:
    glcompat.select_backend("osmesa")
else:
    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
import numpy as np, pyrender, trimesh
import OpenGL

def rss():
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

scene = pyrender.Scene(ambient_light=(0.3, 0.3, 0.3))
scene.add(pyrender.Mesh.from_trimesh(trimesh.creation.box((1, 1, 1))))
scene.add(pyrender.DirectionalLight(intensity=3.0), pose=np.eye(4))
pose = np.eye(4); pose[2, 3] = 3
scene.add(pyrender.PerspectiveCamera(yfov=1.0), pose=pose)
r = pyrender.OffscreenRenderer(64, 36)
programs, memory = [], []
for _ in range(frames):
    r.render(scene)
    programs.append(len(r._renderer._program_cache._program_cache))
    memory.append(rss())
print(json.dumps({"programs": programs, "rss": memory, "pyopengl": OpenGL.__version__,
                  "handles_equal": glcompat.context_handles_compare_equal(),
                  "patched": glcompat.context_key_patched()}))
"""

# Renders moving capsules through replay.render.renderer.Renderer (the in-place update path).
RENDERER_PROBE = """
import json, os, sys
import numpy as np, trimesh
from replay.render.renderer import Renderer, top_down
frames = int(sys.argv[1])

def rss():
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

floor = trimesh.creation.box((8, 0.1, 8))
cap = trimesh.creation.capsule(height=1.2, radius=0.3, count=[12, 12])
faces = [cap.faces + i * len(cap.vertices) for i in range(4)]
colors = np.full((4 * len(cap.vertices), 3), 0.8)
programs, memory = [], []
with Renderer(floor, np.concatenate(faces), colors, width=64, height=36, antialias=1,
              camera=top_down(floor.bounds, aspect=64 / 36)) as r:
    for f in range(frames):
        shift = np.repeat(np.arange(4)[:, None] * [1.5, 0, 0] + [f * 0.01, 0, 0],
                          len(cap.vertices), axis=0)
        r.render(np.tile(cap.vertices, (4, 1)) + shift)
        programs.append(r.gl_objects()["programs"])
        memory.append(rss())
print(json.dumps({"programs": programs, "rss": memory}))
"""

# Two EGL renderers; delete one, then draw with the other.
EGL_PROBE = """
import json, os, sys
fix = sys.argv[1] == "fix"
if fix:
    from replay.render import glcompat
    glcompat.select_backend("egl")
else:
    os.environ["PYOPENGL_PLATFORM"] = "egl"
import numpy as np, pyrender, trimesh

def scene():
    s = pyrender.Scene(ambient_light=(0.3, 0.3, 0.3), bg_color=(0, 0, 0, 1))
    s.add(pyrender.Mesh.from_trimesh(trimesh.creation.box((1, 1, 1))))
    s.add(pyrender.DirectionalLight(intensity=3.0), pose=np.eye(4))
    pose = np.eye(4); pose[2, 3] = 3
    s.add(pyrender.PerspectiveCamera(yfov=1.0), pose=pose)
    return s

out = {}
a, b = pyrender.OffscreenRenderer(32, 32), pyrender.OffscreenRenderer(32, 32)
sa, sb = scene(), scene()
out["before"] = int(b.render(sb)[0][16, 16, 0])
a.delete()
try:
    out["after"] = int(b.render(sb)[0][16, 16, 0])
except Exception as err:
    out["error"] = type(err).__name__ + ": " + " ".join(str(err).split())[:300]
if fix:
    out["refs_one"] = sum(glcompat.display_refs().values())
    b.delete()
    out["refs_none"] = sum(glcompat.display_refs().values())
    c = pyrender.OffscreenRenderer(32, 32)  # the display was terminated: re-initialised
    out["fresh"] = int(c.render(scene())[0][16, 16, 0])
    c.delete()
print(json.dumps(out))
"""


def need(ok: bool, why: str) -> None:
    """Skip outside CI, fail inside it: a missing GL library must not pass silently."""
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)


def run_probe(script: str, *args: str, env_extra=None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(env_extra or {})
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    assert done.returncode == 0, f"probe failed:\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def osmesa_ok() -> None:
    need(not glcompat._library_problem("osmesa"), "OSMesa missing: apt-get install libosmesa6")


def egl_ok() -> None:
    need(not glcompat._library_problem("egl"), "EGL missing: apt-get install libegl1 libopengl0")


@pytest.mark.slow
def test_osmesa_program_cache_hits_with_fix():
    # Fails when the bug exists and the patch is missing, whichever PyOpenGL this is.
    osmesa_ok()
    out = run_probe(CACHE_PROBE, "fix", "200")
    assert set(out["programs"]) == {out["programs"][0]}, "a shader was compiled per frame"
    assert out["rss"][-1] - out["rss"][10] < 20, f"memory grew: {out['rss'][::40]}"
    assert out["patched"] == (not out["handles_equal"]), "patched only where the bug exists"


@pytest.mark.slow
def test_osmesa_bug_detector_agrees_with_the_unpatched_renderer():
    # Unpatched, pyrender compiles a program per frame exactly when the detector says
    # context handles compare unequal (PyOpenGL 3.1.x); with 4.0 it caches them.
    osmesa_ok()
    out = run_probe(CACHE_PROBE, "nofix", "8")
    assert not out["patched"]
    if out["handles_equal"]:
        assert out["programs"] == [out["programs"][0]] * 8, out
    else:
        assert out["programs"] == list(range(1, 9)), out


def test_context_handle_detector_on_both_kinds_of_handle():
    # The two handle types PyOpenGL has shipped: 3.1's compare by identity, 4.0's by
    # address. Built here from ctypes alone, so both cases run under either version.
    import ctypes

    class Identity(ctypes.Structure):
        pass

    class ByAddress(ctypes.Structure):
        pass

    identity_ptr = type("IdentityPtr", (ctypes.POINTER(Identity),), {"_type_": Identity})
    by_address_ptr = type(
        "ByAddressPtr",
        (ctypes.POINTER(ByAddress),),
        {
            "_type_": ByAddress,
            "__eq__": lambda a, b: (
                ctypes.cast(a, ctypes.c_void_p).value == ctypes.cast(b, ctypes.c_void_p).value
            ),
            "__hash__": lambda a: hash(ctypes.cast(a, ctypes.c_void_p).value),
        },
    )

    class Platform:
        def __init__(self, restype):
            self.GetCurrentContext = type("Fn", (), {"restype": restype})()

    for restype, expected in (
        (identity_ptr, False),
        (by_address_ptr, True),
        (ctypes.c_void_p, True),
    ):
        assert glcompat.context_handles_compare_equal(Platform(restype)) is expected


@pytest.mark.slow
def test_renderer_flat_over_200_frames():
    osmesa_ok()
    out = run_probe(RENDERER_PROBE, "200")
    assert set(out["programs"]) == {out["programs"][0]}
    growth = out["rss"][-1] - out["rss"][10]
    assert growth < 20, f"RSS grew {growth:.1f} MiB over 190 frames"


@pytest.mark.slow
def test_egl_deleting_one_renderer_keeps_the_other():
    egl_ok()
    out = run_probe(EGL_PROBE, "fix")
    assert "error" not in out, out["error"]
    assert out["after"] == out["before"] > 0
    assert out["refs_one"] == 1 and out["refs_none"] == 0
    assert out["fresh"] == out["before"]


@pytest.mark.slow
def test_egl_probe_detects_the_upstream_bug():
    # If this fails, upstream stopped terminating the shared display on delete.
    egl_ok()
    out = run_probe(EGL_PROBE, "nofix")
    assert "EGL_BAD_DISPLAY" in out.get("error", ""), out


@pytest.mark.slow
def test_env_variable_wins_over_setting():
    egl_ok()
    # OpenGL imported first (as a user's own code may): PyOpenGL 3.1 loads its EGL
    # class, 4.0 its LinuxPlatform, which serves EGL too; both must be accepted.
    for imported_first in ("OpenGL.platform", "replay.render.glcompat"):
        script = f"""
import json
import {imported_first}
from replay.render import glcompat
import OpenGL.platform
from OpenGL.plugins import PlatformPlugin
loaded = type(OpenGL.platform.PLATFORM)
print(json.dumps({{"chosen": glcompat.select_backend("osmesa"),
                  "platform": loaded.__module__ + "." + loaded.__qualname__,
                  "egl": PlatformPlugin.by_name("egl").import_path}}))
"""
        out = run_probe(script, env_extra={"PYOPENGL_PLATFORM": "egl"})
        assert out["chosen"] == "egl" and out["platform"] == out["egl"], out


def test_default_is_osmesa_and_repeat_calls_are_idempotent():
    osmesa_ok()
    script = """
from replay.render import glcompat
first = glcompat.select_backend()
print('{"first": "%s", "again": "%s"}' % (first, glcompat.select_backend()))
"""
    assert run_probe(script) == {"first": "osmesa", "again": "osmesa"}


def test_opengl_imported_with_another_platform_is_refused():
    osmesa_ok()
    script = """
import json, os
os.environ["PYOPENGL_PLATFORM"] = "osmesa"
import OpenGL.GL
del os.environ["PYOPENGL_PLATFORM"]
from replay.render import glcompat
from replay.errors import RenderError
try:
    glcompat.select_backend("egl")
    print(json.dumps({"error": None}))
except RenderError as err:
    print(json.dumps({"error": str(err)}))
"""
    msg = run_probe(script)["error"]
    assert msg and "already imported with platform 'osmesa'" in msg
    assert "before anything imports pyrender or OpenGL" in msg


def test_unknown_backend_names_the_choices(monkeypatch):
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    with pytest.raises(RenderError, match=r"unknown headless GL backend 'vulkan'.*osmesa, egl"):
        glcompat.select_backend("vulkan")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "glx")
    with pytest.raises(RenderError, match=r"PYOPENGL_PLATFORM: unknown .* 'glx'"):
        glcompat.select_backend()


def test_no_working_backend_says_what_to_install(monkeypatch):
    # The libraries are present here; pretend none loads to check the message.
    monkeypatch.setattr(glcompat, "_loads", lambda lib: False)
    with pytest.raises(
        RenderError,
        match=r"no headless OpenGL backend works; "
        r"osmesa: cannot load libOSMesa \(.*libosmesa6\); "
        r"egl: cannot load libEGL \(.*libegl1",
    ):
        glcompat._first_working()


def test_default_falls_back_to_egl_when_osmesa_is_missing(monkeypatch):
    monkeypatch.setattr(glcompat, "_loads", lambda lib: lib != "OSMesa")
    assert glcompat._first_working() == "egl"
