"""Cameras: a pose and a projection, the standard views of a scene, and the camera
policy of a render: which view each camera kind shows at a frame.

Conventions: world frame Y up, metres. A camera pose is a (4, 4) camera-to-world
matrix in the OpenGL convention (the camera looks along its -Z axis, +Y is screen up).
Headings are yaws about +Y, 0 facing world +Z.

Plain numpy over plain arrays: no pyrender or OpenGL here, and no animation object, so
cameras can be built and tested without a GL context or a log;
:mod:`replay.render.renderer` draws with them and :mod:`replay.pipeline` feeds them the
track of the agent a camera rides with.

Cameras that ride with an agent are *damped* and *keep it in sight*, each a function of
a window of frames around the one drawn (the same frame gives the same view whatever
range is rendered):

* ``follow``: the boom's yaw is the agent's heading smoothed with a Gaussian of
  ``FOLLOW_SMOOTHING_S`` (a turn on the spot swings the view round in about 2.5 s, not
  in a frame); where a wall or obstacle is between the agent and the eye
  (:mod:`replay.render.occlusion`) the boom rises (steeper elevations, up to nearly
  overhead) and pulls in to ``CLEARANCE_M`` in front of what is in the way; both are
  taken from a running maximum (minimum) over ``SIGHT_LEAD_S`` either side and smoothed
  over ``SIGHT_SMOOTHING_S``, so the camera moves before the wall arrives, never
  through it.
* ``first_person``: at the head, the gaze's yaw smoothed over ``GAZE_SMOOTHING_S`` and a
  fixed pitch (the pelvis's sway in each stride does not shake the view).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import RenderError
from replay.motion import kinematics, quat
from replay.motion.skeleton import Skeleton

if TYPE_CHECKING:
    from replay.render.occlusion import Occluders

CAMERA_KINDS = ("overview", "top_down", "fixed", "orbit", "follow", "first_person")
FOLLOW_SMOOTHING_S = 1.0  # Gaussian sigma of a follow camera's yaw
GAZE_SMOOTHING_S = 0.6  # ... and of a first-person gaze's
SIGHT_LEAD_S = 0.5  # a camera rises / pulls in this long before a wall is in the way
SIGHT_SMOOTHING_S = 0.15  # Gaussian sigma of that rise and pull
CLEARANCE_M = 0.3  # a pulled-in camera stays this far in front of what is in the way
NEAREST_M = 0.8  # ... and at least this far from the agent
BOOM_ELEVATIONS_DEG = (50.0, 65.0, 80.0)  # steeper booms tried beyond the scene's own
TARGET_HEIGHT_M = 1.0  # a follow camera looks at this height above the agent's floor
# Kinds whose view never changes during a render (computed once), and kinds that ride
# with one agent.
STATIC_KINDS = ("overview", "top_down", "fixed")
AGENT_KINDS = ("follow", "first_person")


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
    def looking_at(
        cls,
        eye: ArrayLike,
        target: ArrayLike,
        *,
        up: ArrayLike = (0.0, 1.0, 0.0),
        **projection: Any,
    ) -> Camera:
        """Camera at `eye` looking at `target`; `projection` as for the constructor."""
        return cls(look_at(eye, target, up=up), **projection)


def look_at(eye: ArrayLike, target: ArrayLike, *, up: ArrayLike = (0.0, 1.0, 0.0)) -> np.ndarray:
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


def project(
    camera: Camera, world_points_m: ArrayLike, /, *, width_px: int, height_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates and view depth of world points, as the renderer draws them.

    Parameters
    ----------
    camera : Camera
    world_points_m : array_like, shape (..., 3)
        World points, metres.
    width_px, height_px : int
        Image size in pixels.

    Returns
    -------
    pixels : ndarray, shape (..., 2)
        x to the right and y down from the image's top-left corner, in pixels (the centre
        of pixel (i, j) is at (j + 0.5, i + 0.5)); not finite for a point in the camera's
        plane.
    depth : ndarray, shape (...,)
        Metres along the view axis; <= 0 behind the camera.

    >>> cam = Camera.looking_at((0, 0, 5), (0, 0, 0), yfov=np.pi / 2)
    >>> project(cam, [0.0, 0.0, 0.0], width_px=100, height_px=50)[0].tolist()
    [50.0, 25.0]
    """
    p = np.asarray(world_points_m, dtype=np.float64)
    local = (p - camera.pose[:3, 3]) @ camera.pose[:3, :3]  # the camera's frame
    depth = -local[..., 2]
    if camera.orthographic:
        nx, ny = local[..., 0] / camera.xmag, local[..., 1] / camera.ymag
    else:
        assert camera.yfov is not None  # every perspective camera has one
        t = np.tan(camera.yfov / 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            nx = local[..., 0] / (depth * t * (width_px / height_px))
            ny = local[..., 1] / (depth * t)
    pixels = np.stack([(nx + 1.0) * 0.5 * width_px, (1.0 - ny) * 0.5 * height_px], axis=-1)
    return pixels, depth


def floor_under_pixels(
    camera: Camera, floor_height_m: float, /, *, width_px: int, height_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel's view ray meets the horizontal plane ``y = floor_height_m``.

    Returns
    -------
    plane : ndarray, shape (height_px, width_px, 2)
        Simulation-plane (x, y) metres of the point seen (world (x, h, -y)).
    depth : ndarray, shape (height_px, width_px)
        Its distance along the view axis, metres; ``inf`` where the ray misses the plane
        (parallel to it, or the plane lies behind the camera).
    """
    jj, ii = np.meshgrid(np.arange(width_px) + 0.5, np.arange(height_px) + 0.5)
    nx, ny = 2.0 * jj / width_px - 1.0, 1.0 - 2.0 * ii / height_px
    rot, eye = camera.pose[:3, :3], camera.pose[:3, 3]
    if camera.orthographic:
        origin = eye + np.stack([nx * camera.xmag, ny * camera.ymag, 0 * nx], axis=-1) @ rot.T
        direction = np.broadcast_to(-rot[:, 2], origin.shape)
    else:
        assert camera.yfov is not None  # every perspective camera has one
        t = np.tan(camera.yfov / 2)
        local = np.stack([nx * t * (width_px / height_px), ny * t, -np.ones_like(nx)], axis=-1)
        origin, direction = np.broadcast_to(eye, local.shape), local @ rot.T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (floor_height_m - origin[..., 1]) / direction[..., 1]
    hit = np.isfinite(s) & (s > 0)
    s = np.where(hit, s, np.inf)
    point = origin + np.where(hit, s, 0.0)[..., None] * direction
    return np.stack([point[..., 0], -point[..., 2]], axis=-1), s  # direction: unit depth


def top_down(
    bounds: ArrayLike, *, aspect: float, margin: float = 0.05, headroom: float = 10.0
) -> Camera:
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
    bounds: ArrayLike,
    *,
    aspect: float,
    yfov: float = np.pi / 4,
    elevation: float = 0.9,
    azimuth: float = 0.6,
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


# ------------------------------------------------------------------ camera policy
def fitted_overview(
    bounds: ArrayLike,
    /,
    *,
    aspect: float,
    yfov: float,
    elevation: float = 0.95,
    azimuth: float = 0.3,
    margin: float = 0.95,
) -> Camera:
    """:func:`overview`'s view direction, moved in until the box's corners touch the
    image border: the bounding sphere it starts from leaves a building small in frame.

    Parameters
    ----------
    bounds : array_like, shape (2, 3)
        World-space box to frame.
    aspect : float
        Image width / height.
    yfov : float
        Vertical field of view, radians.
    elevation, azimuth : float
        View direction in radians, as for :func:`overview`.
    margin : float
        Share of the half image the box may fill.
    """
    bounds = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    wide = overview(bounds, aspect=aspect, yfov=yfov, elevation=elevation, azimuth=azimuth)
    lo, hi = bounds
    centre = (lo + hi) / 2
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    direction = wide.pose[:3, 3] - centre
    far = float(np.linalg.norm(direction))
    direction /= far
    tan_y = np.tan(yfov / 2)

    def fits(distance: float) -> bool:
        pose = look_at(centre + distance * direction, centre)
        local = (corners - pose[:3, 3]) @ pose[:3, :3]  # camera frame, looking along -z
        depth = -local[:, 2]
        if np.any(depth <= 0.05):
            return False
        return bool(
            np.all(np.abs(local[:, 0] / depth) <= margin * tan_y * aspect)
            and np.all(np.abs(local[:, 1] / depth) <= margin * tan_y)
        )

    near = 0.0
    for _ in range(30):  # bisection between a distance that fits and one that does not
        mid = (near + far) / 2
        near, far = (near, mid) if fits(mid) else (mid, far)
    eye = centre + far * direction
    radius = float(np.linalg.norm(hi - lo)) / 2
    return Camera(
        look_at(eye, centre),
        yfov=yfov,
        znear=max(far - radius, 0.05) * 0.5,
        zfar=(far + radius) * 2,
    )


def orbit(bounds: ArrayLike, time_s: float, /, *, period_s: float, yfov: float) -> Camera:
    """A camera circling the centre of ``bounds`` (2, 3) once every ``period_s`` seconds,
    at ``time_s`` seconds."""
    bounds = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    centre = bounds.mean(axis=0)
    radius = max(float(np.linalg.norm(bounds[1] - bounds[0])) * 0.75, 1.0)
    angle = 2 * np.pi * time_s / period_s
    eye = centre + [radius * np.sin(angle), radius * 0.6, radius * np.cos(angle)]
    return Camera.looking_at(eye, centre, yfov=yfov)


def follow(
    world_root: ArrayLike, heading: float, /, *, distance_m: float, height_m: float, yfov: float
) -> Camera:
    """A camera ``distance_m`` behind and ``height_m`` above an agent whose root (hips) is
    at ``world_root`` (3,) and who heads ``heading`` radians, looking at its hips."""
    forward = np.array([np.sin(heading), 0.0, np.cos(heading)])
    target = np.asarray(world_root, dtype=np.float64) + [0.0, 0.3, 0.0]
    eye = target - forward * distance_m + [0.0, height_m, 0.0]
    return Camera(look_at(eye, target), yfov=yfov)


def first_person(
    world_head: ArrayLike,
    world_root_rotation: np.ndarray,
    heading: float,
    /,
    *,
    rest_forward: np.ndarray,
    yfov: float,
) -> Camera:
    """A camera at an agent's eyes looking where its body faces, a little down.

    ``world_head`` (3,): the head joint; ``world_root_rotation`` (4,): the root's world
    rotation; ``rest_forward`` (3,): the skeleton's rest forward axis
    (:func:`replay.motion.kinematics.rest_forward`); ``heading``: the agent's travel
    heading, used when the body's facing is vertical.
    """
    head = np.asarray(world_head, dtype=np.float64)
    gaze = quat.apply(world_root_rotation, rest_forward)
    gaze[1] = 0.0
    forward = np.array([np.sin(heading), 0.0, np.cos(heading)])
    gaze = gaze / max(np.linalg.norm(gaze), 1e-9) if np.linalg.norm(gaze) > 1e-6 else forward
    return Camera(
        look_at(head + gaze * 0.1, head + gaze * 5.0 - [0.0, 0.5, 0.0]), yfov=yfov, znear=0.05
    )


def head_joint(skeleton: Skeleton) -> int:
    """The joint a first-person camera sits at: ``Head``, else the highest in the rest pose."""
    names = skeleton.names
    if "Head" in names:
        return names.index("Head")
    return int(np.argmax(kinematics.rest_positions(skeleton)[: len(names), 1]))


def scene_bounds(
    building_bounds: ArrayLike | None, plane_points: ArrayLike, floor_heights: ArrayLike
) -> np.ndarray:
    """World box (2, 3) a camera frames: the building's, else where the agents go.

    ``building_bounds`` (2, 3) or None; ``plane_points`` (N, 2) simulation-plane positions
    (x, y) in metres; ``floor_heights`` (N,) their floor heights.
    """
    if building_bounds is not None:
        return np.asarray(building_bounds, dtype=np.float64)
    p = np.asarray(plane_points, dtype=np.float64).reshape(-1, 2)
    if p.size == 0:
        return np.array([[-5.0, 0.0, -5.0], [5.0, 2.0, 5.0]])
    lo, hi = p.min(axis=0), p.max(axis=0)
    floor = np.asarray(floor_heights, dtype=np.float64)
    return np.array([[lo[0], floor.min(), -hi[1]], [hi[0], floor.max() + 2.0, -lo[1]]])


@dataclass(frozen=True, eq=False)
class Subject:
    """The agent a ``follow`` or ``first_person`` camera rides with, at one frame.

    world_rotations : (J, 4) world joint rotations; world_positions : (J, 3) world joint
    positions (metres); heading : travel heading, radians; head : joint index of the
    eyes (:func:`head_joint`); rest_forward : (3,) the skeleton's rest forward axis.
    """

    world_rotations: np.ndarray
    world_positions: np.ndarray
    heading: float
    head: int
    rest_forward: np.ndarray


def view(
    kind: str,
    /,
    *,
    bounds: np.ndarray,
    aspect: float,
    yfov_deg: float,
    time_s: float = 0.0,
    world_eye_m: ArrayLike | None = None,
    world_target_m: ArrayLike | None = None,
    orbit_period_s: float = 40.0,
    distance_m: float = 5.0,
    height_m: float = 2.0,
    subject: Subject | None = None,
) -> Camera:
    """The camera of ``kind`` (one of ``CAMERA_KINDS``) at one frame.

    ``bounds`` (2, 3) is the world box to frame, ``aspect`` the image width / height;
    ``world_eye_m`` and ``world_target_m`` (3,) place a ``fixed`` camera,
    ``orbit_period_s`` is an orbit's period at ``time_s``, ``distance_m`` and ``height_m``
    put a ``follow`` camera behind and above its ``subject``, which ``follow`` and
    ``first_person`` need.
    """
    yfov = np.radians(yfov_deg)
    if kind == "overview":
        return fitted_overview(bounds, aspect=aspect, yfov=yfov)
    if kind == "top_down":
        return top_down(bounds, aspect=aspect)
    if kind == "fixed":
        if world_eye_m is None or world_target_m is None:
            raise RenderError("camera: a fixed camera needs world_eye_m and world_target_m")
        return Camera.looking_at(world_eye_m, world_target_m, yfov=yfov)
    if kind == "orbit":
        return orbit(bounds, time_s, period_s=orbit_period_s, yfov=yfov)
    if kind not in AGENT_KINDS:
        raise RenderError(f"camera: kind must be one of {', '.join(CAMERA_KINDS)}, got {kind!r}")
    if subject is None:
        raise RenderError(f"camera: a {kind} camera needs the agent it rides with")
    root = subject.world_positions[0]
    if kind == "follow":
        return follow(root, subject.heading, distance_m=distance_m, height_m=height_m, yfov=yfov)
    return first_person(
        subject.world_positions[subject.head],
        subject.world_rotations[0],
        subject.heading,
        rest_forward=subject.rest_forward,
        yfov=yfov,
    )


# ------------------------------------------------------------------ riding with an agent
def rig_margin_s() -> float:
    """Seconds of track either side of a frame its follow / first-person view depends
    on (every kernel and running extreme of the rig)."""
    # The yaw's kernel, then the rise's and the pull's running extremes and kernels.
    return 4.0 * max(FOLLOW_SMOOTHING_S, GAZE_SMOOTHING_S) + 2.0 * (
        SIGHT_LEAD_S + 4.0 * SIGHT_SMOOTHING_S
    )


def smooth_angles(angles: ArrayLike, sigma_frames: float) -> np.ndarray:
    """Angles (n,) radians smoothed with a Gaussian of ``sigma_frames`` (unwrapped first:
    a turn through 180 degrees stays a turn, never a swing back)."""
    from scipy.ndimage import gaussian_filter1d  # here: scipy costs the CLI's start-up

    a = np.unwrap(np.asarray(angles, dtype=np.float64))
    if sigma_frames <= 0 or a.size < 2:
        return a
    return gaussian_filter1d(a, sigma_frames, mode="nearest")


def _lead_and_smooth(values: np.ndarray, *, fps: float, highest: bool) -> np.ndarray:
    """A running maximum (``highest``) or minimum over ``SIGHT_LEAD_S`` either side,
    smoothed: the value reached before it is needed and kept until after."""
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d, minimum_filter1d

    size = 2 * round(SIGHT_LEAD_S * fps) + 1
    run = (maximum_filter1d if highest else minimum_filter1d)(values, size, mode="nearest")
    return gaussian_filter1d(run, SIGHT_SMOOTHING_S * fps, mode="nearest")


def follow_eyes(
    targets: ArrayLike,
    headings: ArrayLike,
    /,
    *,
    distance_m: float,
    height_m: float,
    fps: float,
    occluders: Occluders | None = None,
) -> np.ndarray:
    """Eye positions (n, 3) of a follow camera looking at ``targets`` (n, 3), the agent
    heading ``headings`` (n,) radians, over consecutive frames at ``fps``: behind it by
    ``distance_m`` and above by ``height_m``, damped and kept in sight (module docstring)
    against ``occluders`` (:class:`replay.render.occlusion.Occluders`)."""
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
    yaw = smooth_angles(headings, FOLLOW_SMOOTHING_S * fps)
    back = -np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=-1)
    length = float(np.hypot(distance_m, height_m))
    lowest = float(np.arctan2(height_m, distance_m))
    steps = np.array(
        [lowest] + [np.radians(e) for e in BOOM_ELEVATIONS_DEG if np.radians(e) > lowest]
    )

    def booms(elevation):
        e = np.asarray(elevation)[..., None]
        return back * np.cos(e) + np.array([0.0, 1.0, 0.0]) * np.sin(e)

    if occluders is None or len(occluders) == 0:
        return targets + booms(np.full(len(yaw), lowest)) * length
    # The lowest boom clear for most of its length at each frame (else the clearest).
    clear = np.stack(
        [occluders.clear(targets, targets + booms(np.full(len(yaw), e)) * length) for e in steps],
        axis=-1,
    )
    good = clear >= 0.75
    pick = np.where(good.any(axis=-1), np.argmax(good, axis=-1), np.argmax(clear, axis=-1))
    elevation = _lead_and_smooth(steps[pick], fps=fps, highest=True)
    boom = booms(elevation)
    room = occluders.clear(targets, targets + boom * length) * length - CLEARANCE_M
    reach = _lead_and_smooth(np.clip(room, NEAREST_M, length), fps=fps, highest=False)
    return targets + boom * reach[:, None]


def gaze_directions(headings: ArrayLike, /, *, fps: float) -> np.ndarray:
    """Unit gaze directions (n, 3) of a first-person camera over consecutive frames: the
    heading's yaw smoothed over ``GAZE_SMOOTHING_S``, looking 0.1 rad down."""
    yaw = smooth_angles(headings, GAZE_SMOOTHING_S * fps)
    pitch = -0.1
    return np.stack(
        [
            np.sin(yaw) * np.cos(pitch),
            np.full(yaw.shape, np.sin(pitch)),
            np.cos(yaw) * np.cos(pitch),
        ],
        axis=-1,
    )


def yaw_of(camera: Camera) -> float:
    """The yaw (radians, 0 looking along +Z) of where a camera looks."""
    look = -camera.pose[:3, 2]
    return float(np.arctan2(look[0], look[2]))
