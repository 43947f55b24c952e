"""``render_ids``: topmost scene path per pixel and visible coverage, on a known layered scene.

Visible coverage comes from the backward stage, which moves pixel-aligned coordinates by
2^-12 px (one-sided derivatives, see docs/architecture.md): sums may differ by that much times
the outline length, hence ``VIS_TOL``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _raster_scenes import fill_path, poly_points, scene

import svgshade
from svgshade.scene import Path, Stroke

VIS_TOL = 0.02


def _rect(x0, y0, x1, y1, color, **kw):
    return fill_path(poly_points([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), color, **kw)


def test_layered_scene_ids_and_visible_coverage():
    bottom = _rect(0, 0, 20, 20, [1, 0, 0, 1])
    middle = _rect(10, 10, 30, 30, [0, 1, 0, 0.3])  # alpha does not matter to ids/visibility
    hidden = Path(points=poly_points([[40, 40], [44, 40], [44, 44]]), segments=[3], closed=[True], fill=None)
    top = _rect(15, 5, 25, 15, [0, 0, 1, 1])
    top.stroke = Stroke(color=torch.tensor([0, 0, 0, 1.0], dtype=torch.float64),
                        width=torch.tensor(2.0, dtype=torch.float64))
    sc = scene([bottom, middle, hidden, top], 48, 40)
    ids, vis = svgshade.render_ids(sc, 48, 40, backend="reference")
    assert ids.shape == (40, 48) and ids.dtype == np.int64
    want = np.full((40, 48), -1)
    want[0:20, 0:20] = 0
    want[10:30, 10:30] = 1
    want[4:16, 14:26] = 3  # fill 15..25 × 5..15 plus a stroke of half-width 1 around it
    np.testing.assert_array_equal(ids, want)
    # Visible coverage: Σ cov_k Π_{j above} (1 − cov_j), from each item rendered alone.
    def cov(p):
        q = Path(points=p.points, segments=p.segments, closed=p.closed, fill=None if p.fill is None else
                 torch.tensor([1, 1, 1, 1.0], dtype=torch.float64), stroke=p.stroke)
        return svgshade.render(scene([q], 48, 40), 48, 40, backend="reference")[..., 3].detach().numpy()

    stroke_only = Path(points=top.points, segments=top.segments, closed=top.closed, fill=None,
                       stroke=top.stroke)
    fill_only = Path(points=top.points, segments=top.segments, closed=top.closed, fill=top.fill)
    c_bottom, c_middle, c_tf, c_ts = cov(bottom), cov(middle), cov(fill_only), cov(stroke_only)
    assert vis[2] == 0
    assert vis[3] == pytest.approx(float((c_tf * (1 - c_ts) + c_ts).sum()), abs=VIS_TOL)
    assert vis[1] == pytest.approx(float((c_middle * (1 - c_tf) * (1 - c_ts)).sum()), abs=VIS_TOL)
    below_top = (1 - c_middle) * (1 - c_tf) * (1 - c_ts)
    assert vis[0] == pytest.approx(float((c_bottom * below_top).sum()), abs=VIS_TOL)


def test_pixel_aligned_layers_have_exact_visible_areas():
    sc = scene([_rect(0, 0, 20, 20, [1, 0, 0, 1]), _rect(10, 10, 30, 30, [0, 1, 0, 0.3]),
                _rect(14, 4, 26, 16, [0, 0, 1, 1])], 48, 40)
    ids, vis = svgshade.render_ids(sc, 48, 40, backend="reference")
    np.testing.assert_allclose(vis, [400 - 100 - 6 * 6, 400 - 12 * 6, 144], atol=VIS_TOL)
    assert (ids == 2).sum() == 144 and (ids == 1).sum() == 400 - 72 and (ids == 0).sum() == 400 - 136


def test_half_covered_pixels_need_more_than_half():
    sc = scene([_rect(2.5, 2.5, 6.5, 6.6, [1, 1, 1, 1])], 10, 10)
    ids, vis = svgshade.render_ids(sc, 10, 10, backend="reference")
    cov = svgshade.render(sc, 10, 10, backend="reference")[..., 3].detach().numpy()
    np.testing.assert_array_equal(ids == 0, cov > 0.5)
    assert (ids == 0).sum() == 3 * 4  # columns 3..5 full, rows 3..6 (row 6 has 0.6)
    assert vis[0] == pytest.approx(4 * 4.1, abs=VIS_TOL)


def test_visible_coverage_of_partial_overlap_multiplies_transmittance():
    a = _rect(0.5, 0.5, 8.5, 8.5, [1, 0, 0, 1])
    b = _rect(4.25, 0, 12, 12.5, [0, 0, 1, 1])
    sc = scene([a, b], 16, 16)
    _, vis = svgshade.render_ids(sc, 16, 16, backend="reference")
    cov_a = svgshade.render(scene([a], 16, 16), 16, 16, backend="reference")[..., 3].detach().numpy()
    cov_b = svgshade.render(scene([b], 16, 16), 16, 16, backend="reference")[..., 3].detach().numpy()
    assert vis[0] == pytest.approx(float((cov_a * (1 - cov_b)).sum()), abs=VIS_TOL)
    assert vis[1] == pytest.approx(float(cov_b.sum()), abs=VIS_TOL)
