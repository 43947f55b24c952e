"""The drop-in's one-pass colour + coverage render (``svgshade.pydiffvg.coverage``) on both
backends: the numpy twin and the shaders agree on diffvg's colour convention and its gradients,
and the convention holds (RGB = P_rgb / A · C with C the opaque-white coverage)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from svgshade import pydiffvg
from svgshade.errors import RenderError
from svgshade.pydiffvg import render_pytorch
from svgshade.raster import gl


def _scene():
    torch.manual_seed(5)
    shapes, groups = [], []
    for k in range(3):
        pts = (torch.rand(4, 2) * 40 - 4).requires_grad_(True)
        shapes.append(pydiffvg.Path(torch.tensor([2]), pts, False, stroke_width=torch.tensor(1.5 + k)))
        groups.append(pydiffvg.ShapeGroup(torch.tensor([k]), None,
                                          stroke_color=torch.tensor([0.9, 0.3 * k, 0.2, 0.4 + 0.2 * k])))
    circle = pydiffvg.Circle(torch.tensor(9.0, requires_grad=True), torch.tensor([18.0, 15.0]))
    shapes.append(circle)
    groups.append(pydiffvg.ShapeGroup(torch.tensor([3]), torch.tensor([0.1, 0.8, 0.4, 0.7])))
    return shapes, groups


def _render(backend: str, monkeypatch):
    monkeypatch.setattr(render_pytorch, "backend", backend)
    shapes, groups = _scene()
    args = pydiffvg.RenderFunction.serialize_scene(36, 32, shapes, groups)
    img = pydiffvg.RenderFunction.apply(36, 32, 2, 2, 0, None, *args)
    target = torch.rand(img.shape, generator=torch.Generator().manual_seed(2))
    ((img - target) ** 2).sum().backward()
    grads = [s.points.grad for s in shapes[:3]] + [shapes[3].radius.grad.reshape(1)]
    return img.detach().numpy(), torch.cat([g.reshape(-1) for g in grads]).numpy()


def test_reference_and_shader_agree(monkeypatch):
    try:
        gl.context()
    except RenderError:
        pytest.skip("no OpenGL 4.3 context (EGL) here")
    img_r, g_r = _render("reference", monkeypatch)
    img_s, g_s = _render("shader", monkeypatch)
    np.testing.assert_allclose(img_s, img_r, atol=2e-4)
    assert np.abs(g_r).max() > 1e-2
    assert np.linalg.norm(g_s - g_r) / np.linalg.norm(g_r) < 1e-3


def test_convention_on_the_twin(monkeypatch):
    """Where one translucent stroke alone covers a pixel partly, RGB is its colour times the
    covered fraction and alpha its alpha times it (diffvg's straight-sample average)."""
    monkeypatch.setattr(render_pytorch, "backend", "reference")
    pts = torch.tensor([[4.0, 10.3], [12.0, 10.3], [20.0, 10.3], [28.0, 10.3]])
    path = pydiffvg.Path(torch.tensor([2]), pts, False, stroke_width=torch.tensor(1.0))
    grp = pydiffvg.ShapeGroup(torch.tensor([0]), None, stroke_color=torch.tensor([0.8, 0.4, 0.2, 0.5]))
    args = pydiffvg.RenderFunction.serialize_scene(32, 20, [path], [grp])
    img = pydiffvg.RenderFunction.apply(32, 20, 2, 2, 0, None, *args).numpy()
    col = img[:, 16]  # a column in the middle of the stroke, rows 8-12 partly covered
    part = (col[:, 3] > 0.01) & (col[:, 3] < 0.49)
    assert part.any() and (col[:, 3] > 0.49).any()
    cov = col[part, 3] / 0.5
    np.testing.assert_allclose(col[part, :3], np.array([0.8, 0.4, 0.2]) * cov[:, None], atol=1e-5)
