"""Text, units and the heat map's colour bar."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline.preview.ground import grid_spacing  # noqa: E402
from pipeline.preview.heat import heat_colours, nice_ceiling  # noqa: E402
from pipeline.preview.overlay import PanelText, TextOverlay, format_length, heat_bar  # noqa: E402


@pytest.mark.parametrize("value, mpu, text", [
    (0.1, 1.0, "10 cm"), (10.0, 0.01, "10 cm"), (0.0042, 1.0, "4.2 mm"), (1.5, 1.0, "1.5 m"),
    (25.0, 0.001, "2.5 cm"), (0.0, 1.0, "0"),
])
def test_lengths_are_metric_whatever_the_stage_units(value, mpu, text):
    assert format_length(value, mpu) == text


def test_grid_is_a_power_of_ten_metres_in_stage_units():
    assert grid_spacing(0.7, 1.0) == pytest.approx(0.1)      # 0.7 m character: 10 cm
    assert grid_spacing(70.0, 0.01) == pytest.approx(10.0)   # the same in centimetres
    assert grid_spacing(7.0, 1.0) == pytest.approx(1.0)


def test_heat_scale_ends_at_a_round_number():
    assert [nice_ceiling(x) for x in (0.105, 0.27, 3.1, 0.5)] == [0.12, 0.3, 4.0, 0.5]


def test_heat_colours_run_from_cool_to_hot():
    c = heat_colours(np.linspace(0, 1, 11), 1.0, linear=False)
    assert c[0, 2] > c[0, 0] and c[-1, 0] > c[-1, 2]  # blue at 0, red at the top
    np.testing.assert_array_equal(heat_colours([2.0, -1.0], 1.0), heat_colours([1.0, 0.0], 1.0))


def test_colour_bar_and_text_draw_something_legible():
    bar = heat_bar(512, 0.12, 1.0)
    h, w, _ = bar.shape
    assert 150 < h < 512 and 30 < w < 200
    assert (bar[..., 3] == 255).sum() > 200  # the ramp is opaque
    img = np.zeros((256, 256, 3), np.uint8)
    TextOverlay(256, 256, PanelText("shot", ("file.usdc", "/Root/Body"), "grid 10 cm")).apply(
        img, "frame 12 / 48")
    lit = img.max(axis=2) > 150
    assert lit[:40, :120].sum() > 60      # title lines, top left
    assert lit[-24:, :120].sum() > 20     # frame number, bottom left
    assert lit[-24:, -100:].sum() > 20    # grid size, bottom right
    assert lit[60:-30].sum() == 0         # the middle is left for the picture
