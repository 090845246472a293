"""Cameras: a pose and a projection, and the standard views of a scene.

Conventions: world frame Y up, metres. A camera pose is a (4, 4) camera-to-world
matrix in the OpenGL convention (the camera looks along its -Z axis, +Y is screen up).

Plain numpy: no pyrender or OpenGL here, so cameras can be built and tested without a
GL context; :mod:`replay.render.renderer` draws with them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.errors import RenderError


@dataclass(frozen=True)
class Camera:
    """A camera: a pose and a projection.

    Attributes
    ----------
    pose : ndarray, shape (4, 4)
        Camera-to-world transform (OpenGL convention: looks along -Z).
    yfov : float or None
        Vertical field of view in radians for a perspective camera; None when
        orthographic.
    xmag, ymag : float or None
        Half width and half height of the view in metres for an orthographic camera.
    znear, zfar : float
        Clip distances in metres (``zfar`` None: infinite, perspective only).
    """

    pose: np.ndarray
    yfov: float | None = np.pi / 3
    xmag: float | None = None
    ymag: float | None = None
    znear: float = 0.05
    zfar: float | None = 1000.0

    def __post_init__(self):
        pose = np.asarray(self.pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise RenderError(f"camera pose: expected a finite (4, 4) matrix, got {pose.shape}")
        object.__setattr__(self, "pose", pose)
        ortho = self.xmag is not None or self.ymag is not None
        if ortho and (self.xmag is None or self.ymag is None or self.zfar is None):
            raise RenderError("orthographic camera: needs xmag, ymag and a finite zfar")
        if not ortho and (self.yfov is None or not 0 < self.yfov < np.pi):
            raise RenderError(f"perspective camera: yfov must be in (0, pi), got {self.yfov}")

    @property
    def orthographic(self) -> bool:
        return self.xmag is not None

    @classmethod
    def looking_at(cls, eye, target, *, up=(0.0, 1.0, 0.0), **projection) -> Camera:
        """Camera at `eye` looking at `target`; `projection` as for the constructor."""
        return cls(look_at(eye, target, up=up), **projection)


def look_at(eye, target, *, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Camera-to-world pose of a camera at `eye` looking at `target`.

    Parameters
    ----------
    eye, target, up : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (4, 4)

    >>> look_at((0, 0, 5), (0, 0, 0))[:3, 3].tolist()
    [0.0, 0.0, 5.0]
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    back = eye - target
    if np.linalg.norm(back) < 1e-12:
        raise RenderError(f"look_at: eye and target are the same point {eye.tolist()}")
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:
        raise RenderError(f"look_at: up {up.tolist()} is parallel to the view direction")
    right /= np.linalg.norm(right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, np.cross(back, right), back, eye
    return pose


def top_down(bounds, *, aspect: float, margin: float = 0.05, headroom: float = 10.0) -> Camera:
    """Orthographic camera looking straight down, framing `bounds`.

    The simulation plane's +y (world -Z) is screen up, +x is screen right. The camera
    sits `headroom` metres above the top of `bounds`, so people standing on a floor
    given as the bounds are still in front of it.

    Parameters
    ----------
    bounds : array_like, shape (2, 3)
        World-space axis-aligned box (min corner, max corner) to frame.
    aspect : float
        Image width / height.
    margin : float
        Extra border, as a fraction of the framed size.
    headroom : float
        Height of the camera above ``bounds``, metres (orthographic: no perspective
        change, only what lies below it is drawn).
    """
    lo, hi = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    if not (np.all(np.isfinite([lo, hi])) and np.all(hi >= lo)):
        raise RenderError(f"top_down: bounds must be finite with max >= min, got {[lo, hi]}")
    half = np.maximum((hi - lo) / 2, 1e-3) * (1 + margin)
    ymag = max(half[2], half[0] / aspect)
    centre = (lo + hi) / 2
    height = hi[1] + headroom
    pose = np.eye(4)
    # Rotate -90 degrees about X: the camera's -Z points down (-Y), its +Y points to -Z.
    pose[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    pose[:3, 3] = centre[0], height, centre[2]
    depth = height - lo[1] + 1.0
    return Camera(pose, yfov=None, xmag=ymag * aspect, ymag=ymag, znear=0.01, zfar=depth)


def overview(
    bounds, *, aspect: float, yfov: float = np.pi / 4, elevation: float = 0.9, azimuth: float = 0.6
) -> Camera:
    """Perspective camera that keeps the whole of `bounds` in view.

    Parameters
    ----------
    bounds : array_like, shape (2, 3)
        World-space box to frame.
    aspect : float
        Image width / height.
    yfov : float
        Vertical field of view, radians.
    elevation, azimuth : float
        View direction in radians: angle above the ground plane, and rotation about
        +Y from the +Z side.
    """
    lo, hi = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    centre, radius = (lo + hi) / 2, max(np.linalg.norm(hi - lo) / 2, 0.5)
    half_fov = min(yfov, 2 * np.arctan(np.tan(yfov / 2) * aspect)) / 2
    distance = radius / np.sin(half_fov)
    direction = np.array(
        [
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
            np.cos(elevation) * np.cos(azimuth),
        ]
    )
    return Camera(
        look_at(centre + distance * direction, centre),
        yfov=yfov,
        znear=max(distance - radius, 0.01) * 0.5,
        zfar=(distance + radius) * 2,
    )
