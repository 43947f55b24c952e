"""``render``'s contract: straight or composited output, viewBox meet, pack's items and flags."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _raster_scenes import fill_path, poly_points, scene

import svgshade
from svgshade.errors import RenderError
from svgshade.raster import pack, stroke_expand, viewbox_transform
from svgshade.scene import Canvas, Gradient, GradientStop, Path, Scene, Stroke


def _two_rects():
    a = fill_path(poly_points([[2, 2], [10, 2], [10, 10], [2, 10]]), [1, 0, 0, 0.5])
    b = fill_path(poly_points([[6, 6], [14, 6], [14, 14], [6, 14]]), [0, 0, 1, 0.8])
    return scene([a, b], 16, 16)


def test_straight_output_and_background_composite():
    sc = _two_rects()
    img = svgshade.render(sc, 16, 16, backend="reference")
    assert img.shape == (16, 16, 4) and img.dtype == torch.float64
    np.testing.assert_allclose(img[3, 3].numpy(), [1, 0, 0, 0.5], atol=1e-12)
    a = 0.8 + 0.5 * 0.2  # blue 0.8 over red 0.5
    np.testing.assert_allclose(img[8, 8].numpy(), [0.1 / a, 0, 0.8 / a, a], atol=1e-12)
    assert torch.all(img[0, 0] == 0)  # RGB 0 where alpha is 0
    white = svgshade.render(sc, 16, 16, background="white", backend="reference")
    np.testing.assert_allclose(white[8, 8].numpy(), [0.1 + 0.1, 0.1, 0.8 + 0.1, 1], atol=1e-12)
    tup = svgshade.render(sc, 16, 16, background=(1.0, 1.0, 1.0), backend="reference")
    torch.testing.assert_close(tup, white)
    half = svgshade.render(sc, 16, 16, background=torch.tensor([0, 1, 0, 0.5]), backend="reference")
    # green at 0.5 under the red rect only: alpha 0.5 + 0.5·0.5, rgb = (0.5 red + 0.25 green) / 0.75
    np.testing.assert_allclose(half[3, 3].numpy(), [0.5 / 0.75, 0.25 / 0.75, 0, 0.75], atol=1e-6)
    with pytest.raises(RenderError):
        svgshade.render(sc, 16, 16, background="no-such-colour", backend="reference")


def test_viewbox_meet_centres_and_scales():
    # viewBox 0 0 10 10 into 40 × 20: scale 2, x offset 10.
    s, tx, ty = viewbox_transform(Scene(Canvas(10, 10, (0, 0, 10, 10))), 40, 20)
    assert (s, tx, ty) == (2.0, 10.0, 0.0)
    sq = fill_path(poly_points([[0, 0], [10, 0], [10, 10], [0, 10]]), [0, 0, 0, 1])
    a = svgshade.render(Scene(Canvas(10, 10, (0, 0, 10, 10)), [sq]), 40, 20, backend="reference")[..., 3]
    assert a[:, 10:30].min() == 1 and a[:, :10].max() == 0 and a[:, 30:].max() == 0
    s, tx, ty = viewbox_transform(Scene(Canvas(1, 1, (-5, 5, 20, 10))), 20, 20)
    assert (s, tx, ty) == (1.0, 5.0, 0.0)


def test_pack_items_fill_first_closes_open_fills_and_flags_caps():
    pts = torch.tensor([[1, 1], [2, 5], [6, 5], [8, 1], [9, 0], [10, 0], [12, 3]], dtype=torch.float64)
    st = Stroke(color=torch.tensor([0, 0, 0, 1.0]), width=torch.tensor(2.0), linecap="square")
    p = Path(points=pts, segments=[2], closed=[False], fill=torch.tensor([1, 0, 0, 1.0]), stroke=st)
    with stroke_expand.ramp_strokes():  # the distance-ramp items (exact strokes: test_raster_stroke_expand)
        pk = pack(Scene(Canvas(20, 20, (0, 0, 20, 20)), [p]), 40, 40)  # scale 2
    np.testing.assert_array_equal(pk["items"].numpy(), [[0, -1, 0, 0], [2, -1, 2, 0]])
    assert pk["item_width"].tolist() == [0.0, 4.0]
    cub = pk["cubics"].detach().numpy().reshape(-1, 4, 2)
    assert cub.shape[0] == 3 + 2  # fill: 2 segments + the closing line; stroke: 2 segments
    close = cub[2]
    np.testing.assert_allclose(close[0], [24, 6])
    np.testing.assert_allclose(close[3], [2, 2])
    np.testing.assert_allclose(close[1], close[0] + (close[3] - close[0]) / 3)
    np.testing.assert_allclose(close[2], close[0] + 2 * (close[3] - close[0]) / 3)
    assert pk["seg_flags"].tolist() == [0, 0, 0, 1, 2]
    assert pk["seg_item"].tolist() == [0, 0, 0, 1, 1]


def test_gradient_paint_record_maps_pixels_to_gradient_space():
    g = Gradient(kind="linear", coords=(0.0, 0.0, 1.0, 0.0),
                 stops=[GradientStop(0.0, (1, 0, 0, 1)), GradientStop(1.0, (0, 0, 1, 1))],
                 transform=(10.0, 0.0, 0.0, 10.0, 5.0, 0.0))  # gradient x 0..1 ↦ user x 5..15
    p = fill_path(poly_points([[0, 0], [20, 0], [20, 20], [0, 20]]), [0.5, 0.5, 0.5, 0.6])
    p.fill_paint = g
    sc = Scene(Canvas(20, 20, (0, 0, 20, 20)), [p])
    img = svgshade.render(sc, 40, 40, backend="reference")  # scale 2: gradient spans px 10..30
    row = img[20].numpy()
    x = np.arange(40) + 0.5
    t = np.clip((x / 2 - 5) / 10, 0, 1)
    np.testing.assert_allclose(row[:, 0], 1 - t, atol=1e-6)
    np.testing.assert_allclose(row[:, 2], t, atol=1e-6)
    np.testing.assert_allclose(row[:, 3], 0.6, atol=1e-6)  # fill alpha is the opacity


def test_pack_rows_match_path_cubic_index():
    from svgshade.raster.pack import cubic_rows

    pts = torch.zeros((3 * 2 + 1) + 3 * 3 + (3 * 1 + 1), 2)
    p = Path(points=pts, segments=[2, 3, 1], closed=[False, True, False], fill=torch.ones(4))
    for close_open in (True, False):
        rows, spans = cubic_rows(p, close_open, base=5)
        idx, want_spans = p.cubic_index(close_open)
        want = torch.where(idx >= 0, idx + 5, idx)
        assert torch.equal(torch.tensor(rows).reshape(-1, 4), want) and spans == want_spans
