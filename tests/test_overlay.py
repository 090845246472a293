"""replay.render.overlay: each overlay on real frames (golden images, OSMesa), labels
that never cover their agent, floor marks hidden by what stands in front, options."""

import os
from dataclasses import replace

import numpy as np
import pytest
import shapely
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st
from test_renderer import need_gl

from replay.errors import OptionError
from replay.pipeline import HIDDEN, SceneRenderer, with_overrides
from replay.render.legend import action_palette, speed_colors
from replay.render.overlay import OVERLAYS, OverlayOptions, compose, font_size, label_boxes
from replay.render.snapshot import check
from replay.scene import load_scene

pytestmark = pytest.mark.gl  # the overlays are drawn on real frames (headless GL)

EXAMPLES = ROOT / "scenes" / "examples"
GOLDEN = ROOT / "tests" / "golden"
W, H = 640, 360
# The grid example's exit cells are in the log; a measurement area by hand.
AREAS = {"plane_areas_m": (("queue", ((3.0, 1.0), (5.0, 1.0), (5.0, 3.0), (3.0, 3.0))),)}
# A door of a scene's own in the continuous example's south wall.
DOOR = shapely.LineString([(4.0, 0.0), (5.0, 0.0)])


def scene_for(log: str, *, openings: tuple = (), **camera):
    scene = load_scene(EXAMPLES / log)
    scene = replace(scene, building=replace(scene.building, openings=openings))
    return with_overrides(scene, width_px=W, height_px=H, antialias=1, backend="osmesa", **camera)


@pytest.fixture(scope="module")
def overview():
    need_gl()
    with SceneRenderer(scene_for("continuous.rlog", color="action")) as r:
        yield r


@pytest.fixture(scope="module")
def plan():
    need_gl()
    with SceneRenderer(scene_for("grid.rlog", kind="top_down")) as r:
        yield r


def overlaid(r: SceneRenderer, time: float, **options) -> tuple[np.ndarray, np.ndarray]:
    """The plain frame at ``time`` and the same frame with ``options``' overlays."""
    index = r.frame_index(time)
    r.overlay = OverlayOptions()
    plain = r.frame(index)
    r.overlay = OverlayOptions(**options)
    try:
        return plain, r.frame(index)
    finally:
        r.overlay = OverlayOptions()


CASES = {  # overlay -> (renderer fixture, time, extra options)
    "time": ("overview", 6.0, {}),
    "ids": ("overview", 6.0, {"agents": (3,)}),
    "trails": ("overview", 6.0, {}),
    "positions": ("overview", 6.0, {}),
    "heading": ("overview", 6.0, {}),
    "legend": ("overview", 6.0, {}),
    "density": ("plan", 6.0, {}),
    "exits": ("plan", 6.0, AREAS),
    "grid": ("plan", 6.0, {}),
}


@pytest.mark.parametrize(
    "name",
    # The density case imports PedPy and pandas and grids the crowd: seconds.
    [pytest.param(n, marks=pytest.mark.slow) if n == "density" else n for n in OVERLAYS],
)
def test_each_overlay_matches_its_golden_image(name, request):
    """One golden image per overlay (OSMesa, 640x360); REPLAY_UPDATE_GOLDEN=1 rewrites
    them, a mismatch leaves a .diff.png beside the golden file."""
    fixture, time, extra = CASES[name]
    plain, image = overlaid(request.getfixturevalue(fixture), time, show=(name,), **extra)
    changed = np.abs(image.astype(int) - plain.astype(int)).max(axis=-1) > 30
    assert changed.mean() > 0.0005, f"{name} drew nothing"
    verdict = check(
        image,
        GOLDEN / f"overlay_{name}.png",
        update=bool(os.environ.get("REPLAY_UPDATE_GOLDEN")),
        tolerance=0.003,  # text is anti-aliased by FreeType: a little more slack
    )
    assert verdict.ok, verdict.message


def test_labels_never_cover_the_agent_they_name(overview):
    index = overview.frame_index(6.0)
    vertices, normals, _ = overview.skinned(index)
    marks = overview.marks(index, vertices)
    assert marks.ids.size >= 3 and np.isfinite(marks.boxes).all()
    # The boxes hold the bodies: every pixel the avatars change lies in some box (drawn
    # without their contact shadows, which lie on the floor around them).
    r = overview.renderer
    flat_normals = normals.swapaxes(0, 1).reshape(-1, 3)
    n_discs = r.n_vertices - flat_normals.shape[0]
    no_discs = np.broadcast_to(HIDDEN, (n_discs, 3))
    disc_normals = np.tile([0.0, 1.0, 0.0], (n_discs, 1))
    normals_all = np.concatenate([flat_normals, disc_normals])

    def drawn(bodies):
        return r.render(
            np.concatenate([bodies.swapaxes(0, 1).reshape(-1, 3), no_discs]), normals_all
        )

    with_people = drawn(vertices)
    nobody = drawn(np.broadcast_to(HIDDEN, vertices.shape))
    ys, xs = np.nonzero(np.abs(with_people.astype(int) - nobody.astype(int)).max(axis=-1) > 10)
    b = marks.boxes
    inside = (
        (xs[:, None] >= b[:, 0] - 1)
        & (xs[:, None] <= b[:, 2] + 1)
        & (ys[:, None] >= b[:, 1] - 1)
        & (ys[:, None] <= b[:, 3] + 1)
    )
    assert xs.size > 100 and inside.any(axis=1).mean() > 0.995
    # And the labels, as drawn, lie outside their agent's box.
    sizes = np.full((marks.ids.size, 2), (24.0, 18.0))
    where = label_boxes(marks.boxes, sizes, W, H)
    assert np.isfinite(where).all()
    assert not _overlap(where, marks.boxes).any()


def _overlap(a, b) -> np.ndarray:
    return (a[:, 0] < b[:, 2]) & (b[:, 0] < a[:, 2]) & (a[:, 1] < b[:, 3]) & (b[:, 1] < a[:, 3])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-50, W + 50), st.floats(-50, H + 50), st.floats(1, 300), st.floats(1, 300)
        ),
        min_size=1,
        max_size=20,
    ),
    st.floats(5, 80),
    st.floats(5, 40),
)
def test_label_boxes_stay_in_the_image_and_off_their_agent(boxes, w, h):
    boxes = np.array([(x, y, x + bw, y + bh) for x, y, bw, bh in boxes])
    where = label_boxes(boxes, np.tile([w, h], (len(boxes), 1)), W, H)
    placed = np.isfinite(where).all(axis=1)
    assert not _overlap(where[placed], boxes[placed]).any()
    assert (where[placed, :2] >= 0).all() and (where[placed, 2] <= W).all()
    assert (where[placed, 3] <= H).all()
    # Where there is room above a box (inside the image), the label goes there.
    room = (boxes[:, 1] - 2 - h >= 0) & ((boxes[:, 0] + boxes[:, 2]) / 2 >= 0)
    room &= (boxes[:, 0] + boxes[:, 2]) / 2 <= W
    if w <= W:
        assert placed[room].all()


def test_floor_marks_are_hidden_behind_what_stands_in_front(overview):
    """The grid lies on the floor: where an agent or a wall is nearer than the floor,
    the grid's pixels are not drawn (the depth test), and elsewhere they are."""
    index = overview.frame_index(6.0)
    plain, grid = overlaid(overview, 6.0, show=("grid",))
    depth = overview.renderer.depth()
    from replay.render.camera import floor_under_pixels

    _, floor_depth = floor_under_pixels(overview.renderer.camera, 0.0, width_px=W, height_px=H)
    changed = np.abs(grid.astype(int) - plain.astype(int)).max(axis=-1) > 0
    in_front = (depth > 0) & (depth < floor_depth - 0.3)  # walls, avatars, the pillar
    assert in_front.sum() > 1000
    assert not changed[in_front].any()
    assert changed[~in_front].mean() > 0.01
    assert index >= 0


def test_depth_is_the_distance_along_the_view_axis(overview, plan):
    """Renderer.depth() equals the analytic floor depth where the floor is seen, for a
    perspective and an orthographic camera."""
    from replay.render.camera import floor_under_pixels

    for r in (overview, plan):
        r.frame(r.frame_index(6.0))
        depth = r.renderer.depth()
        _, floor_depth = floor_under_pixels(r.renderer.camera, 0.0, width_px=W, height_px=H)
        error = np.abs(depth - floor_depth)
        floor = error < 0.3  # the floor, not what stands on it
        assert floor.mean() > 0.1, "the floor should fill a good part of the view"
        assert np.median(error[floor]) < 1e-3 and (error[floor] < 0.02).mean() > 0.9


def test_compose_draws_nothing_without_overlays(overview):
    index = overview.frame_index(6.0)
    image = overview.frame(index)
    marks = overview.marks(index)
    r = overview.renderer
    same = compose(image, r.depth(), r.camera, marks, OverlayOptions())
    assert np.array_equal(same, image)


def test_trails_are_the_logged_points_of_the_last_seconds(overview):
    index = overview.frame_index(6.0)
    marks = overview.marks(index)
    tracks = overview.tracks
    for i, agent_id in enumerate(marks.ids):
        run = marks.trail_xy[marks.trail_start[i] : marks.trail_start[i + 1]]
        a = int(np.flatnonzero(tracks.agent_ids == agent_id)[0])
        mine = tracks.rows.agent == a
        t = tracks.times[tracks.rows.tick[mine]]
        keep = (t >= 6.0 - 5.0) & (t <= 6.0)
        assert np.allclose(run[:-1], tracks.rows.xy[mine][keep])
        assert np.allclose(run[-1], marks.sim[i])  # and the position now


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (
            {"show": ("idz",)},
            r"^OverlayOptions\.show: expected names from time, ids.*, got 'idz'$",
        ),
        ({"agents": (3, "x")}, r"^OverlayOptions\.agents: expected agent ids"),
        ({"trail_s": 0}, r"^OverlayOptions\.trail_s: expected a number > 0, got 0$"),
        ({"trail_s": float("inf")}, r"^OverlayOptions\.trail_s: expected a number > 0, got inf$"),
        ({"density_max_per_m2": -1}, r"^OverlayOptions\.density_max_per_m2: expected a number > 0"),
        ({"grid_m": -1}, r"^OverlayOptions\.grid_m: expected metres >= 0"),
        ({"density": "gauss"}, r"^OverlayOptions\.density: expected one of classic, voronoi"),
        (
            {"plane_areas_m": (("a", "nope"),)},
            r"^OverlayOptions\.plane_areas_m: area 'a': expected a polygon",
        ),
        ({"font_px": 1.5}, r"^OverlayOptions\.font_px: expected a whole number"),
    ],
)
def test_options_are_checked(values, message):
    with pytest.raises(OptionError, match=message) as info:
        OverlayOptions(**values)
    assert info.value.record == "OverlayOptions" and info.value.key == next(iter(values))


def test_overlay_options_change_only_the_overlay(overview):
    base = replace(OverlayOptions(), show=("time",))
    assert base.trail_s == 5.0 and base.density == "classic"


@pytest.fixture(scope="module")
def opened():
    """The continuous example from above with a door of the scene's own in its south
    wall; the log records no exits, so the door its agents leave by is inferred."""
    need_gl()
    with SceneRenderer(scene_for("continuous.rlog", openings=(DOOR,), kind="top_down")) as r:
        yield r


def test_exits_are_the_openings_the_walls_are_opened_at(opened):
    """The exits overlay draws the renderer's openings (the log's or inferred, and the
    scene's): the same the walls are opened at, each where its wall has a gap."""
    r = opened
    assert r.openings.origin == ("inferred", "scene")
    index = r.frame_index(6.0)
    marks = r.marks(index)
    areas = r.openings.areas()
    assert len(marks.exits) == len(areas) == 2
    assert all(np.array_equal(a, b) for a, b in zip(marks.exits, areas, strict=True))
    first, end = r.building.metadata["parts"]["walls"]
    walls = shapely.union_all(
        [shapely.Polygon(t[:, [0, 2]] * [1, -1]) for t in r.building.triangles[first:end]]
    )
    plain, image = overlaid(r, 6.0, show=("exits",))
    changed = np.abs(image.astype(int) - plain.astype(int)).max(axis=-1) > 30
    for door, area, out in zip(r.openings.doors, areas, r.openings.outward, strict=True):
        middle = np.asarray(door.interpolate(0.5, normalized=True).coords[0])
        beyond = shapely.Point(middle + 0.05 * out)  # where the wall band would be
        assert not walls.contains(beyond), "the wall is open at the door"
        px = camera_pixels(r, shapely.Polygon(area).centroid)
        assert changed[px[1] - 2 : px[1] + 3, px[0] - 2 : px[0] + 3].any()
    # ... and closed beside it.
    assert walls.contains(shapely.Point(2.0, -0.05))


def camera_pixels(r: SceneRenderer, point) -> np.ndarray:
    """The pixel (x, y) of a plane point on the floor, as the frame's camera sees it."""
    from replay.render.camera import project

    x, y = point.coords[0]
    px, _ = project(r.renderer.camera, [x, 0.02, -y], width_px=W, height_px=H)
    return np.round(px).astype(int)


def test_agents_are_marked_while_they_are_drawn(overview):
    """An agent walking on through an opening after its last row keeps its label until
    it is gone, then has none; the log has no position for it meanwhile (no log dot,
    its trail ends at its last row). Agent 1 leaves the continuous example at 7.7 s and
    walks on, fading, until about 8.5 s."""
    r = overview
    a = r.animation.agent_index(1)
    last = r.tracks.by_agent[r.tracks.agent_starts[a + 1] - 1]
    assert r.tracks.times[r.tracks.rows.tick[last]] == pytest.approx(7.7)
    before = r.marks(r.frame_index(7.5))
    assert before.logged[before.ids == 1].all()
    on = r.marks(r.frame_index(8.0))
    (i,) = np.flatnonzero(on.ids == 1)
    assert not on.logged[i] and on.logged[on.ids != 1].all()
    assert on.plane[i, 0] > r.tracks.rows.xy[last, 0] + 0.2  # walked on, through the door
    trail = on.trail_xy[on.trail_start[i] : on.trail_start[i + 1]]
    np.testing.assert_allclose(trail[-1], r.tracks.rows.xy[last])
    assert np.isfinite(on.boxes[i]).all()
    plain, dots = overlaid(r, 8.0, show=("positions",))
    x0, y0, x1, y1 = np.round(on.boxes[i]).astype(int)
    assert (dots[y0:y1, x0:x1] == plain[y0:y1, x0:x1]).all(), "no log dot for agent 1"
    plain, image = overlaid(r, 8.0, show=("ids",))
    size = (24.0, 18.0)
    where = label_boxes(on.boxes[i : i + 1], [size], W, H)[0]
    x0, y0, x1, y1 = np.round(where).astype(int)
    assert (image[y0:y1, x0:x1] != plain[y0:y1, x0:x1]).any(), "agent 1 is labelled"
    fading = r.frame_index(8.4)  # the last half second of the walk: fading out
    alpha = r.opacity(fading)[: r._pose(fading)[0].agents.size]
    slot = np.flatnonzero(r._pose(fading)[0].agents == a)[0]
    assert 0 < alpha[slot] < 1 and 1 in r.marks(fading).ids
    gone = r.marks(r.frame_index(8.7))
    assert 1 not in gone.ids and r.opacity(r.frame_index(8.7)).max() > 0


def rgb8(colors) -> np.ndarray:
    return np.round(np.asarray(colors, dtype=np.float64) * 255).astype(int).reshape(-1, 3)


@pytest.mark.parametrize("mode", ["action", "speed"])
def test_the_legend_shows_the_colours_the_shirts_are_painted_with(overview, mode):
    """The legend overlay is replay.render.legend's key of the colour mode: each shirt
    colour of the frame is in it (a swatch of the action palette, or a shade of the
    speed bar), and the key is what the frame shows in its corner."""
    r = overview
    r.options = replace(r.options, color=mode)
    try:
        index = r.frame_index(6.0)
        marks = r.marks(index)
        key = r.color_key()
        opaque = key[..., 3] == 255
        inks = rgb8(key[..., :3][opaque] / 255.0)
        shirts = rgb8(marks.colors)
        assert len(shirts) >= 3
        gap = np.abs(shirts[:, None, :] - inks[None, :, :]).sum(axis=-1).min(axis=1)
        if mode == "action":
            palette = action_palette(r.tracks.vocabulary, r.catalog)
            assert (gap == 0).all()  # a swatch of exactly each shirt's colour
            shown = {tuple(c) for c in inks}
            assert all(tuple(c) in shown for c in rgb8(palette[:-1]))
        else:
            win, _, _, k = r._pose(index)
            drawn = np.flatnonzero(r.opacity(index)[: win.agents.size] > 0)
            np.testing.assert_allclose(marks.colors, speed_colors(win.speed[k, drawn]))
            assert gap.max() <= 6  # a shade of the bar (its pixels quantise the ramp)
        # The key is drawn as it is in the top-right corner.
        plain, image = overlaid(r, 6.0, show=("legend",))
        h, w = key.shape[:2]
        m = font_size(OverlayOptions(), H) // 2
        box = (slice(m, m + h), slice(W - m - w, W - m))
        panel = key[..., 3] == 255
        expect = key[..., :3][panel].astype(int)
        assert np.abs(image[box][panel].astype(int) - expect).max() <= 1
        assert not np.array_equal(image[box], plain[box])
    finally:
        r.options = replace(r.options, color="action")
