"""Gradient paint evaluation of the fine stage's twin (``fine.paint_colors``, the shader's
``paint_t`` / ``paint_color_t`` do the same: tests/test_raster_shader_forward.py) against closed
forms: SVG 2's focal radius ``fr`` and stops repeated at one offset."""

from __future__ import annotations

import numpy as np
import pytest
from _suite import assert_suite_test_passes

from svgshade.raster.fine import paint_colors
from svgshade.raster.pack import paint_record
from svgshade.scene import Gradient, GradientStop

BLACK, GRAY, WHITE = (0.0, 0.0, 0.0, 1.0), (0.5, 0.5, 0.5, 1.0), (1.0, 1.0, 1.0, 1.0)


def _colors(g: Gradient, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    return paint_colors(paint_record(g, 1.0, 0.0, 0.0), xs, ys)


def test_focal_radius_concentric_is_the_ring_between_the_circles() -> None:
    """Concentric circles: t = (|p − c| − fr) / (r − fr); inside the focal circle t < 0 (pad:
    the first colour), from r on the last."""
    g = Gradient("radial", (50.0, 50.0, 40.0, 50.0, 50.0, 10.0),
                 [GradientStop(0.0, BLACK), GradientStop(1.0, WHITE)])
    xs = np.array([50.5, 55.0, 60.0, 62.0, 75.0, 89.5, 95.0])
    got = _colors(g, xs, np.array([50.0]))[0, :, 0]
    d = np.abs(xs - 50.0)
    np.testing.assert_allclose(got, np.clip((d - 10.0) / 30.0, 0.0, 1.0), atol=1e-12)


def test_focal_radius_off_centre_lies_on_its_circle() -> None:
    """Off-centre focus: the point at t lies on the circle f + t (c − f), radius fr + t (r − fr)."""
    cx, cy, r, fx, fy, fr = 40.0, 30.0, 25.0, 34.0, 33.0, 6.0
    g = Gradient("radial", (cx, cy, r, fx, fy, fr), [GradientStop(0.0, BLACK), GradientStop(1.0, WHITE)])
    xs, ys = np.linspace(20.0, 60.0, 17), np.linspace(10.0, 50.0, 13)
    t = _colors(g, xs, ys)[..., 0]
    X, Y = np.meshgrid(xs, ys)
    inner = (t > 1e-9) & (t < 1 - 1e-9)
    assert inner.sum() > 50
    ccx, ccy, rad = fx + t * (cx - fx), fy + t * (cy - fy), fr + t * (r - fr)
    np.testing.assert_allclose(np.hypot(X - ccx, Y - ccy)[inner], rad[inner], atol=1e-9)
    assert np.all(t[np.hypot(X - fx, Y - fy) < fr - 1e-9] == 0.0)  # inside the focal circle: the first colour


def test_repeated_first_offset_keeps_the_first_colour_in_the_pad_region() -> None:
    """Stops black@0, gray@0, white@1: before the vector's start the first stop (black, as resvg
    and Skia pad), from 0 on the ramp gray → white (resvg's stop/stops-with-equal-offset-5)."""
    g = Gradient("linear", (10.0, 0.0, 20.0, 0.0), [GradientStop(0.0, BLACK), GradientStop(0.0, GRAY),
                                                     GradientStop(1.0, WHITE)])
    got = _colors(g, np.array([5.0, 9.9, 10.0, 15.0, 20.0, 25.0]), np.array([0.0]))[0, :, 0]
    np.testing.assert_allclose(got, [0.0, 0.0, 0.5, 0.75, 1.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("name", ["paint-servers/radialGradient/fr=0.2", "paint-servers/radialGradient/fr=-1",
                                  "paint-servers/stop/stops-with-equal-offset-5",
                                  "painting/fill/valid-FuncIRI-with-a-fallback-ICC-color"])
def test_against_resvg_reference(name: str) -> None:
    assert_suite_test_passes(name)
