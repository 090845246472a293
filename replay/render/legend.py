"""Agent colours and their keys: a hue per agent id, the action palette and its legend,
the speed colour map and its colour bar (and colour bars of any other map).

The palettes are the ones the renderer paints shirts with (:mod:`replay.pipeline`), so a
key drawn from them cannot disagree with the picture; :func:`color_key` is the key of
each ``--color`` mode, which the ``legend`` overlay (:mod:`replay.render.overlay`)
draws. Keys are RGBA images (uint8, (h, w, 4), transparent around a rounded panel) that
:func:`draw` composites onto a frame. Text is drawn with Pillow (a dependency of
imageio) in its bundled scalable font; at ``scale`` 1 it is ``KEY_FONT_PX`` pixels.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import RenderError

if TYPE_CHECKING:
    from replay.animation.catalog import Catalog

ACTION_PALETTE = {
    "idle": (0.55, 0.55, 0.6),
    "walk": (0.2, 0.45, 0.8),
    "run": (0.85, 0.3, 0.15),
    "crouch": (0.9, 0.7, 0.1),
    "crawl": (0.6, 0.25, 0.7),
    "jump": (0.2, 0.7, 0.35),
}
NO_ACTION = (0.5, 0.5, 0.5)
#: Speed colours run from SPEED_COLORS[0] (still) to SPEED_COLORS[1] (SPEED_MAX_M_S on).
SPEED_COLORS = ((0.2, 0.4, 0.85), (0.9, 0.2, 0.1))
SPEED_MAX_M_S = 3.0
#: Hues of ``--color id``: the golden ratio apart, at this saturation and value.
ID_SATURATION, ID_VALUE = 0.65, 0.85
KEY_FONT_PX = 14
CORNERS = ("top-left", "top-right", "bottom-left", "bottom-right")
_PANEL = (255, 255, 255, 215)
_INK = (30, 30, 35, 255)


def action_palette(vocabulary: Sequence[str], catalog: Catalog) -> np.ndarray:
    """(len(vocabulary) + 1, 3) RGB per action word, the last row for no action: the
    word's own colour if it has one, else that of the motion it plays."""
    rows = []
    for word in vocabulary:
        if word in ACTION_PALETTE:
            rows.append(ACTION_PALETTE[word])
            continue
        motion = catalog.aliases.get(word, word)
        rows.append(ACTION_PALETTE.get(motion, NO_ACTION))
    return np.array(rows + [NO_ACTION], dtype=np.float64)


def id_colors(ids: ArrayLike) -> np.ndarray:
    """(a, 3) RGB in 0..1 for agent ids (a,): hues the golden ratio apart (as
    ``colorsys.hsv_to_rgb``, for all ids at once)."""
    h6 = ((np.asarray(ids, dtype=np.float64).reshape(-1) * 0.618033988749895) % 1.0) * 6.0
    i = np.floor(h6)
    f = h6 - i
    v, s = ID_VALUE, ID_SATURATION
    p, q, t = np.full_like(f, v * (1.0 - s)), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    vv = np.full_like(f, v)
    table = np.stack(
        [
            np.stack([vv, t, p], -1),
            np.stack([q, vv, p], -1),
            np.stack([p, vv, t], -1),
            np.stack([p, q, vv], -1),
            np.stack([t, p, vv], -1),
            np.stack([vv, p, q], -1),
        ]
    )
    return table[i.astype(np.int64) % 6, np.arange(f.size)]


def ramp(values: ArrayLike, colors: ArrayLike, high: float) -> np.ndarray:
    """(..., 3) RGB in 0..1 for ``values`` (...,) on a colour map: ``colors`` (k, 3)
    evenly spaced from 0 to ``high``, interpolated linearly, clipped at both ends."""
    stops = np.asarray(colors, dtype=np.float64).reshape(-1, 3)
    u = np.clip(np.asarray(values, dtype=np.float64) / high, 0.0, 1.0)
    x = np.linspace(0.0, 1.0, stops.shape[0])
    return np.stack([np.interp(u, x, stops[:, c]) for c in range(3)], axis=-1)


def speed_colors(speed: ArrayLike) -> np.ndarray:
    """(..., 3) RGB in 0..1 for speeds (...,) in m/s: linear from still to
    ``SPEED_MAX_M_S`` and beyond."""
    return ramp(speed, SPEED_COLORS, SPEED_MAX_M_S)


def legend_image(
    entries: Iterable[tuple[str, ArrayLike]],
    /,
    *,
    title: str | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """A key of ``entries`` ((label, (r, g, b) in 0..1), ...): a swatch and a label a
    line, under an optional ``title`` (a title alone is a key too). RGBA uint8
    (h, w, 4)."""

    entries = list(entries)
    if not entries and not title:
        raise RenderError("legend: expected at least one (label, colour) entry or a title")
    font, pad, line = _font(scale), round(10 * scale), round(22 * scale)
    lines = ([title] if title else []) + [str(label) for label, _ in entries]
    text_w = max(_text_width(font, t) for t in lines)
    swatch = round(14 * scale)
    width = pad * 3 + swatch + text_w
    height = pad * 2 + line * len(lines)
    image, draw = _panel(width, height, scale)
    y = pad
    if title:
        draw.text((pad, y), title, font=font, fill=_INK)
        y += line
    for label, rgb in entries:
        box = (pad, y + (line - swatch) // 2, pad + swatch, y + (line + swatch) // 2)
        draw.rectangle(box, fill=_rgb8(rgb), outline=_INK)
        draw.text((pad * 2 + swatch, y), str(label), font=font, fill=_INK)
        y += line
    return np.asarray(image)


def action_legend(
    vocabulary: Sequence[str], catalog: Catalog, *, derived: bool = False, scale: float = 1.0
) -> np.ndarray:
    """The legend of ``--color action`` for a log's action words (RGBA)."""
    palette = action_palette(vocabulary, catalog)
    entries = list(zip(vocabulary, palette[:-1], strict=True)) or [("no action", NO_ACTION)]
    title = "action (from speed)" if derived else "action"
    return legend_image(entries, title=title, scale=scale)


def colorbar_image(
    *,
    colors: ArrayLike = SPEED_COLORS,
    high: float = SPEED_MAX_M_S,
    label: str = "speed (m/s)",
    ticks: ArrayLike | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """A colour bar of the map :func:`ramp` gives ``colors`` from 0 to ``high``, with
    tick labels (default a round step, 3 to 6 of them; the last, at ``high``, reads
    "3+": larger values take its colour). The default is ``--color speed``'s, from still
    to ``SPEED_MAX_M_S``. RGBA."""
    from PIL import Image

    if not (np.isfinite(high) and high > 0):
        raise RenderError(f"legend: a colour bar needs a top value > 0, got {high!r}")
    ticks = np.arange(0.0, high + 1e-9, _tick_step(high)) if ticks is None else np.asarray(ticks)
    font, pad = _font(scale), round(10 * scale)
    bar_w, bar_h, line = round(160 * scale), round(14 * scale), round(22 * scale)
    width = pad * 2 + max(bar_w, _text_width(font, label)) + round(12 * scale)
    height = pad * 2 + line * 2 + bar_h
    image, draw = _panel(width, height, scale)
    draw.text((pad, pad), label, font=font, fill=_INK)
    top = pad + line
    shades = ramp(np.linspace(0.0, high, bar_w), colors, high)
    strip = (np.repeat(shades[None], bar_h, axis=0) * 255).round().astype(np.uint8)
    image.paste(Image.fromarray(strip), (pad, top))
    draw.rectangle((pad, top, pad + bar_w - 1, top + bar_h - 1), outline=_INK)
    for value in ticks:
        x = pad + round(float(value) / high * (bar_w - 1))
        draw.line((x, top + bar_h, x, top + bar_h + round(4 * scale)), fill=_INK)
        text = f"{value:g}" + ("+" if np.isclose(value, high) else "")
        w = _text_width(font, text)
        draw.text(
            (min(max(x - w // 2, 0), width - w), top + bar_h + round(4 * scale)),
            text,
            font=font,
            fill=_INK,
        )
    return np.asarray(image)


def color_key(
    mode: str,
    vocabulary: Sequence[str],
    catalog: Catalog,
    /,
    *,
    derived: bool = False,
    scale: float = 1.0,
) -> np.ndarray:
    """The key of a ``--color`` ``mode`` (RGBA): the action legend of ``vocabulary``
    (``derived``: the log's actions were derived from speed), the speed colour bar, or
    for ``id`` a title saying each agent has its own hue."""
    if mode == "action":
        return action_legend(vocabulary, catalog, derived=derived, scale=scale)
    if mode == "speed":
        return colorbar_image(scale=scale)
    if mode == "id":
        return legend_image([], title="colour: one hue per agent id", scale=scale)
    raise RenderError(f"legend: colour mode must be id, action or speed, got {mode!r}")


def draw(
    frame: ArrayLike,
    key: ArrayLike,
    /,
    *,
    corner: str = "top-right",
    margin: int = 12,
    offset: int = 0,
) -> np.ndarray:
    """``frame`` (H, W, 3) uint8 with the RGBA ``key`` composited in a corner (a copy),
    ``offset`` pixels further from it vertically (for keys stacked in one corner)."""
    if corner not in CORNERS:
        raise RenderError(f"legend: corner must be one of {', '.join(CORNERS)}, got {corner!r}")
    frame = np.array(frame, dtype=np.uint8)
    key = np.asarray(key, dtype=np.uint8)
    h, w = key.shape[:2]
    H, W = frame.shape[:2]
    if h + offset + 2 * margin > H or w + 2 * margin > W:
        raise RenderError(f"legend: a {w}x{h} key does not fit a {W}x{H} frame")
    top = margin + offset if corner.startswith("top") else H - margin - offset - h
    left = margin if corner.endswith("left") else W - margin - w
    region = frame[top : top + h, left : left + w].astype(np.float64)
    alpha = key[..., 3:4] / 255.0
    frame[top : top + h, left : left + w] = np.round(
        region * (1 - alpha) + key[..., :3] * alpha
    ).astype(np.uint8)
    return frame


# ------------------------------------------------------------------ helpers
def _tick_step(high: float) -> float:
    """The smallest of 1, 2, 5 times a power of ten that puts at most 6 steps in 0..high."""
    power = 10.0 ** np.floor(np.log10(high / 6.0))
    return float(next(m * power for m in (1, 2, 5, 10) if high / (m * power) <= 6.0 + 1e-9))


def _font(scale: float):
    from PIL import ImageFont

    return ImageFont.load_default(size=max(8, round(KEY_FONT_PX * scale)))


def _text_width(font, text: str) -> int:
    left, _, right, _ = font.getbbox(text)
    return int(right - left)


def _panel(width: int, height: int, scale: float):
    from PIL import Image, ImageDraw

    image = Image.new("RGBA", (width, height), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    draw.rounded_rectangle((0, 0, width - 1, height - 1), radius=round(6 * scale), fill=_PANEL)
    return image, draw


def _rgb8(rgb) -> tuple:
    return tuple(round(255 * float(c)) for c in rgb[:3])
