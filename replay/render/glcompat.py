"""Headless OpenGL: choose the backend and patch two upstream bugs, in one place.

PyOpenGL fixes its platform (``PYOPENGL_PLATFORM``) the first time ``OpenGL`` is
imported, so :func:`select_backend` must run before anything imports pyrender or
OpenGL; :mod:`replay.render.renderer` calls it for you. Two backends are supported:

``osmesa`` (default)
    Mesa's off-screen software renderer (Debian ``libosmesa6``). Faster on CPU-only
    machines.
``egl``
    EGL with a surfaceless context (Debian ``libegl1`` plus a driver, e.g.
    ``libegl-mesa0``); uses a GPU when there is one.

Two upstream bugs, each patched only where it exists (docs/rendering.md has the table):

1. OSMesa shader cache (PyOpenGL up to 3.1.10; fixed in 4.0). ``OpenGL.contextdata.
   getContext()`` returns a new ctypes pointer object on every call. In 3.1.x such
   pointers hash by address but compare by identity, so every dictionary keyed on the
   context misses: pyrender compiles a new shader program on every draw and memory
   grows without bound. PyOpenGL 4.0 gives its opaque handles an ``__eq__`` by
   address, which fixes it. :func:`context_handles_compare_equal` tells which case
   this process has; only where they do not is ``getContext`` made to return the
   pointer's integer address (what the EGL platform returns already).
2. EGL display teardown (pyrender 0.1.45, pyrender2 0.2.2, pyrender-maintained; any
   PyOpenGL). Deleting a pyrender ``OffscreenRenderer`` calls
   ``eglTerminate`` on the display, which is the one default display every renderer
   in the process shares, so all other renderers fail with ``EGL_BAD_DISPLAY``. The
   patch reference-counts displays and terminates one only when its last context is
   destroyed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import threading
from typing import Any

from replay.errors import RenderError

BACKENDS = ("osmesa", "egl")
DEFAULT_BACKEND = "osmesa"

# What to install when a backend's library is missing, for the error message.
_INSTALL = {
    "osmesa": "Debian/Ubuntu: apt-get install libosmesa6",
    "egl": "Debian/Ubuntu: apt-get install libegl1 libopengl0 libegl-mesa0",
}
_PYPI = "pip install pyrender2 'PyOpenGL>=3.1.9'"

_selected: str | None = None
_lock = threading.Lock()
_display_refs: dict[int, int] = {}


def select_backend(name: str | None = None) -> str:
    """Choose the headless GL backend and apply the compatibility patches.

    ``PYOPENGL_PLATFORM``, when set, wins over `name`; without either the default is
    OSMesa, falling back to EGL when OSMesa's library is missing. Calling again with
    the same result is a no-op.

    Parameters
    ----------
    name : {"osmesa", "egl"} or None
        The backend asked for by a setting; None for the default.

    Returns
    -------
    str
        The backend in use.

    Raises
    ------
    RenderError
        On an unknown name, when OpenGL was already imported with another platform,
        or when no backend's library can be loaded (the message says what to install).
    """
    global _selected
    env = os.environ.get("PYOPENGL_PLATFORM")
    asked = env if env else name
    source = "PYOPENGL_PLATFORM" if env else "backend setting"
    if asked is not None and asked not in BACKENDS:
        raise RenderError(
            f"{source}: unknown headless GL backend {asked!r}; expected one of "
            f"{', '.join(BACKENDS)}"
        )
    if _selected is not None and asked in (None, _selected):
        return _selected
    backend = asked if asked is not None else _first_working()
    _check_not_imported(backend)
    if asked is not None:
        problem = _library_problem(backend)
        if problem:
            raise RenderError(f"{backend} backend ({source}) unavailable: {problem}")
    os.environ["PYOPENGL_PLATFORM"] = backend
    _import_opengl(backend)
    if not context_handles_compare_equal():
        patch_context_key()
    if backend == "egl":
        patch_egl_terminate()
    _selected = backend
    return backend


def install_hint(backend: str) -> str:
    """What to install for `backend`'s libraries, e.g. for an error message."""
    return _INSTALL[backend]


def _first_working() -> str:
    problems = []
    for backend in (DEFAULT_BACKEND, *[b for b in BACKENDS if b != DEFAULT_BACKEND]):
        problem = _library_problem(backend)
        if not problem:
            return backend
        problems.append(f"{backend}: {problem}")
    raise RenderError("no headless OpenGL backend works; " + "; ".join(problems))


def _library_problem(backend: str) -> str:
    """Why `backend`'s shared libraries cannot be loaded, or '' when they can."""
    names: dict[str, list[tuple[str, ...]]] = {
        "osmesa": [("OSMesa",)],
        "egl": [("EGL",), ("OpenGL", "GL")],
    }
    for alternatives in names[backend]:
        if not any(_loads(lib) for lib in alternatives):
            found = " or ".join(f"lib{lib}" for lib in alternatives)
            return f"cannot load {found} ({_INSTALL[backend]})"
    return ""


def _loads(lib: str) -> bool:
    path = ctypes.util.find_library(lib)
    candidates = [path] if path else []
    candidates.append(f"lib{lib}.so")
    for candidate in candidates:
        try:
            ctypes.CDLL(candidate)
        except OSError:
            continue
        return True
    return False


def _check_not_imported(backend: str) -> None:
    """Refuse when OpenGL is loaded with a platform class other than `backend`'s.

    The class is compared, not the module name: PyOpenGL 3.1 has one class per platform
    (``OpenGL.platform.egl.EGLPlatform``), while 4.0 serves EGL and GLX with one
    ``OpenGL.platform.linux.LinuxPlatform`` that picks the API at run time, so an
    OpenGL imported for 'linux' already speaks EGL there.
    """
    platform = sys.modules.get("OpenGL.platform")
    current = getattr(platform, "PLATFORM", None)
    if current is None:
        return
    loaded = f"{type(current).__module__}.{type(current).__qualname__}"
    if loaded == _registered_platform(backend):
        return
    raise RenderError(
        f"OpenGL was already imported with platform {_loaded_platform_name(current)!r}, "
        f"cannot switch to {backend!r}: select the backend (replay.render.glcompat.select_backend "
        f"or PYOPENGL_PLATFORM={backend}) before anything imports pyrender or OpenGL"
    )


def _registered_platform(backend: str) -> str | None:
    """The dotted class PyOpenGL loads for the platform key `backend`."""
    from OpenGL.plugins import PlatformPlugin

    plugin = PlatformPlugin.by_name(backend)
    return plugin.import_path if plugin is not None else None


def _loaded_platform_name(current) -> str:
    from OpenGL.plugins import PlatformPlugin

    for plugin in PlatformPlugin.all():
        if plugin.loaded:
            return plugin.name
    return type(current).__module__.rsplit(".", 1)[-1]


def _import_opengl(backend: str) -> None:
    try:
        import OpenGL
        import OpenGL.contextdata
        import OpenGL.GL
    except ImportError as err:
        raise RenderError(
            f"{backend} backend: cannot import PyOpenGL ({err}); {_PYPI}, and {_INSTALL[backend]}"
        ) from err
    version = tuple(int(p) for p in OpenGL.__version__.split(".")[:3] if p.isdigit())
    if version < (3, 1, 9):
        raise RenderError(
            f"PyOpenGL {OpenGL.__version__} is too old for headless rendering "
            f"(needs >= 3.1.9); {_PYPI}"
        )


def context_handles_compare_equal(platform: Any = None) -> bool:
    """Whether two handles to one GL context compare equal on this platform.

    Decided from the type the platform's ``GetCurrentContext`` returns, so no context
    is needed: plain integers (EGL) compare equal; a ctypes pointer type is tried with
    two pointers to one address (False on PyOpenGL 3.1's OSMesa, True on 4.0's).
    `platform` defaults to the loaded ``OpenGL.platform.PLATFORM`` (:func:`select_backend`
    loads it).
    """
    if platform is None:
        from OpenGL.platform import PLATFORM as platform

    restype = getattr(platform.GetCurrentContext, "restype", None)
    if not (isinstance(restype, type) and issubclass(restype, ctypes._Pointer)):
        return True
    address = ctypes.c_void_p(0x1000)
    first, second = ctypes.cast(address, restype), ctypes.cast(address, restype)
    return first == second and hash(first) == hash(second)


def patch_context_key() -> None:
    """Make ``OpenGL.contextdata.getContext`` return a stable integer key.

    Idempotent. Every caller, including contextdata's own ``setValue`` and
    ``getValue`` and an explicitly passed context, goes through the module global,
    so replacing it covers them all.
    """
    import OpenGL.contextdata as contextdata

    original = contextdata.getContext
    if getattr(original, "_replay_patched", False):
        return

    def getContext(context=None):
        context = original(context)
        if isinstance(context, ctypes._Pointer):
            return ctypes.cast(context, ctypes.c_void_p).value
        return context

    getContext._replay_patched = True  # type: ignore[attr-defined]
    getContext.__doc__ = original.__doc__
    contextdata.getContext = getContext


def context_key_patched() -> bool:
    """Whether :func:`patch_context_key` is in effect in this process."""
    import OpenGL.contextdata as contextdata

    return bool(getattr(contextdata.getContext, "_replay_patched", False))


def patch_egl_terminate() -> None:
    """Terminate an EGL display only when the last renderer using it is deleted.

    Idempotent; needs ``PYOPENGL_PLATFORM=egl`` (importing pyrender's EGL platform
    loads PyOpenGL's EGL plugin).
    """
    try:
        from pyrender.platforms import egl
    except ImportError as err:
        raise RenderError(f"egl backend: cannot import pyrender ({err}); {_PYPI}") from err
    cls = egl.EGLPlatform
    if getattr(cls, "_replay_patched", False):
        return
    original_init = cls.init_context

    def init_context(self):
        original_init(self)
        with _lock:
            key = _display_key(self._egl_display)
            _display_refs[key] = _display_refs.get(key, 0) + 1

    cls.init_context = init_context
    cls.delete_context = _delete_egl_context
    cls._replay_patched = True


def _display_key(display) -> int:
    return ctypes.cast(display, ctypes.c_void_p).value or 0


def _delete_egl_context(self) -> None:
    from OpenGL import EGL

    display = self._egl_display
    if display is None:
        return
    if self._egl_context is not None:
        # Release it first so the context is freed now, not when next made current.
        EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
        EGL.eglDestroyContext(display, self._egl_context)
        self._egl_context = None
    with _lock:
        key = _display_key(display)
        left = _display_refs.get(key, 1) - 1
        if left > 0:
            _display_refs[key] = left
        else:
            _display_refs.pop(key, None)
            EGL.eglTerminate(display)
    self._egl_display = None


def display_refs() -> dict[int, int]:
    """Live EGL contexts per display (diagnostics and tests)."""
    with _lock:
        return dict(_display_refs)
