"""Colour keys: the action legend and the speed colour bar, drawn from the palettes the
shirts are painted with."""

import numpy as np
import pytest
from conftest import CATALOGS

from replay.animation.catalog import load_catalog
from replay.errors import RenderError
from replay.render.legend import (
    SPEED_COLORS,
    action_legend,
    action_palette,
    colorbar_image,
    draw,
    legend_image,
    speed_colors,
)


def rgb8(c):
    return np.round(np.asarray(c) * 255).astype(int)


def test_the_action_legend_shows_each_words_palette_colour():
    catalog = load_catalog(CATALOGS["default"])
    words = ("walk", "wait", "crawl", "hurry")  # wait -> idle's colour; hurry unknown
    key = action_legend(words, catalog)
    assert key.dtype == np.uint8 and key.shape[2] == 4
    assert key[0, 0, 3] == 0 and key[key.shape[0] // 2, key.shape[1] // 2, 3] > 200
    colours = {tuple(c) for c in key[..., :3].reshape(-1, 3)[key[..., 3].ravel() == 255]}
    for rgb in action_palette(words, catalog)[:-1]:
        assert tuple(rgb8(rgb)) in colours
    assert legend_image([("a", (1, 0, 0))], scale=2.0).shape[0] > key.shape[0] / len(words)


def test_the_colour_bar_runs_from_still_to_fast():
    bar = colorbar_image()
    row = bar[bar.shape[0] // 2 + 2]  # through the ramp
    opaque = row[row[:, 3] == 255][:, :3].astype(int)
    assert np.abs(opaque - rgb8(SPEED_COLORS[0])).sum(axis=1).min() <= 6
    assert np.abs(opaque - rgb8(SPEED_COLORS[1])).sum(axis=1).min() <= 6
    np.testing.assert_allclose(speed_colors([0.0, 9.0]), SPEED_COLORS)


def test_keys_are_drawn_into_a_corner_of_a_copy():
    frame = np.zeros((200, 300, 3), np.uint8)
    key = legend_image([("walk", (0.2, 0.45, 0.8))])
    out = draw(frame, key, corner="bottom-left", margin=5)
    assert frame.max() == 0 and out.shape == frame.shape
    h, w = key.shape[:2]
    assert out[200 - 5 - h + 4, 5 + w - 6].min() > 150  # the panel, at its corner
    assert out[10, 290].max() == 0  # elsewhere untouched
    with pytest.raises(RenderError, match="corner must be one of top-left"):
        draw(frame, key, corner="middle")
    with pytest.raises(RenderError, match="does not fit a 30x20 frame"):
        draw(np.zeros((20, 30, 3), np.uint8), key)
    with pytest.raises(RenderError, match="at least one"):
        legend_image([])
