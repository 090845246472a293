"""replay.render.renderer: real headless drawing (OSMesa by default) of a box and capsules."""

import os

import numpy as np
import pytest
import trimesh
from conftest import require_marker
from test_camera import project

from replay.errors import RenderError
from replay.render import glcompat
from replay.render.camera import Camera, top_down
from replay.render.normals import vertex_normals
from replay.render.renderer import Lighting, Renderer, downsample

pytestmark = pytest.mark.gl  # the renderer's tests draw with a headless GL context

W, H = 160, 90
RED, BLUE = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def need(ok: bool, why: str) -> None:
    """Skip outside CI, fail inside it: a missing GL library must not pass silently."""
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)


def need_gl() -> None:
    require_marker("gl", "a GL context")
    problem = glcompat._library_problem(os.environ.get("PYOPENGL_PLATFORM") or "osmesa")
    need(not problem, problem)


def floor_mesh() -> trimesh.Trimesh:
    floor = trimesh.creation.box((10, 0.1, 10))
    floor.apply_translation((0, -0.05, 0))
    floor.visual.face_colors = (150, 150, 150, 255)
    return floor


def capsule() -> trimesh.Trimesh:
    """A standing capsule (trimesh builds them along Z), feet at y = 0."""
    cap = trimesh.creation.capsule(height=1.2, radius=0.3, count=[12, 12])
    cap.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
    cap.apply_translation((0, 0.9, 0))
    return cap


CAP = capsule()
NV = len(CAP.vertices)
FACES = np.concatenate([CAP.faces, CAP.faces + NV])
COLORS = np.repeat([RED, BLUE], NV, axis=0)


def placed(*positions) -> np.ndarray:
    """(2 * NV, 3) vertices of the two capsules standing at the given (x, z)."""
    return np.concatenate([CAP.vertices + (x, 0, z) for x, z in positions])


@pytest.fixture(scope="module")
def top():
    return top_down(floor_mesh().bounds, aspect=W / H)


@pytest.fixture(scope="module")
def renderer(top):
    need_gl()
    with Renderer(floor_mesh(), FACES, COLORS, width=W, height=H, antialias=1, camera=top) as r:
        yield r


def pixel(img, camera, xz):
    col, row = project(camera, [(xz[0], 1.0, xz[1])])[0]
    return img[int(row), int(col)].astype(int)


def test_capsules_appear_where_they_stand(renderer, top):
    img = renderer.render(placed((-2, 0), (3, 2)))
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    r, g, b = pixel(img, top, (-2, 0))
    assert r > 120 and g < 40 and b < 40, (r, g, b)
    r, g, b = pixel(img, top, (3, 2))
    assert b > 120 and r < 40 and g < 40, (r, g, b)
    floor = pixel(img, top, (-4, -4))
    assert np.ptp(floor) < 8 and 40 < floor[0] < 250, floor
    assert (img[H // 2, 2] == 255).all(), "left of the floor should be the white background"


def red_centroid(img) -> np.ndarray:
    mask = (img[..., 0] > 100) & (img[..., 1] < 60) & (img[..., 2] < 60)
    rows, cols = np.nonzero(mask)
    assert len(rows) > 5, "no red capsule pixels found"
    return np.array([cols.mean(), rows.mean()])


def test_moving_the_mesh_moves_its_pixels(renderer, top):
    before = red_centroid(renderer.render(placed((-2, 0), (3, 2))))
    after = red_centroid(renderer.render(placed((1, -2), (3, 2))))
    expected = project(top, [(1, 1, -2)])[0] - project(top, [(-2, 1, 0)])[0]
    np.testing.assert_allclose(after - before, expected, atol=1.0)


def test_no_gl_objects_are_recreated_per_frame(renderer):
    renderer.render(placed((0, 0), (1, 1)))
    first = renderer.gl_objects()
    assert first["avatar_vao"] is not None and len(first["avatar_buffers"]) >= 1
    for step in range(5):
        renderer.render(placed((step * 0.3, 0), (1, 1)))
        assert renderer.gl_objects() == first


def test_set_colors_recolours_next_frame(renderer, top):
    renderer.set_colors(np.repeat([(0.0, 1.0, 0.0), BLUE], NV, axis=0))
    try:
        r, g, b = pixel(renderer.render(placed((-2, 0), (3, 2))), top, (-2, 0))
    finally:
        renderer.set_colors(COLORS)
    assert g > 120 and r < 40 and b < 40, (r, g, b)


def test_set_colors_before_the_first_frame(top):
    need_gl()
    with Renderer(floor_mesh(), FACES, COLORS, width=W, height=H, antialias=1, camera=top) as gl:
        gl.set_colors((0.0, 1.0, 0.0))  # one colour for every vertex
        r, g, b = pixel(gl.render(placed((-2, 0), (3, 2))), top, (3, 2))
    assert g > 120 and r < 40 and b < 40, (r, g, b)


def test_given_normals_equal_computed_ones(renderer):
    verts = placed((-1, 1), (2, -1))
    computed = renderer.render(verts)
    given_ = renderer.render(verts, vertex_normals(verts, FACES))
    assert np.abs(computed.astype(int) - given_).max() <= 1


def test_no_vertices_redraws_the_last_frame(renderer, top):
    last = renderer.render(placed((-2, 0), (3, 2)))
    np.testing.assert_array_equal(renderer.render(), last)
    wide = top_down(floor_mesh().bounds, aspect=W / H, margin=0.3)
    try:
        wider = renderer.render(camera=wide)
    finally:
        renderer.camera = top
    # Same avatars seen by another camera: the red one lands where `wide` projects it.
    shift = project(wide, [(-2, 1, 0)])[0] - project(top, [(-2, 1, 0)])[0]
    np.testing.assert_allclose(red_centroid(wider) - red_centroid(last), shift, atol=1.0)
    assert np.abs(shift).max() > 3


def test_first_frame_needs_vertices():
    need_gl()
    with (
        Renderer(None, FACES, COLORS, width=32, height=18, antialias=1) as r,
        pytest.raises(
            RenderError, match=r"expected \(\d+, 3\) avatar vertices for the first frame"
        ),
    ):
        r.render()


def test_building_only_and_background():
    need_gl()
    with Renderer(
        floor_mesh(),
        width=W,
        height=H,
        antialias=1,
        background=(0, 0, 0),
        camera=Camera.looking_at((0, 1, 30), (0, 30, 0)),
    ) as r:
        assert r.n_vertices == 0
        img = r.render()
    assert (img == 0).all(), "camera looks at the empty sky: only background"


def test_antialiasing_smooths_edges(top):
    need_gl()
    verts = placed((-2, 0), (3, 2))
    images = {}
    for aa in (1, 3):
        with Renderer(
            floor_mesh(), FACES, COLORS, width=W, height=H, antialias=aa, camera=top
        ) as r:
            images[aa] = r.render(verts).astype(int)
    assert images[3].shape == (H, W, 3)
    assert np.abs(images[3] - images[1]).mean() < 4, "same picture overall"
    # Along the capsule outlines supersampling creates in-between shades.
    assert len(np.unique(images[3].reshape(-1, 3), axis=0)) > len(
        np.unique(images[1].reshape(-1, 3), axis=0)
    )


def test_shadows_darken_the_floor_beside_an_avatar(top):
    need_gl()
    sun = Lighting(direction=(1.0, -1.0, 0.0))  # light travels +x: shadow falls at +x
    verts = placed((0, 0), (-4, 4))
    found = {}
    for shadows in (False, True):
        with Renderer(
            floor_mesh(),
            FACES,
            COLORS,
            width=W,
            height=H,
            antialias=1,
            camera=top,
            shadows=shadows,
            lighting=sun,
        ) as r:
            found[shadows] = pixel(r.render(verts), top, (0.9, 0))
    assert found[True].sum() < found[False].sum() - 45, found


def test_perspective_camera_centres_its_target():
    need_gl()
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    ball.apply_translation((2, 1, -3))
    cam = Camera.looking_at((6, 4, 5), (2, 1, -3), yfov=0.8)
    with Renderer(ball, width=W, height=H, antialias=1, background=(0, 0, 0), camera=cam) as r:
        img = r.render()
    rows, cols = np.nonzero(img.sum(axis=2) > 30)
    assert abs(cols.mean() - W / 2) < 1.5 and abs(rows.mean() - H / 2) < 1.5


@pytest.mark.parametrize("factor", [1, 2, 3])
def test_downsample_is_the_rounded_block_mean(factor):
    image = np.random.default_rng(factor).integers(
        0, 256, (6 * factor, 8 * factor, 3), dtype=np.uint8
    )
    blocks = image.reshape(6, factor, 8, factor, 3).astype(int).sum(axis=(1, 3))
    expected = (blocks + factor**2 // 2) // factor**2
    got = downsample(image, factor)
    assert got.shape == (6, 8, 3) and got.dtype == np.uint8
    assert np.abs(got.astype(int) - expected).max() <= 1


def test_bad_frame_input_is_named(renderer):
    shape = rf"\({2 * NV}, 3\)"
    with pytest.raises(RenderError, match=rf"expected {shape} avatar vertices, got \(5, 3\)"):
        renderer.render(np.zeros((5, 3)))
    verts = placed((0, 0), (1, 1))
    verts[7, 1] = np.nan
    with pytest.raises(RenderError, match=r"avatar vertices are not finite \(first at vertex 7\)"):
        renderer.render(verts)
    with pytest.raises(RenderError, match=r"avatar normals, got \(3,\)"):
        renderer.render(placed((0, 0), (1, 1)), np.zeros(3))
    with pytest.raises(RenderError, match=r"colours must lie in 0..1"):
        renderer.set_colors(COLORS * 255)
    with pytest.raises(RenderError, match=r"expected a replay.render.renderer.Camera, got ndarray"):
        renderer.camera = np.eye(4)


def test_bad_set_up_is_named():
    need_gl()
    with pytest.raises(RenderError, match=r"face indices must lie in 0..3 .* found 0..9"):
        Renderer(None, [[0, 1, 9]], np.ones((4, 3)))
    with pytest.raises(RenderError, match=r"faces given without per-vertex colours"):
        Renderer(None, FACES)
    with pytest.raises(RenderError, match=r"expected \(F, 3\) integer faces"):
        Renderer(None, np.zeros((2, 3)), np.ones((4, 3)))
    with pytest.raises(RenderError, match=r"expected a non-empty trimesh.Trimesh, got str"):
        Renderer("house.obj")
    with pytest.raises(RenderError, match=r"background: expected \(1, 3\) or \(1, 4\) colours"):
        Renderer(None, background=(1, 1))
    with pytest.raises(RenderError, match=r"must be >= 1, got 0x90"):
        Renderer(None, width=0, height=90)


def test_close_is_idempotent_and_final():
    need_gl()
    r = Renderer(floor_mesh(), width=32, height=18, antialias=1)
    r.render()
    r.close()
    r.close()
    with pytest.raises(RenderError, match=r"render\(\) after close\(\)"):
        r.render()


EGL_SCRIPT = """
import json, sys
import numpy as np
sys.path.insert(0, "tests")
from test_renderer import COLORS, FACES, H, W, floor_mesh, placed
from replay.render.renderer import Renderer, top_down
top = top_down(floor_mesh().bounds, aspect=W / H)
with Renderer(floor_mesh(), FACES, COLORS, width=W, height=H, antialias=1, camera=top,
              backend="egl") as r:
    print(r.backend)
    r.render(placed((0, 0), (1, 1)))
    np.save(sys.argv[1], r.render(placed((-2, 0), (3, 2))))
"""


@pytest.mark.slow
def test_egl_backend_draws_the_same_scene(renderer, tmp_path):
    import subprocess
    import sys

    need(not glcompat._library_problem("egl"), "EGL missing: " + glcompat.install_hint("egl"))
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    done = subprocess.run(
        [sys.executable, "-c", EGL_SCRIPT, str(tmp_path / "egl.npy")],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["egl"]
    egl = np.load(tmp_path / "egl.npy").astype(int)
    here = renderer.render(placed((-2, 0), (3, 2))).astype(int)
    # Same picture; only edges differ (pyrender adds 4x MSAA on EGL's framebuffer).
    assert np.abs(egl - here).mean() < 3
    np.testing.assert_allclose(red_centroid(egl), red_centroid(here.astype(np.uint8)), atol=0.5)
