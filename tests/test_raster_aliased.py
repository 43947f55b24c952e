"""shape-rendering crispEdges / optimizeSpeed: items drawn without anti-aliasing (ITEM_ALIASED).

The fine stage sets coverage to 1 where the exact area coverage reaches 1/2, else 0: for an edge
straight across a pixel that is exactly centre sampling (a line through a square's centre halves
it), which is how resvg's aliased fill draws. Checked against centre sampling computed here, and
against resvg's references where ../shared/data/resvg-suite is present.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _raster_scenes import fill_path, poly_points, scene
from _suite import assert_suite_test_passes

import svgshade
from svgshade.errors import RenderError
from svgshade.raster import contract, gl

TRI = [(5.3, 4.7), (40.6, 9.2), (17.8, 37.4)]


def _backends() -> list[str]:
    try:
        gl.context()
        return ["reference", "shader"]
    except RenderError:
        return ["reference"]


def _inside(pts: list[tuple[float, float]], x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Centre sampling of a convex counter-clockwise-or-clockwise polygon (all edge sides agree)."""
    p = np.asarray(pts)
    q = np.roll(p, -1, axis=0)
    side = [(b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) for a, b in zip(p, q, strict=True)]
    s = np.stack(side)
    return (s >= 0).all(0) | (s <= 0).all(0)


@pytest.mark.parametrize("backend", _backends())
@pytest.mark.parametrize("value", ["crispEdges", "optimizeSpeed"])
def test_aliased_fill_is_centre_sampling(backend: str, value: str) -> None:
    w = h = 44
    tri = fill_path(poly_points(TRI, dtype=torch.float32), (0.1, 0.6, 0.2, 1.0),
                    attrs={"shape-rendering": value})
    img = svgshade.render(scene([tri], w, h), w, h, backend=backend).detach().numpy()
    alpha = img[..., 3]
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    want = _inside(TRI, xx, yy)
    # pixels holding a vertex (the edge is not straight across them) may differ
    near_vertex = np.zeros((h, w), bool)
    for vx, vy in TRI:
        near_vertex[int(vy) - 1:int(vy) + 2, int(vx) - 1:int(vx) + 2] = True
    assert set(np.unique(np.round(alpha, 5))) <= {0.0, 1.0}
    np.testing.assert_array_equal(alpha[~near_vertex] > 0.5, want[~near_vertex])
    # the same triangle anti-aliased has partial pixels along every edge
    aa = fill_path(poly_points(TRI, dtype=torch.float32), (0.1, 0.6, 0.2, 1.0))
    a2 = svgshade.render(scene([aa], w, h), w, h, backend=backend).detach().numpy()[..., 3]
    assert ((a2 > 0.02) & (a2 < 0.98)).sum() > 60
    assert abs(a2.sum() - alpha.sum()) < 0.05 * a2.sum()  # same area, to sampling error


def test_aliased_gradient_is_the_anti_aliased_slope() -> None:
    """Forward only: the backward takes the anti-aliased coverage's slope (straight-through), so
    an aliased shape still gets finite, non-zero point gradients of the same sign."""
    grads = []
    for attrs in ({"shape-rendering": "crispEdges"}, {}):
        pts = poly_points(TRI, dtype=torch.float64).requires_grad_()
        p = fill_path(pts, (0.1, 0.6, 0.2, 1.0), attrs=attrs)
        svgshade.render(scene([p], 44, 44), 44, 44, backend="reference")[..., 3].sum().backward()
        grads.append(pts.grad.clone())
    assert torch.isfinite(grads[0]).all() and grads[0].abs().sum() > 0
    assert torch.sign(grads[0]).eq(torch.sign(grads[1])).float().mean() > 0.8


def test_shape_rendering_is_inherited_and_read_by_pack() -> None:
    src = b"""<svg xmlns="http://www.w3.org/2000/svg" width="40" height="40">
      <g shape-rendering="optimizeSpeed"><rect width="10" height="10"/>
        <rect x="20" width="10" height="10" shape-rendering="geometricPrecision"/>
        <rect y="20" width="10" height="10" style="shape-rendering: auto"/></g>
      <rect x="20" y="20" width="10" height="10" shape-rendering="crispEdges"/></svg>"""
    sc = svgshade.load_svg(src)
    assert [contract.aliased(p) for p in sc.paths] == [True, False, False, True]
    from svgshade.raster import pack

    items = pack(sc, 40, 40)["items"].numpy()
    assert ((items[:, 2] & contract.ITEM_ALIASED) != 0).tolist() == [True, False, False, True]


@pytest.mark.parametrize("name", ["painting/shape-rendering/crispEdges-on-circle",
                                  "painting/shape-rendering/optimizeSpeed-on-circle",
                                  "painting/shape-rendering/inheritance",
                                  "painting/shape-rendering/on-horizontal-line"])
def test_against_resvg_reference(name: str) -> None:
    assert_suite_test_passes(name)
