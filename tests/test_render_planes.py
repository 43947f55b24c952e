"""``render_planes`` (the optimization loop's render) against ``to_rgb(render(...))``: the same
bits forward and backward, on both backends, with semi-transparent and layered scenes."""

from __future__ import annotations

import contextlib

import pytest
import torch
from _raster_scenes import fill_path, poly_points, scene

import svgshade
from svgshade.errors import RenderError
from svgshade.images import to_rgb
from svgshade.raster.render import render_planes
from svgshade.scene import Layer


def _scene(dtype: torch.dtype, layered: bool = False) -> svgshade.Scene:
    a = fill_path(poly_points([[2, 2], [20, 3], [18, 19], [3, 17]]), [1, 0.2, 0, 0.5])
    b = fill_path(poly_points([[8, 6], [23, 7.5], [22, 22], [7, 21]]), [0, 0.3, 1, 0.8])
    c = fill_path(poly_points([[0.5, 12], [12, 0.5], [23.5, 12], [12, 23.5]]), [0.2, 0.9, 0.1, 1.0])
    sc = scene([c, a, b], 24, 24)
    for p in sc.paths:
        p.points = p.points.to(dtype).requires_grad_(True)
        p.fill = p.fill.to(dtype).requires_grad_(True)
    if layered:  # a and b as a group at 0.7 opacity (they overlap: not foldable into the alphas)
        sc.layers = [Layer(1, 3, opacity=0.7)]
    return sc


@pytest.mark.parametrize("backend, dtype", [("shader", torch.float32), ("reference", torch.float32),
                                            ("reference", torch.float64)])
@pytest.mark.parametrize("background", [(1.0, 1.0, 1.0), (0.3, 0.7, 0.11)])
@pytest.mark.parametrize("layered", [False, True])
def test_render_planes_is_to_rgb_of_render_bit_for_bit(backend: str, dtype: torch.dtype,
                                                       background: tuple[float, ...], layered: bool) -> None:
    g = torch.Generator().manual_seed(0)
    weights = torch.randn(1, 3, 24, 24, generator=g)
    out, grads = [], []
    # The loop's own setting: with float atomics two backwards of one scene differ in the last bit
    # whichever function renders (1 run in 3 here), so bits are compared under the fixed-order sum.
    fixed: contextlib.AbstractContextManager[None] = contextlib.nullcontext()
    if backend == "shader":
        from svgshade.raster import gl

        fixed = gl.reproducible()
    with fixed:
        for planes in (False, True):
            sc = _scene(dtype, layered)
            assert bool(sc.layers) == layered
            img = (render_planes(sc, 24, 24, background, backend) if planes else
                   to_rgb(svgshade.render(sc, 24, 24, background=background, backend=backend), background))
            (img * weights).sum().backward()
            out.append(img.detach())
            grads.append([t.grad for p in sc.paths for t in (p.points, p.fill)])
    assert out[1].shape == (1, 3, 24, 24) and out[1].dtype == torch.float32
    assert torch.equal(out[0], out[1])
    assert all(a is not None and torch.equal(a, b) for a, b in zip(grads[0], grads[1], strict=True))
    assert any(float(a.abs().max()) > 0 for a in grads[0])  # the comparison saw real gradients


def test_render_planes_needs_an_opaque_background() -> None:
    with pytest.raises(RenderError):
        render_planes(_scene(torch.float32), 24, 24, (1.0, 1.0, 1.0, 0.5), "reference")
    with pytest.raises(RenderError):
        render_planes(_scene(torch.float32), 24, 24, None, "reference")
