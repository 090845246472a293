"""Overlays over a rendered frame: what a person debugging a run needs to see on it.

Names (``OVERLAYS``): ``time`` stamp; agent ``ids`` (an ``agents`` list is highlighted);
``trails`` of the last seconds of each agent's logged path; the log's ``positions`` (a
dot where the log puts the agent, joined to the avatar's root); ``heading`` arrows; the
colour ``legend`` (and colour bars); a ``density`` heat map on the floor
(:mod:`replay.render.density`, PedPy); ``exits`` and measurement areas; a metric
``grid`` on the floor, with a scale bar in the orthographic ``top_down`` view.

Two layers are composited on the frame, in this order:

* the **floor layer** (density, exits and areas, grid, trails) lies on the floor plane,
  and each of its pixels is kept only where the camera sees the floor there: where the
  renderer's depth image is no nearer than the floor, so an avatar or a wall in front
  hides it as it would hide paint on the floor;
* the **marks layer** (log positions, heading arrows, id labels, the time stamp, the
  scale bar) is drawn on top. An id label sits outside its agent's box on screen (above
  it, else below, else beside it, else it is left out), so it never covers the agent it
  names;
* last, the **keys** in the top-right corner: the shirts' colour key (``legend``, drawn
  by :mod:`replay.render.legend` from the palettes the shirts are painted with) and the
  density colour bar (the same module's colour bar of ``DENSITY_STOPS``).

The exits drawn are the openings the walls are opened at (:mod:`replay.simlog.exits`,
as :class:`~replay.pipeline.SceneRenderer` resolves them for its scene), as plane
polygons.

Plain arrays in (a :class:`~replay.render.camera.Camera`, the depth image, a
:class:`FrameMarks`); no animation object and no GL here. Text uses Pillow's built-in
scalable font (Aileron Regular through FreeType): no system font is needed.
Conventions: world frame Y up, metres; a plane point (x, y) is at world (x, h, -y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import OptionError, echo
from replay.render import legend as keys
from replay.render.camera import Camera, floor_under_pixels, project
from replay.render.density import DENSITY_METHODS

OVERLAYS = ("time", "ids", "trails", "positions", "heading", "legend", "density", "exits", "grid")
FLOOR_LIFT = 0.02  # metres above the floor that floor marks are drawn at
HEADING_LENGTH = 0.8  # metres
# Density colour scale: transparent white at 0, yellow, orange, red, dark red at the top.
DENSITY_STOPS = np.array(
    [[255, 255, 178], [254, 204, 92], [253, 141, 60], [240, 59, 32], [189, 0, 38]], float
)
EXIT_RGBA = (20, 160, 60, 110)
AREA_RGBA = (40, 90, 220, 60)
GRID_RGBA = (60, 60, 60, 120)


@dataclass(frozen=True)
class OverlayOptions:
    """``[overlay]`` in a scene (docs/scenes.md); ``show`` lists names from OVERLAYS."""

    show: tuple = ()
    agents: tuple = ()  # agent ids to highlight
    trail_s: float = 5.0  # trails show the last seconds of each path
    density: str = "classic"  # PedPy's method: "classic" or "voronoi"
    density_cell_m: float = 1.0
    density_max_per_m2: float = 4.0  # persons / m² at the top of the colour scale
    grid_m: float = 0.0  # spacing of the grid lines; 0: chosen from the view
    # Measurement areas: (name, polygon) pairs, each polygon ((x, y), ...) on the
    # simulation plane. (Exits are the scene's openings: [building] in docs/scenes.md.)
    plane_areas_m: tuple = ()
    font_px: int = 0  # text height; 0: from the image height

    def __post_init__(self) -> None:
        def fail(key: str, detail: str) -> NoReturn:
            raise OptionError("OverlayOptions", key, detail)

        unknown = [n for n in self.show if n not in OVERLAYS]
        if unknown:
            fail(
                "show",
                f"expected names from {', '.join(OVERLAYS)}, got {', '.join(map(echo, unknown))}",
            )
        if not all(_whole(a) for a in self.agents):
            fail("agents", f"expected agent ids (whole numbers), got {echo(self.agents)}")
        for key in ("trail_s", "density_cell_m", "density_max_per_m2"):
            value = getattr(self, key)
            if not (_finite(value) and value > 0):
                fail(key, f"expected a number > 0, got {echo(value)}")
        if not (_finite(self.grid_m) and self.grid_m >= 0):
            fail("grid_m", f"expected metres >= 0 (0: automatic), got {echo(self.grid_m)}")
        if self.density not in DENSITY_METHODS:
            fail(
                "density", f"expected one of {', '.join(DENSITY_METHODS)}, got {echo(self.density)}"
            )
        if not (_whole(self.font_px) and self.font_px >= 0):
            fail("font_px", f"expected a whole number of pixels >= 0, got {echo(self.font_px)}")
        for area in self.plane_areas_m:
            if not (isinstance(area, tuple | list) and len(area) == 2):
                fail("plane_areas_m", f"expected (name, polygon) pairs, got {echo(area)}")
            if not _polygon(area[1]):
                fail("plane_areas_m", f"area {echo(area[0])}: {_POLYGON}, got {echo(area[1])}")


_POLYGON = "expected a polygon of at least 3 [x, y] points in metres"


def _finite(value: object) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _whole(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _polygon(polygon: object) -> bool:
    try:
        p = np.asarray(polygon, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return p.ndim == 2 and p.shape[0] >= 3 and p.shape[1] == 2 and bool(np.isfinite(p).all())


@dataclass(frozen=True, eq=False)
class FrameMarks:
    """What one frame shows, for the ``a`` agents drawn in it.

    ``ids`` (a,) agent ids; ``plane`` (a, 2) the avatar's root on the plane; ``sim``
    (a, 2) the log's position at this time; ``floor`` (a,) floor heights (m);
    ``heading`` (a,) radians (0 faces world +Z); ``colors`` (a, 3) shirts, 0..1;
    ``logged`` (a,) whether the log has the agent now (False while it walks on through
    an opening or fades beyond its rows: its ``sim`` is then the path the animation
    extends it along, drawn as no log dot and counted in no density; None: all);
    ``boxes`` (a, 4) each body's box on screen (x0, y0, x1, y1 pixels; NaN if off
    screen). Trails: ``trail_xy`` (K, 2) and ``trail_floor`` (K,) the logged points of
    every agent in turn, agent ``i`` owning ``trail_start[i]:trail_start[i + 1]``.
    ``legend`` is the shirts' colour key, (h, w, 4) RGBA uint8
    (:func:`replay.render.legend.color_key`); ``walkable`` (a shapely polygon or None)
    bounds the density; ``exits`` are plane polygons (n, 2); ``extent`` (4,) x0, y0, x1,
    y1 of the plane the grid covers.
    """

    time_s: float
    frame: int
    ids: np.ndarray
    plane: np.ndarray
    sim: np.ndarray
    floor: np.ndarray
    heading: np.ndarray
    colors: np.ndarray
    boxes: np.ndarray
    logged: np.ndarray | None = None
    trail_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    trail_floor: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trail_start: np.ndarray | None = None
    legend: np.ndarray | None = None
    walkable: object = None
    exits: tuple = ()
    extent: np.ndarray | None = None


def font(size_px: int) -> Any:  # a Pillow FreeType font (Pillow ships no hints)
    """Pillow's built-in scalable font at ``size_px`` pixels."""
    from PIL import ImageFont

    return ImageFont.load_default(size=max(int(size_px), 6))


def font_size(options: OverlayOptions, image_height: int) -> int:
    """Text height in pixels: the option, else readable at 360 lines (13 px) and up."""
    return options.font_px or max(11, round(image_height / 27))


# ------------------------------------------------------------------ compositing
def compose(
    image: np.ndarray, depth: np.ndarray, camera: Camera, marks: FrameMarks, options: OverlayOptions
) -> np.ndarray:
    """The frame ``image`` (H, W, 3) uint8 with ``options.show``'s overlays drawn on it,
    ``depth`` (H, W) being the renderer's (:meth:`Renderer.depth`). Returns a new array."""
    show = set(options.show)
    if not show:
        return np.asarray(image)
    from PIL import Image, ImageDraw

    height, width = image.shape[:2]
    floor = Image.new("RGBA", (width, height), (0, 0, 0, 0))
    draw = ImageDraw.Draw(floor)
    ground = float(marks.floor.min()) if marks.floor.size else 0.0
    view = _View(camera, width, height)
    density = None
    if "density" in show and marks.walkable is not None and marks.ids.size:
        from replay.render.density import density_grid

        on_ground = (np.abs(marks.floor - ground) < 0.5) & _logged(marks)
        density = density_grid(
            marks.sim[on_ground],
            marks.walkable,
            method=options.density,
            cell_m=options.density_cell_m,
        )
    if "exits" in show:
        for polygon in marks.exits:
            view.polygon(draw, polygon, ground, fill=EXIT_RGBA, outline=EXIT_RGBA[:3] + (230,))
        for _, polygon in options.plane_areas_m:
            view.polygon(draw, polygon, ground, fill=AREA_RGBA, outline=AREA_RGBA[:3] + (230,))
    if "grid" in show and marks.extent is not None:
        _grid_lines(draw, view, marks.extent, ground, _grid_spacing(options, camera, width))
    if "trails" in show and marks.trail_start is not None:
        _trails(draw, view, marks)
    layer = np.asarray(floor, dtype=np.float64)
    plane, floor_depth = floor_under_pixels(camera, ground, width_px=width, height_px=height)
    if density is not None:
        layer = _under(layer, _density_rgba(density.at(plane), options.density_max_per_m2))
    seen = np.isfinite(floor_depth) & (
        (depth <= 0) | (floor_depth <= depth * 1.004 + 0.03 + FLOOR_LIFT)
    )
    layer[..., 3] *= seen
    out = _blend(np.asarray(image, dtype=np.float64), layer)
    top = Image.fromarray(out.astype(np.uint8)).convert("RGBA")
    marks_layer = Image.new("RGBA", (width, height), (0, 0, 0, 0))
    draw = ImageDraw.Draw(marks_layer)
    size = font_size(options, height)
    if "positions" in show:
        _positions(draw, view, marks, size)
    if "heading" in show:
        _headings(draw, view, marks, size)
    if "exits" in show:
        for name, polygon in options.plane_areas_m:
            centre = np.asarray(polygon, dtype=np.float64).mean(axis=0)
            px, d = view.plane_points(centre[None], ground)
            if d[0] > 0:
                _label(draw, px[0], name, size, fill=(235, 240, 255, 220))
    if "ids" in show:
        _id_labels(draw, marks, options.agents, size, width, height)
    if "time" in show:
        text = f"t = {marks.time_s:.2f} s   frame {marks.frame}"
        _text_box(draw, (size // 2, size // 2), text, size)
    if "grid" in show and camera.orthographic:
        _scale_bar(draw, camera, width, height, size)
    top.alpha_composite(marks_layer)
    out = np.asarray(top.convert("RGB"))
    stack = []
    if "legend" in show and marks.legend is not None:
        stack.append(marks.legend)
    if "density" in show and density is not None:
        stack.append(
            keys.colorbar_image(
                colors=DENSITY_STOPS / 255,
                high=options.density_max_per_m2,
                label="density (persons/m2)",
                scale=size / keys.KEY_FONT_PX,
            )
        )
    offset, margin = 0, size // 2
    for key in stack:  # one under the other in the top-right corner
        out = keys.draw(out, key, corner="top-right", margin=margin, offset=offset)
        offset += key.shape[0] + margin // 2
    return out


def _blend(rgb: np.ndarray, rgba: np.ndarray) -> np.ndarray:
    a = rgba[..., 3:4] / 255.0
    return rgb * (1.0 - a) + rgba[..., :3] * a


def _under(top: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    """``top`` over ``bottom`` (both (H, W, 4) RGBA in 0..255): the "over" operator."""
    at, ab = top[..., 3:4] / 255.0, bottom[..., 3:4] / 255.0
    a = at + ab * (1.0 - at)
    rgb = (top[..., :3] * at + bottom[..., :3] * ab * (1.0 - at)) / np.maximum(a, 1e-9)
    return np.concatenate([rgb, a * 255.0], axis=-1)


def _density_rgba(values: np.ndarray, top: float) -> np.ndarray:
    u = np.clip(values / top, 0.0, 1.0)
    rgb = 255.0 * keys.ramp(values, DENSITY_STOPS / 255.0, top)  # the colour bar's map
    alpha = np.where(values > 0, 90.0 + 110.0 * u, 0.0)
    return np.concatenate([rgb, alpha[..., None]], axis=-1)


# ------------------------------------------------------------------ geometry on screen
class _View:
    """Projection of plane points and floor polylines to pixels, clipped at the near
    plane so nothing behind the camera is drawn."""

    def __init__(self, camera: Camera, width: int, height: int):
        self.camera, self.width, self.height = camera, width, height
        self.near = max(camera.znear, 1e-3)

    def plane_points(self, xy, floor):
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        h = np.broadcast_to(np.asarray(floor, dtype=np.float64), xy.shape[:1]) + FLOOR_LIFT
        world = np.stack([xy[:, 0], h, -xy[:, 1]], axis=-1)
        return project(self.camera, world, width_px=self.width, height_px=self.height)

    def pieces(self, xy, floor, *, closed: bool = False):
        """Screen polylines of the plane polyline ``xy`` (n, 2): the parts in front."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if closed:
            xy = np.concatenate([xy, xy[:1]])
        h = np.broadcast_to(np.asarray(floor, dtype=np.float64), xy.shape[:1]) + FLOOR_LIFT
        world = np.stack([xy[:, 0], h, -xy[:, 1]], axis=-1)
        _, depth = project(self.camera, world, width_px=self.width, height_px=self.height)
        front = depth > self.near
        out, piece = [], []
        for k in range(world.shape[0]):  # a floor outline or one trail: tens of points
            if k and front[k] != front[k - 1]:
                w = (self.near - depth[k - 1]) / (depth[k] - depth[k - 1])
                piece.append(world[k - 1] + w * (world[k] - world[k - 1]))
                if not front[k]:
                    out.append(piece)
                    piece = []
            if front[k]:
                piece.append(world[k])
        if piece:
            out.append(piece)
        screens = []
        for p in out:
            if len(p) >= 2:
                px, _ = project(
                    self.camera, np.array(p), width_px=self.width, height_px=self.height
                )
                screens.append([tuple(v) for v in px.tolist()])
        return screens

    def polygon(self, draw, polygon, floor, *, fill, outline) -> None:
        pieces = self.pieces(polygon, floor, closed=True)
        if len(pieces) == 1 and len(pieces[0]) >= 4:  # wholly in front: fill it
            draw.polygon(pieces[0], fill=fill)
        for p in pieces:
            draw.line(p, fill=outline, width=2)


def _grid_spacing(options: OverlayOptions, camera: Camera, width: int) -> float:
    if options.grid_m > 0:
        return float(options.grid_m)
    if camera.xmag is not None:  # orthographic: about 12 lines across the view
        return _nice(2 * camera.xmag / 12)
    return 1.0


def _nice(x: float) -> float:
    """The largest of 1, 2, 5 times a power of ten not above ``x`` (at least 0.1)."""
    x = max(float(x), 0.1)
    power = 10 ** np.floor(np.log10(x))
    return float(max(m for m in (1, 2, 5, 10) if m * power <= x + 1e-12) * power)


def _grid_lines(draw, view: _View, extent, floor: float, step: float) -> None:
    x0, y0, x1, y1 = (float(v) for v in extent)
    for x in np.arange(np.ceil(x0 / step) * step, x1 + 1e-9, step):
        for p in view.pieces([[x, y0], [x, y1]], floor):
            draw.line(p, fill=GRID_RGBA, width=1)
    for y in np.arange(np.ceil(y0 / step) * step, y1 + 1e-9, step):
        for p in view.pieces([[x0, y], [x1, y]], floor):
            draw.line(p, fill=GRID_RGBA, width=1)


def _trails(draw, view: _View, marks: FrameMarks) -> None:
    start = marks.trail_start
    assert start is not None  # compose draws trails only where there are some
    for i in range(marks.ids.shape[0]):  # one polyline per agent, drawn by Pillow
        lo, hi = start[i], start[i + 1]
        if hi - lo < 2:
            continue
        rgb = tuple(int(c) for c in np.round(np.asarray(marks.colors[i]) * 200))
        for p in view.pieces(marks.trail_xy[lo:hi], marks.trail_floor[lo:hi]):
            draw.line(p, fill=rgb + (220,), width=2, joint="curve")


def _positions(draw, view: _View, marks: FrameMarks, size: int) -> None:
    r = max(2.0, size / 4)
    sim, d_sim = view.plane_points(marks.sim, marks.floor)
    own, d_own = view.plane_points(marks.plane, marks.floor)
    shown = (d_sim > 0) & (d_own > 0) & _logged(marks)
    for (x, y), (ox, oy), ok in zip(sim, own, shown, strict=True):
        if ok:
            draw.line([(ox, oy), (x, y)], fill=(0, 0, 0, 200), width=1)
            draw.ellipse([x - r, y - r, x + r, y + r], fill=(0, 0, 0, 230), outline=(255,) * 4)


def _logged(marks: FrameMarks) -> np.ndarray:
    """(a,) whether the log has each agent now."""
    return np.ones(marks.ids.shape, bool) if marks.logged is None else np.asarray(marks.logged)


def _headings(draw, view: _View, marks: FrameMarks, size: int) -> None:
    direction = np.stack([np.sin(marks.heading), -np.cos(marks.heading)], axis=-1)  # plane
    base, d0 = view.plane_points(marks.plane, marks.floor)
    tip, d1 = view.plane_points(marks.plane + HEADING_LENGTH * direction, marks.floor)
    head = max(4.0, size / 2)
    for a, b, ok in zip(base, tip, (d0 > 0) & (d1 > 0), strict=True):
        v = b - a
        n = np.hypot(*v)
        if not ok or n < 1:
            continue
        u, side = v / n, np.array([-v[1], v[0]]) / n
        draw.line([tuple(a), tuple(b)], fill=(230, 90, 20, 240), width=2)
        back = b - head * u
        wing = [tuple(b), tuple(back + 0.5 * head * side), tuple(back - 0.5 * head * side)]
        draw.polygon(wing, fill=(230, 90, 20, 240))


# ------------------------------------------------------------------ text
def _text_box(draw, corner, text: str, size: int, *, fill=(255, 255, 255, 215), ink=(0, 0, 0, 255)):
    """Text with a box behind it, its top-left at ``corner``; returns the box."""
    f = font(size)
    pad = max(2, size // 5)
    left, top, right, bottom = draw.textbbox((0, 0), text, font=f)
    x, y = corner
    box = (x, y, x + right - left + 2 * pad, y + bottom - top + 2 * pad)
    draw.rectangle(box, fill=fill)
    draw.text((x + pad - left, y + pad - top), text, font=f, fill=ink)
    return box


def _label(draw, centre, text: str, size: int, *, fill) -> None:
    f = font(size)
    left, top, right, bottom = draw.textbbox((0, 0), text, font=f)
    w, h = right - left + 4, bottom - top + 4
    _text_box(draw, (centre[0] - w / 2, centre[1] - h / 2), text, size, fill=fill)


def label_boxes(
    boxes: ArrayLike, sizes: ArrayLike, width: int, height: int, *, gap: float = 2.0
) -> np.ndarray:
    """Where each agent's label goes: (a, 4) x0, y0, x1, y1 pixels, NaN for none.

    ``boxes`` (a, 4) are the agents' boxes on screen, ``sizes`` (a, 2) the labels' width
    and height. A label goes centred above its agent's box, else below it, else to its
    right, else to its left, always inside the image and never overlapping that box.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    w, h = np.asarray(sizes, dtype=np.float64).reshape(-1, 2).T
    x0, y0, x1, y1 = boxes.T
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    left = np.clip(cx - w / 2, 0, np.maximum(width - w, 0))
    top = np.clip(cy - h / 2, 0, np.maximum(height - h, 0))
    candidates = [
        (left, y0 - gap - h),  # above
        (left, y1 + gap),  # below
        (x1 + gap, top),  # right
        (x0 - gap - w, top),  # left
    ]
    out = np.full(boxes.shape, np.nan)
    placed = np.zeros(boxes.shape[0], dtype=bool)
    for lx, ly in candidates:
        fits = (lx >= 0) & (ly >= 0) & (lx + w <= width) & (ly + h <= height) & ~placed
        fits &= np.isfinite(boxes).all(axis=1)
        out[fits] = np.stack([lx, ly, lx + w, ly + h], axis=-1)[fits]
        placed |= fits
    return out


def _id_labels(draw, marks: FrameMarks, highlight, size: int, width: int, height: int) -> None:
    f = font(size)
    pad = max(2, size // 5)
    texts = [str(i) for i in marks.ids.tolist()]
    extents = np.array([draw.textbbox((0, 0), t, font=f) for t in texts], float).reshape(-1, 4)
    sizes = np.stack([extents[:, 2] - extents[:, 0], extents[:, 3] - extents[:, 1]], -1) + 2 * pad
    where = label_boxes(marks.boxes, sizes, width, height)
    chosen = np.isin(marks.ids, np.asarray(highlight, dtype=marks.ids.dtype))
    for i in np.argsort(chosen, kind="stable"):  # highlighted labels last: on top
        if not np.isfinite(where[i]).all():
            continue
        if chosen[i]:
            draw.rectangle(tuple(marks.boxes[i]), outline=(255, 200, 0, 255), width=2)
        fill = (255, 210, 0, 235) if chosen[i] else (255, 255, 255, 200)
        x, y = where[i, :2]
        draw.rectangle(tuple(where[i]), fill=fill)
        ink = (x + pad - extents[i, 0], y + pad - extents[i, 1])
        draw.text(ink, texts[i], font=f, fill="black")


def _scale_bar(draw, camera: Camera, width: int, height: int, size: int) -> None:
    assert camera.xmag is not None  # drawn for the orthographic top_down view only
    per_metre = width / (2 * camera.xmag)
    metres = _nice(width / 5 / per_metre)
    length = metres * per_metre
    x, y = size, height - size * 2
    draw.rectangle((x - 4, y - size - 6, x + length + 4, y + 8), fill=(255, 255, 255, 200))
    draw.rectangle((x, y, x + length, y + 4), fill=(0, 0, 0, 255))
    for tick in (x, x + length):
        draw.line([(tick, y - 4), (tick, y + 4)], fill=(0, 0, 0, 255), width=2)
    draw.text((x, y - size - 4), f"{metres:g} m", font=font(size), fill="black")
