"""Headless rendering of a static building and one merged, deforming avatar mesh.

Conventions: world frame Y up, metres. A camera pose is a (4, 4) camera-to-world
matrix in the OpenGL convention (the camera looks along its -Z axis, +Y is screen up).
Images are (H, W, 3) uint8 RGB, row 0 at the top.

The building is uploaded to the GPU once. All avatars share ONE mesh whose position
and normal buffers are rewritten in place each frame with ``glBufferSubData``: no GL
object is created or deleted after the first frame, which is both the fastest path
measured (docs/benchmarks.md: 0.85-0.99 of drawing static triangles, 1.6-2.5x one
re-created node per avatar) and what keeps memory flat over long renders.

This module and :mod:`replay.render.glcompat` are the only ones that import pyrender or
OpenGL; they are imported lazily, after :func:`replay.render.glcompat.select_backend`.
Cameras (:class:`Camera`, :func:`look_at`, :func:`top_down`, :func:`overview`) live in
:mod:`replay.render.camera`, which needs no GL, and are re-exported here.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from replay import limits
from replay.errors import RenderError
from replay.render import glcompat
from replay.render.camera import Camera, look_at, overview, top_down
from replay.render.normals import prepared_vertex_normals, vertex_normals_operator

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "Camera",
    "Lighting",
    "Renderer",
    "downsample",
    "look_at",
    "overview",
    "top_down",
]


@dataclass(frozen=True)
class Lighting:
    """A directional sun and ambient light.

    Attributes
    ----------
    direction : (3,) float
        Direction the sunlight travels (world frame).
    intensity : float
        Sun intensity (pyrender units, W/m^2 for directional lights).
    ambient : float
        Ambient light level, 0..1 on every channel.
    """

    direction: tuple = (-0.4, -1.0, -0.3)
    intensity: float = 3.0
    ambient: float = 0.35
    color: tuple = (1.0, 1.0, 1.0)


def downsample(image: ArrayLike, factor: int) -> np.ndarray:
    """Average `factor` x `factor` pixel blocks (the supersampling resolve).

    Parameters
    ----------
    image : array_like, shape (H * factor, W * factor, 3) uint8
    factor : int

    Returns
    -------
    ndarray, shape (H, W, 3) uint8, each the rounded mean of its block
    """
    rgb = np.ascontiguousarray(image, dtype=np.uint8)
    if factor == 1:
        return rgb
    from PIL import Image  # a dependency of imageio

    # Pillow's box reduce: ~15x faster than a numpy mean over reshaped blocks at 720p.
    return np.asarray(Image.fromarray(rgb).reduce(int(factor)))


def _rgba(colors, n: int, what: str) -> np.ndarray:
    c = np.asarray(colors, dtype=np.float32)
    if c.ndim == 1:
        c = np.broadcast_to(c, (n, c.shape[0]))
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 4):
        raise RenderError(f"{what}: expected ({n}, 3) or ({n}, 4) colours, got {c.shape}")
    if not np.all((c >= 0) & (c <= 1)):
        raise RenderError(f"{what}: colours must lie in 0..1 (float RGB[A])")
    out = np.ones((n, 4), dtype=np.float32)
    out[:, : c.shape[1]] = c
    return out


def _import_pyrender():
    try:
        import pyrender
    except ImportError as err:
        raise RenderError(
            f"cannot import pyrender ({err}); pip install pyrender2 'PyOpenGL>=3.1.9'"
        ) from err
    return pyrender


class Renderer:
    """Off-screen renderer of a static building and one merged avatar mesh.

    Use as a context manager (or call :meth:`close`) to free the GL context.

    Parameters
    ----------
    building : trimesh.Trimesh or None
        Static geometry in world coordinates, uploaded once. Its visual colours are
        used when it has any.
    faces : array_like, shape (F, 3) int, or None
        Triangles of all avatars, indexing the merged vertex array (counter-clockwise
        seen from outside). None: no avatars.
    colors : array_like, shape (V, 3) or (V, 4), float in 0..1
        Per-vertex avatar colour (repeat one colour per agent for agent colours);
        V is the merged vertex count every :meth:`render` call must match.
    width, height : int
        Output image size in pixels.
    backend : {"osmesa", "egl"} or None
        Headless GL backend; see :func:`replay.render.glcompat.select_backend`.
    antialias : int
        Supersampling factor: render at ``antialias`` times the size in each axis and
        average down (1 = off). Works the same on every backend.
    background : sequence of 3 floats
        Clear colour, RGB in 0..1.
    shadows : bool
        Directional shadows cast by the sun.
    camera : Camera or None
        Initial camera; None frames the building with :func:`overview`.
    lighting : Lighting
    """

    def __init__(
        self,
        building: trimesh.Trimesh | None = None,
        faces: ArrayLike | None = None,
        colors: ArrayLike | None = None,
        *,
        width: int = 640,
        height: int = 360,
        backend: str | None = None,
        antialias: int = 2,
        background: ArrayLike = (1.0, 1.0, 1.0),
        shadows: bool = False,
        camera: Camera | None = None,
        lighting: Lighting | None = None,
    ):
        if int(width) < 1 or int(height) < 1 or int(antialias) < 1:
            raise RenderError(
                f"renderer: width, height and antialias must be >= 1, got "
                f"{width}x{height}, antialias {antialias}"
            )
        self.width, self.height, self.antialias = int(width), int(height), int(antialias)
        limits.check(
            "pixels",
            float(self.width) * self.height * self.antialias**2,
            where="renderer",
            asked=f"{self.width} x {self.height} at antialias {self.antialias}",
        )
        background = _rgba(background, 1, "background")[0, :3]
        # pyrender objects (untyped): the off-screen context, the merged avatar mesh's
        # primitive and node, and the GL buffer names of its positions, normals, colours.
        self._offscreen: Any = None
        self._depth: np.ndarray | None = None  # the last frame's depth (supersampled)
        self._avatar: Any = None
        self._avatar_node: Any = None
        self._colors = np.zeros((0, 4), dtype=np.float32)
        self._streams: list[int] | None = None
        self.backend = glcompat.select_backend(backend)
        self._pyrender = pyrender = _import_pyrender()
        self._flags = pyrender.RenderFlags.SHADOWS_DIRECTIONAL if shadows else 0
        lighting = lighting or Lighting()
        self._scene = pyrender.Scene(
            bg_color=(*background, 1.0), ambient_light=(lighting.ambient,) * 3
        )
        self._building_bounds: np.ndarray | None = None
        if building is not None:
            self._add_building(building)
        if faces is not None:
            self._add_avatars(faces, colors)
        self._add_sun(lighting)
        self._camera_node = self._scene.add(self._pyrender.PerspectiveCamera(yfov=1.0))
        self.camera = camera or overview(self._frame_bounds(), aspect=width / height)
        self._offscreen = self._open_context()

    # ----------------------------------------------------------------- set-up
    def _open_context(self):
        try:
            return self._pyrender.OffscreenRenderer(
                self.width * self.antialias, self.height * self.antialias
            )
        except Exception as err:  # GL errors arrive as many unrelated types
            raise RenderError(
                f"{self.backend} backend: cannot create a {self.width}x{self.height} GL "
                f"context ({type(err).__name__}: {err}); check the GL libraries "
                f"({glcompat.install_hint(self.backend)}) or try the other backend"
            ) from err

    def _add_building(self, building) -> None:
        import trimesh

        if not isinstance(building, trimesh.Trimesh) or len(building.faces) == 0:
            raise RenderError(
                f"building: expected a non-empty trimesh.Trimesh, got {type(building).__name__}"
            )
        mesh = self._pyrender.Mesh.from_trimesh(building, smooth=False)
        self._scene.add(mesh, name="building")
        self._building_bounds = np.asarray(building.bounds, dtype=np.float64)

    def _add_avatars(self, faces, colors) -> None:
        if colors is None:
            raise RenderError("avatars: faces given without per-vertex colours")
        n = len(np.asarray(colors))
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise RenderError(
                f"avatars: expected (F, 3) integer faces, got {faces.shape} {faces.dtype}"
            )
        if faces.size and (faces.min() < 0 or faces.max() >= n):
            raise RenderError(
                f"avatars: face indices must lie in 0..{n - 1} (V = {n} "
                f"colours), found {faces.min()}..{faces.max()}"
            )
        self._colors = _rgba(colors, n, "avatars")
        # Positions and normals, each contiguous: sent to GL as they are every frame.
        self._stream = np.zeros((2, n, 3), dtype=np.float32)
        self._stream[1, :, 1] = 1.0
        self._faces = faces.astype(np.uint32)
        self._corners = np.ascontiguousarray(faces.T, dtype=np.intp)
        self._normals_op = vertex_normals_operator(faces, n)
        if n == 0 or len(faces) == 0:
            return  # nothing to draw; render() still checks V == 0
        self._avatar = self._pyrender.Primitive(
            positions=self._stream[0],
            normals=self._stream[1],
            color_0=self._colors,
            indices=self._faces,
            # Blended: colours' alpha fades agents in and out and softens contact
            # shadows; opaque vertices (alpha 1) draw as without blending.
            material=self._pyrender.MetallicRoughnessMaterial(
                metallicFactor=0.0, roughnessFactor=0.8, alphaMode="BLEND"
            ),
        )
        self._avatar_node = self._scene.add(self._pyrender.Mesh([self._avatar]), name="avatars")

    def _add_sun(self, lighting: Lighting) -> None:
        direction = np.asarray(lighting.direction, dtype=np.float64)
        light = self._pyrender.DirectionalLight(color=lighting.color, intensity=lighting.intensity)
        up = (0.0, 0.0, 1.0) if abs(direction[1]) > 0.99 * np.linalg.norm(direction) else None
        pose = look_at(-direction, (0, 0, 0), **({"up": up} if up else {}))
        self._scene.add(light, pose=pose)

    def _frame_bounds(self) -> np.ndarray:
        if self._building_bounds is not None:
            return self._building_bounds
        return np.array([[-5.0, 0.0, -5.0], [5.0, 2.0, 5.0]])

    # ---------------------------------------------------------------- per frame
    @property
    def n_vertices(self) -> int:
        """V, the merged avatar vertex count :meth:`render` expects."""
        return len(self._colors)

    @property
    def camera(self) -> Camera:
        return self._camera

    @camera.setter
    def camera(self, camera: Camera) -> None:
        if not isinstance(camera, Camera):
            raise RenderError(
                f"camera: expected a replay.render.renderer.Camera, got {type(camera).__name__}"
            )
        pr = self._pyrender
        if camera.orthographic:
            gl_camera = pr.OrthographicCamera(
                xmag=camera.xmag, ymag=camera.ymag, znear=camera.znear, zfar=camera.zfar
            )
        else:
            gl_camera = pr.PerspectiveCamera(yfov=camera.yfov, znear=camera.znear, zfar=camera.zfar)
        # Swapping the node's camera object creates no GL state.
        self._camera_node.camera = gl_camera
        self._scene.set_pose(self._camera_node, camera.pose)
        self._camera = camera

    def set_colors(self, colors: np.ndarray) -> None:
        """Replace the per-vertex avatar colours, shape (V, 3) or (V, 4), or one colour."""
        self._colors = _rgba(colors, self.n_vertices, "set_colors")
        if self._streams is not None:
            self._send(self._streams[2], self._colors)
        elif self._avatar is not None:
            self._avatar.color_0 = self._colors

    def render(
        self,
        vertices: ArrayLike | None = None,
        normals: ArrayLike | None = None,
        *,
        camera: Camera | None = None,
    ) -> np.ndarray:
        """Draw one frame.

        Parameters
        ----------
        vertices : array_like, shape (V, 3), or None
            Avatar vertex positions this frame, world frame. None keeps the last
            frame's avatars (nothing is sent to GL), e.g. to draw the same instant from
            another camera; required on the first frame when there are avatars.
        normals : array_like, shape (V, 3), optional
            Unit vertex normals; computed from the faces when omitted.
        camera : Camera, optional
            Becomes the current camera.

        Returns
        -------
        ndarray, shape (height, width, 3) uint8
        """
        if self._offscreen is None:
            raise RenderError("renderer: render() after close()")
        if camera is not None:
            self.camera = camera
        self._update_avatars(vertices, normals)
        try:
            color, self._depth = self._offscreen.render(self._scene, flags=self._flags)
        except Exception as err:  # PyOpenGL raises GLError, EGLError, ctypes errors ...
            raise RenderError(
                f"{self.backend} backend: drawing failed ({type(err).__name__}: {err})"
            ) from err
        if self._streams is None and self._avatar is not None:
            self._adopt_buffers()
        return self._downsample(color)

    def depth(self) -> np.ndarray:
        """Distance (H, W) float32 in metres along the view axis of the nearest surface
        the last :meth:`render` drew, at output size (the nearest of each supersampled
        block); 0 where nothing was drawn. Overlays test against it to stay behind what
        stands in front of the floor."""
        if self._depth is None:
            raise RenderError("renderer: depth() before the first render()")
        depth = np.asarray(self._depth, dtype=np.float32)
        camera = self._camera
        if camera.orthographic:
            # pyrender linearises every depth image as a perspective one; undo that and
            # map the normalised depth linearly, as an orthographic projection has it.
            n, f = camera.znear, camera.zfar
            assert f is not None  # an orthographic camera's zfar is finite (Camera checks)
            drawn = depth > 0
            ndc = (f + n - 2.0 * n * f / np.where(drawn, depth, 1.0)) / (f - n)
            depth = np.where(drawn, n + (ndc + 1.0) * 0.5 * (f - n), 0.0).astype(np.float32)
        k = self.antialias
        if k > 1:
            blocks = np.where(depth > 0, depth, np.inf).reshape(self.height, k, self.width, k)
            nearest = blocks.min(axis=(1, 3))
            depth = np.where(np.isfinite(nearest), nearest, 0.0).astype(np.float32)
        return depth

    def _update_avatars(self, vertices, normals) -> None:
        n = self.n_vertices
        if vertices is None:
            if n and self._avatar is not None and self._avatar._vaid is None:
                raise RenderError(
                    f"render: expected ({n}, 3) avatar vertices for the first frame, got None"
                )
            return
        v = self._checked(vertices, n, "vertices")
        if self._avatar is None:
            return
        positions, normal = self._stream
        positions[:] = v
        if normals is None:
            normal[:] = prepared_vertex_normals(positions, self._corners, self._normals_op)
        else:
            normal[:] = self._checked(normals, n, "normals")
        if self._flags:
            self._refresh_bounds()
        if self._streams is None:
            # Not in the GL context yet: the first draw uploads the primitive's arrays.
            self._avatar.positions, self._avatar.normals = positions, normal
        else:
            self._send(self._streams[0], positions)
            self._send(self._streams[1], normal)

    @staticmethod
    def _checked(values, n: int, what: str) -> np.ndarray:
        a = np.asarray(values)
        if a.shape != (n, 3):
            raise RenderError(f"render: expected ({n}, 3) avatar {what}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise RenderError(f"render: avatar {what} are not finite (first at vertex {bad})")
        return a

    def _adopt_buffers(self) -> None:
        """Give the avatar's position, normal and colour attributes a buffer each.

        pyrender interleaves all attributes in one buffer; rewriting it would mean a
        strided copy of every vertex each frame. After the first draw the avatar's
        vertex array object is pointed at three buffers of our own instead (created
        once, freed with the primitive), so a frame sends two contiguous arrays.
        """
        from OpenGL import GL

        prim = self._avatar
        self._offscreen._platform.make_current()
        names = [int(b) for b in np.atleast_1d(GL.glGenBuffers(3))]
        GL.glBindVertexArray(prim._vaid)
        # Attribute locations as pyrender assigns them: position, normal, colour.
        arrays = (self._stream[0], self._stream[1], self._colors)
        for location, (name, data) in enumerate(zip(names, arrays, strict=True)):
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, name)
            GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_DYNAMIC_DRAW)
            GL.glVertexAttribPointer(
                location, data.shape[1], GL.GL_FLOAT, GL.GL_FALSE, 0, ctypes.c_void_p(0)
            )
        GL.glBindVertexArray(0)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
        GL.glBufferData(GL.GL_ARRAY_BUFFER, 0, None, GL.GL_STATIC_DRAW)  # free the old copy
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
        prim._buffers.extend(names)  # pyrender deletes them with the primitive
        self._streams = names

    def _send(self, name: int, data: np.ndarray) -> None:
        from OpenGL import GL

        self._offscreen._platform.make_current()
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, name)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)

    def _refresh_bounds(self) -> None:
        # The shadow camera is placed from the scene bounds, which pyrender caches.
        v = self._stream[0]
        self._avatar._bounds = np.stack([v.min(axis=0), v.max(axis=0)])
        self._avatar_node.mesh._bounds = None
        self._scene._bounds = None

    def _downsample(self, color: np.ndarray) -> np.ndarray:
        return downsample(color[:, :, :3], self.antialias)

    # ------------------------------------------------------------ diagnostics
    def gl_objects(self) -> dict:
        """GL state counts, to check that nothing is re-created per frame.

        Returns
        -------
        dict
            ``programs``: compiled shader programs held by pyrender's cache;
            ``avatar_vao`` and ``avatar_buffers``: the avatar mesh's GL names (None
            before the first frame).
        """
        renderer = self._offscreen._renderer if self._offscreen else None
        programs = len(renderer._program_cache._program_cache) if renderer else 0
        prim = self._avatar
        return {
            "programs": programs,
            "avatar_vao": None if prim is None else prim._vaid,
            "avatar_buffers": None if prim is None else tuple(int(b) for b in prim._buffers),
        }

    # --------------------------------------------------------------- clean-up
    def close(self) -> None:
        """Free the GL context (idempotent)."""
        if self._offscreen is None:
            return
        offscreen, self._offscreen = self._offscreen, None
        import OpenGL.contextdata

        try:
            offscreen._platform.make_current()
            key = OpenGL.contextdata.getContext()
            offscreen.delete()
        except Exception as err:
            raise RenderError(
                f"{self.backend} backend: closing the GL context failed "
                f"({type(err).__name__}: {err})"
            ) from err
        # PyOpenGL keeps arrays per context; drop them so a new context reusing the
        # address starts clean and nothing accumulates over many renderers.
        OpenGL.contextdata.cleanupContext(key)

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
