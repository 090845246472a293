"""replay.render.camera: camera records, the standard views and the camera policy (no GL)."""

import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from replay.errors import RenderError
from replay.motion.skeleton import Skeleton
from replay.render.camera import (
    FOLLOW_SMOOTHING_S,
    Camera,
    Subject,
    first_person,
    fitted_overview,
    floor_under_pixels,
    follow,
    follow_eyes,
    gaze_directions,
    head_joint,
    look_at,
    orbit,
    overview,
    scene_bounds,
    smooth_angles,
    top_down,
    view,
    yaw_of,
)
from replay.render.camera import project as camera_project
from replay.render.occlusion import Occluders

W, H = 160, 90
BOX = np.array([[-4.0, 0.0, -3.0], [6.0, 3.0, 5.0]])


def project(camera: Camera, points, width=W, height=H) -> np.ndarray:
    """(N, 2) pixel (column, row) of world points, for either projection."""
    p = (np.linalg.inv(camera.pose) @ np.c_[points, np.ones(len(points))].T).T[:, :3]
    if camera.orthographic:
        ndc = p[:, :2] / (camera.xmag, camera.ymag)
    else:
        t = np.tan(camera.yfov / 2)
        ndc = p[:, :2] / (-p[:, 2:3] * t) / (width / height, 1)
    return np.c_[(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height]


def in_view(camera: Camera, points, width=W, height=H) -> bool:
    px = project(camera, points, width, height)
    return bool((px >= -1e-6).all() and (px <= (width + 1e-6, height + 1e-6)).all())


def depth(camera: Camera, points) -> np.ndarray:
    return -(np.linalg.inv(camera.pose) @ np.c_[points, np.ones(len(points))].T)[2]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=6, max_size=6))
def test_look_at_is_a_rigid_pose_facing_the_target(xs):
    eye, target = np.array(xs[:3]), np.array(xs[3:])
    back = eye - target
    assume(np.linalg.norm(back) > 1e-3)
    assume(np.linalg.norm(np.cross((0, 1, 0), back / np.linalg.norm(back))) > 1e-3)
    pose = look_at(eye, target)
    rot = pose[:3, :3]
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(pose[:3, 3], eye)
    np.testing.assert_allclose(-rot[:, 2], -back / np.linalg.norm(back), atol=1e-9)
    assert rot[1, 1] >= -1e-9, "screen up must not point downwards"


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0.3, 4.0),
    st.lists(st.floats(-20, 20), min_size=3, max_size=3),
    st.lists(st.floats(0.1, 30), min_size=3, max_size=3),
)
def test_top_down_and_overview_frame_all_corners(aspect, lo, size):
    bounds = np.array([lo, np.add(lo, size)])
    corners = trimesh.bounds.corners(bounds)
    width, height = 100 * aspect, 100
    for camera in (top_down(bounds, aspect=aspect), overview(bounds, aspect=aspect)):
        px = project(camera, corners, width, height)
        assert (px >= -1e-6).all() and (px <= (width + 1e-6, height + 1e-6)).all()
        depth = -(np.linalg.inv(camera.pose) @ np.c_[corners, np.ones(8)].T)[2]
        assert (depth > camera.znear).all() and (depth < camera.zfar).all()


def test_fitted_overview_frames_every_corner_closer_than_the_sphere_fit():
    corners = trimesh.bounds.corners(BOX)
    wide = overview(BOX, aspect=W / H, yfov=0.8, elevation=0.95, azimuth=0.3)
    fitted = fitted_overview(BOX, aspect=W / H, yfov=0.8)
    assert in_view(fitted, corners)
    assert (depth(fitted, corners) > fitted.znear).all()
    assert (depth(fitted, corners) < fitted.zfar).all()
    centre = BOX.mean(axis=0)
    assert np.linalg.norm(fitted.pose[:3, 3] - centre) < np.linalg.norm(wide.pose[:3, 3] - centre)
    # the corners touch the border: a tighter margin no longer fits them all
    px = project(fitted, corners)
    assert max(px[:, 0].max() / W, px[:, 1].max() / H) > 0.95


def test_orbit_turns_once_a_period_at_a_fixed_distance():
    a = orbit(BOX, 0.0, period_s=40.0, yfov=0.8)
    quarter = orbit(BOX, 10.0, period_s=40.0, yfov=0.8)
    again = orbit(BOX, 40.0, period_s=40.0, yfov=0.8)
    np.testing.assert_allclose(a.pose, again.pose, atol=1e-9)
    centre = BOX.mean(axis=0)
    ra, rq = (np.linalg.norm(c.pose[:3, 3] - centre) for c in (a, quarter))
    assert ra == pytest.approx(rq)
    assert not np.allclose(a.pose, quarter.pose)
    assert in_view(a, [centre])


def test_follow_sits_behind_and_above_looking_at_the_hips():
    root = np.array([2.0, 1.0, -3.0])
    cam = follow(root, np.pi / 2, distance_m=5.0, height_m=2.0, yfov=0.8)  # heading +X
    np.testing.assert_allclose(cam.pose[:3, 3], root + [-5.0, 2.3, 0.0])
    forward = -cam.pose[:3, 2]
    to_hips = (root + [0.0, 0.3, 0.0]) - cam.pose[:3, 3]
    np.testing.assert_allclose(forward, to_hips / np.linalg.norm(to_hips), atol=1e-12)


def test_first_person_looks_where_the_body_faces():
    head = np.array([0.0, 1.6, 0.0])
    turn = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])  # 90 deg about +Y
    cam = first_person(head, turn, 0.0, rest_forward=[0.0, 0.0, 1.0], yfov=0.8)
    np.testing.assert_allclose(cam.pose[:3, 3], head + [0.1, 0.0, 0.0], atol=1e-12)
    forward = -cam.pose[:3, 2]
    assert forward[0] > 0.99 and forward[1] < 0  # along +X, a little down
    # facing straight up says nothing: the travel heading decides
    up = np.array([np.cos(-np.pi / 4), np.sin(-np.pi / 4), 0.0, 0.0])  # +Z tipped to +Y
    cam = first_person(head, up, np.pi, rest_forward=[0.0, 0.0, 1.0], yfov=0.8)
    assert -cam.pose[2, 2] < -0.99


def test_head_joint_by_name_else_the_highest():
    offsets = [[0, 0, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]]
    channels = [("Xrotation", "Yrotation", "Zrotation")] * 4
    named = Skeleton(("Hips", "Spine", "Head", "Arm"), [-1, 0, 1, 1], offsets, channels)
    assert head_joint(named) == 2
    bare = Skeleton(("a", "b", "c", "d"), [-1, 0, 1, 1], offsets, channels)
    assert head_joint(bare) == 2


def test_scene_bounds_of_a_building_or_of_the_agents():
    np.testing.assert_array_equal(scene_bounds(BOX, np.zeros((0, 2)), np.zeros(0)), BOX)
    box = scene_bounds(None, [[1.0, 2.0], [3.0, -1.0]], [0.0, 3.0])
    np.testing.assert_array_equal(box, [[1.0, 0.0, -2.0], [3.0, 5.0, 1.0]])
    np.testing.assert_array_equal(
        scene_bounds(None, np.zeros((0, 2)), np.zeros(0)), [[-5, 0, -5], [5, 2, 5]]
    )


def test_view_dispatches_on_the_kind():
    subject = Subject(
        np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)),
        np.array([[1.0, 1.0, 1.0], [1.0, 1.5, 1.0], [1.0, 1.7, 1.0]]),
        0.0,
        2,
        np.array([0.0, 0.0, 1.0]),
    )
    common = dict(bounds=BOX, aspect=W / H, yfov_deg=45.0, time_s=3.0)
    assert view("top_down", **common).orthographic
    assert in_view(view("overview", **common), trimesh.bounds.corners(BOX))
    fixed = view("fixed", world_eye_m=(0, 5, 10), world_target_m=(0, 0, 0), **common)
    np.testing.assert_allclose(fixed.pose[:3, 3], [0, 5, 10])
    np.testing.assert_allclose(
        view("orbit", orbit_period_s=20.0, **common).pose,
        orbit(BOX, 3.0, period_s=20.0, yfov=np.radians(45.0)).pose,
    )
    follow_cam = view("follow", subject=subject, distance_m=4.0, height_m=1.0, **common)
    np.testing.assert_allclose(follow_cam.pose[:3, 3], [1.0, 2.3, -3.0])
    eyes = view("first_person", subject=subject, **common)
    np.testing.assert_allclose(eyes.pose[:3, 3], [1.0, 1.7, 1.1])
    with pytest.raises(RenderError, match=r"camera: a follow camera needs the agent it rides"):
        view("follow", **common)
    with pytest.raises(RenderError, match=r"camera: kind must be one of overview, .*got 'drone'"):
        view("drone", **common)


def test_bad_cameras_are_named():
    with pytest.raises(RenderError, match=r"expected a finite \(4, 4\) matrix, got \(3, 3\)"):
        Camera(np.eye(3))
    with pytest.raises(RenderError, match=r"yfov must be in \(0, pi\), got 4.0"):
        Camera(np.eye(4), yfov=4.0)
    with pytest.raises(RenderError, match=r"needs xmag, ymag and a finite zfar"):
        Camera(np.eye(4), xmag=2.0)
    with pytest.raises(RenderError, match=r"up \[0.0, 1.0, 0.0\] is parallel"):
        look_at((0, 5, 0), (0, 0, 0))
    with pytest.raises(RenderError, match=r"eye and target are the same point"):
        look_at((1, 2, 3), (1, 2, 3))


# ------------------------------------------------------------------ riding cameras
FPS = 30.0


def turning_on_the_spot(n=180):
    """A heading that reverses in 0.1 s, twice (a spin in a queue)."""
    h = np.zeros(n)
    h[60:] = np.pi
    h[120:] = 0.2
    return h


def test_smoothed_angles_turn_at_a_bounded_rate_and_unwrap():
    h = turning_on_the_spot()
    yaw = smooth_angles(h, FOLLOW_SMOOTHING_S * FPS)
    rate = np.degrees(np.abs(np.diff(yaw))) * FPS
    assert rate.max() <= 90.0  # a reversal spread over about 2.5 s
    wrapped = np.array([3.1, -3.1, 3.1, -3.1])  # tiny turns across +-pi, not swings
    assert np.ptp(smooth_angles(wrapped, 1.0)) < 0.2


def test_follow_eyes_without_walls_sit_behind_and_above():
    n = 40
    targets = np.zeros((n, 3))
    eyes = follow_eyes(targets, np.zeros(n), distance_m=5.0, height_m=2.0, fps=FPS)
    np.testing.assert_allclose(eyes, np.tile([0.0, 2.0, -5.0], (n, 1)), atol=1e-9)


def test_follow_eyes_rise_or_pull_in_so_a_wall_never_hides_the_agent():
    # The agent walks along +Z past a wall 1 m behind it to its right, then turns
    # left round the wall's end: a boom 5 m behind would pass through the wall.
    wall = trimesh.creation.box(extents=(0.2, 2.5, 6.0))
    wall.apply_translation([-1.0, 1.25, 1.0])
    occ = Occluders(wall.triangles)
    n = 150
    t = np.arange(n) / FPS
    z = np.minimum(t, 2.5) * 1.3
    x = np.where(t > 2.5, (t - 2.5) * 1.3, 0.0)
    targets = np.stack([x, np.full(n, 1.0), z - 3.0], axis=-1)
    heading = np.where(t > 2.5, np.pi / 2, 0.0)
    eyes = follow_eyes(targets, heading, distance_m=5.0, height_m=2.0, fps=FPS, occluders=occ)
    assert np.all(occ.clear(eyes, targets) == 1.0)
    naive = targets - np.stack([np.sin(heading), np.zeros(n), np.cos(heading)], -1) * 5.0
    naive[:, 1] += 2.0
    assert np.any(occ.clear(naive, targets) < 1.0), "the test needs a wall in the way"
    step = np.linalg.norm(np.diff(eyes, axis=0), axis=-1) * FPS
    assert step.max() < 12.0  # m/s: the camera glides, it does not jump


def test_gaze_is_level_ish_unit_and_damped():
    gaze = gaze_directions(turning_on_the_spot(), fps=FPS)
    np.testing.assert_allclose(np.linalg.norm(gaze, axis=-1), 1.0)
    yaw = np.unwrap(np.arctan2(gaze[:, 0], gaze[:, 2]))
    assert np.degrees(np.abs(np.diff(yaw))).max() * FPS <= 180.0
    assert np.all(gaze[:, 1] < 0)  # a little down, never up
    cam = Camera.looking_at((0, 0, 0), (1, 0, 1))
    assert yaw_of(cam) == pytest.approx(np.pi / 4)


# ------------------------------------------------------------------ projection
_cameras = st.builds(
    lambda eye, target, ortho: (np.array(eye), np.array(target), ortho),
    st.tuples(*[st.floats(-20, 20)] * 3),
    st.tuples(*[st.floats(-20, 20)] * 3),
    st.booleans(),
)


def _camera(eye, target, ortho) -> Camera:
    if ortho:
        return Camera.looking_at(eye, target, yfov=None, xmag=8.0, ymag=4.5, zfar=100.0)
    return Camera.looking_at(eye, target, yfov=np.radians(50))


@settings(max_examples=80, deadline=None)
@given(_cameras, st.lists(st.tuples(*[st.floats(-20, 20)] * 3), min_size=1, max_size=8))
def test_project_agrees_with_the_inverse_pose(cam, points):
    eye, target, ortho = cam
    assume(
        np.linalg.norm(eye - target) > 0.1
        and np.linalg.norm(np.cross(eye - target, [0, 1, 0])) > 0.1
    )
    camera = _camera(eye, target, ortho)
    points = np.array(points)
    px, d = camera_project(camera, points, width_px=W, height_px=H)
    assert np.allclose(d, depth(camera, points))
    front = d > 0.1
    assert np.allclose(
        px[front], project(camera, points[front]), atol=1e-6 * (1 + np.abs(px[front]))
    )


@settings(max_examples=60, deadline=None)
@given(_cameras, st.floats(-2, 2))
def test_floor_under_pixels_inverts_project(cam, floor):
    eye, target, ortho = cam
    assume(np.linalg.norm(np.cross(eye - target, [0, 1, 0])) > 0.1 and abs(eye[1] - floor) > 0.5)
    camera = _camera(eye, target, ortho)
    plane, d = floor_under_pixels(camera, floor, width_px=W, height_px=H)
    hit = np.isfinite(d)
    assume(hit.any())
    ii, jj = np.nonzero(hit)
    world = np.stack([plane[hit][:, 0], np.full(ii.size, floor), -plane[hit][:, 1]], axis=-1)
    px, depth_back = camera_project(camera, world, width_px=W, height_px=H)
    assert np.allclose(
        px, np.stack([jj + 0.5, ii + 0.5], axis=-1), atol=1e-6 * max(1, d[hit].max())
    )
    assert np.allclose(depth_back, d[hit], rtol=1e-9, atol=1e-9)
