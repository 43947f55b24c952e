"""Degenerate input gives finite output and finite gradients, and still the right coverage."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _raster_scenes import circle_points, fill_path, poly_points, scene

import svgshade
from svgshade.errors import RenderError
from svgshade.scene import Path, Stroke


def _render_and_grad(sc, w, h=None):
    h = h or w
    leaves = []
    for p in sc.paths:
        p.points = p.points.detach().requires_grad_()
        leaves.append(p.points)
        if p.fill is not None:
            p.fill = p.fill.detach().requires_grad_()
            leaves.append(p.fill)
        if p.stroke is not None:
            p.stroke.width = p.stroke.width.detach().requires_grad_()
            leaves.append(p.stroke.width)
    img = svgshade.render(sc, w, h, background="white", backend="reference")
    assert torch.isfinite(img).all()
    img.sum().backward()
    for t in leaves:
        assert t.grad is not None and torch.isfinite(t.grad).all()
    return img


def test_zero_length_segments_and_coincident_control_points():
    sq = poly_points([[4.5, 4.5], [20.5, 4.5], [20.5, 20.5], [4.5, 20.5]])
    # Insert a zero-length segment (all four points equal) and collapse one cubic's handles.
    z = sq[3:4].repeat(3, 1)
    pts = torch.cat([sq[:3], z, sq[3:]])
    pts[7] = pts[6]
    pts[8] = pts[9]
    stroke = Stroke(color=torch.tensor([0, 0, 0, 1.0], dtype=torch.float64),
                    width=torch.tensor(2.0, dtype=torch.float64), linecap="round")
    dot = Path(points=torch.tensor([[28.0, 28.0]] * 4, dtype=torch.float64), segments=[1], closed=[False],
               fill=None, stroke=stroke)
    sc = scene([fill_path(pts, [1, 0, 0, 1]), dot], 32, 32)
    img = _render_and_grad(sc, 32)
    a = svgshade.render(sc, 32, 32, backend="reference")[..., 3].detach().numpy()
    assert a[:26, :26].sum() == pytest.approx(16 * 16, abs=1e-9)  # the square is unchanged
    assert a[26:30, 26:30].sum() == pytest.approx(np.pi, rel=0.1)  # a round dot of radius 1
    assert img.shape == (32, 32, 4)


def test_paths_off_canvas_and_huge_coordinates():
    far = fill_path(poly_points([[-500, 1000], [-400, 1000], [-400, 1100]]), [0, 1, 0, 1])
    left = fill_path(poly_points([[-300, 2], [-200, 2], [-200, 10]]), [0, 1, 0, 1])
    huge = fill_path(poly_points([[-1e6, -1e6], [1e6, -1e6], [0, 1e6]]), [0, 0, 1, 0.5])
    sc = scene([far, left, huge], 24, 24)
    _render_and_grad(sc, 24)
    a = svgshade.render(sc, 24, 24, backend="reference")[..., 3].detach().numpy()
    np.testing.assert_allclose(a, 0.5, atol=1e-9)  # only the huge triangle covers the canvas


def test_non_finite_points_are_dropped_not_propagated():
    bad = fill_path(poly_points([[2, 2], [float("nan"), 10], [10, 12]]), [0, 0, 0, 1])
    ok = fill_path(poly_points([[12.5, 12.5], [20.5, 12.5], [20.5, 20.5], [12.5, 20.5]]), [1, 0, 0, 1])
    sc = scene([bad, ok], 24, 24)
    a = svgshade.render(sc, 24, 24, backend="reference")[..., 3].detach().numpy()
    assert np.isfinite(a).all()
    assert a[12:21, 12:21].sum() == pytest.approx(64, abs=1e-9)


def test_empty_scene():
    sc = scene([], 20, 10)
    img = svgshade.render(sc, 20, 10, backend="reference")
    assert img.shape == (10, 20, 4) and img.abs().sum() == 0
    white = svgshade.render(sc, 20, 10, background="white", backend="reference")
    assert torch.all(white == 1)
    ids, vis = svgshade.render_ids(sc, 20, 10, backend="reference")
    assert ids.shape == (10, 20) and (ids == -1).all() and vis.shape == (0,)


def test_bad_sizes_raise_render_error():
    with pytest.raises(RenderError):
        svgshade.render(scene([], 8, 8), 0, 8, backend="reference")
    with pytest.raises(RenderError):
        svgshade.render(scene([], 8, 8), 8, 8, backend="nope")


def test_ten_thousand_tiny_paths():
    # 100 × 100 squares of side 0.3 on a 0.64 px grid over a 64² canvas, alpha 1, not overlapping:
    # each pixel's alpha is 1 − Π(1 − area of each square inside it), computed exactly here.
    n, step, side = 100, 0.64, 0.3
    rng = np.random.default_rng(0)
    xs = np.arange(n) * step + 0.01
    paths, boxes = [], []
    for y in xs:
        for x in xs:
            boxes.append((x, y))
            paths.append(fill_path(poly_points([[x, y], [x + side, y], [x + side, y + side], [x, y + side]],
                                               dtype=torch.float32), [*rng.uniform(0, 1, 3), 1.0]))
    sc = scene(paths, 64, 64)
    for p in sc.paths[::100]:  # a leaf every 100 paths keeps autograd bookkeeping small
        p.points.requires_grad_()
    img = svgshade.render(sc, 64, 64, backend="reference")
    assert torch.isfinite(img).all()
    keep = torch.ones(64, 64, dtype=torch.float64)
    b = np.array(boxes)
    for px0 in range(64):
        ox = np.clip(np.minimum(b[:, 0] + side, px0 + 1) - np.maximum(b[:, 0], px0), 0, None)
        sel = np.nonzero(ox > 0)[0]
        for py0 in range(64):
            oy = np.clip(np.minimum(b[sel, 1] + side, py0 + 1) - np.maximum(b[sel, 1], py0), 0, None)
            keep[py0, px0] = float(np.prod(1 - ox[sel] * oy))
    np.testing.assert_allclose(img[..., 3].detach().numpy(), 1 - keep.numpy(), atol=1e-5)
    img.sum().backward()
    assert all(torch.isfinite(p.points.grad).all() for p in sc.paths[::100])


def test_circle_with_all_points_coincident_is_empty_and_finite():
    c = circle_points(10, 10, 0.0)
    sc = scene([fill_path(c, [0, 0, 0, 1])], 16, 16)
    img = _render_and_grad(sc, 16)
    assert torch.all(img == 1)  # white background, nothing drawn
