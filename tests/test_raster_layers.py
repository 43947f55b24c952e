"""Layers (group opacity, masks, blend modes, isolation) drawn by ``raster/composite.py``.

Forward: against composites done by hand here of separately rendered single-path images, and
against the W3C Compositing 1 formulas evaluated per pixel in plain Python on flat squares.
Gradients: central finite differences of the float64 reference backend (as
test_render_gradients.py: an entry counts only where the one-sided differences agree) for the
layer opacity, a mask's path points, a path under a mask and a blend mode. The shader backend
against the reference backend, forward and backward.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _fd import central_differences
from _raster_scenes import circle_points, fill_path, poly_points, rect_path, scene

import svgshade
from svgshade.raster.forward import render_array
from svgshade.scene import BLEND_MODES, Layer, Mask

S = 32


def _premult(sc, backend="reference", size=S):
    """The premultiplied render, undone from ``render``'s straight output."""
    img = svgshade.render(sc, size, size, backend=backend).detach().numpy().astype(np.float64)
    return np.concatenate([img[..., :3] * img[..., 3:], img[..., 3:]], -1)


def _over(src, dst):
    return src + (1 - src[..., 3:]) * dst


def _two_rects(dtype=torch.float64):
    a = fill_path(poly_points([(4, 4), (20, 4), (20, 20), (4, 20)], dtype), [1.0, 0.0, 0.0, 1.0])
    b = fill_path(poly_points([(12, 12), (28, 12), (28, 28), (12, 28)], dtype), [0.0, 0.2, 1.0, 0.8])
    return a, b


# -- forward ------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["reference", "shader"])
def test_group_opacity_fades_the_composite_not_each_child(backend):
    a, b = _two_rects()
    under = rect_path(0, 0, S, S, (0.0, 1.0, 0.0))
    sc = scene([under, a, b], S, S)
    sc.layers = [Layer(1, 3, opacity=0.5)]
    got = _premult(sc, backend)
    pu, pa, pb = (_premult(scene([p], S, S), backend) for p in (under, a, b))
    want = _over(0.5 * _over(pb, pa), pu)
    assert np.abs(got - want).max() < 2e-6
    folded = _over(0.5 * pb, _over(0.5 * pa, pu))  # the old approximation differs where they overlap
    assert np.abs(got - folded)[16, 16].max() > 0.05


def _w3c_blend(mode, cb, cs):
    """B(Cb, Cs) per pixel, written from the spec's pseudo-code (scalar Python)."""
    def lum(c):
        return 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2]

    def clip_color(c):
        lu, n, x = lum(c), min(c), max(c)
        if n < 0:
            c = [lu + (v - lu) * lu / (lu - n) for v in c]
        if x > 1:
            c = [lu + (v - lu) * (1 - lu) / (x - lu) for v in c]
        return c

    def set_lum(c, lu):
        d = lu - lum(c)
        return clip_color([v + d for v in c])

    def sat(c):
        return max(c) - min(c)

    def set_sat(c, s):
        order = sorted(range(3), key=lambda i: c[i])
        out = [0.0, 0.0, 0.0]
        lo, mid, hi = order
        if c[hi] > c[lo]:
            out[mid] = (c[mid] - c[lo]) * s / (c[hi] - c[lo])
            out[hi] = s
        return out

    if mode == "hue":
        return set_lum(set_sat(cs, sat(cb)), lum(cb))
    if mode == "saturation":
        return set_lum(set_sat(cb, sat(cs)), lum(cb))
    if mode == "color":
        return set_lum(cs, lum(cb))
    if mode == "luminosity":
        return set_lum(cb, lum(cs))

    def one(b, s):
        if mode == "normal":
            return s
        if mode == "multiply":
            return b * s
        if mode == "screen":
            return b + s - b * s
        if mode == "overlay":
            return one_hard(s, b)
        if mode == "darken":
            return min(b, s)
        if mode == "lighten":
            return max(b, s)
        if mode == "color-dodge":
            return 0.0 if b == 0 else 1.0 if s >= 1 else min(1.0, b / (1 - s))
        if mode == "color-burn":
            return 1.0 if b == 1 else 0.0 if s <= 0 else 1 - min(1.0, (1 - b) / s)
        if mode == "hard-light":
            return one_hard(b, s)
        if mode == "soft-light":
            if s <= 0.5:
                return b - (1 - 2 * s) * b * (1 - b)
            d = ((16 * b - 12) * b + 4) * b if b <= 0.25 else b ** 0.5
            return b + (2 * s - 1) * (d - b)
        if mode == "difference":
            return abs(b - s)
        if mode == "exclusion":
            return b + s - 2 * b * s
        raise AssertionError(mode)

    def one_hard(b, s):
        return b * 2 * s if s <= 0.5 else b + (2 * s - 1) - b * (2 * s - 1)

    return [one(b, s) for b, s in zip(cb, cs, strict=True)]


@pytest.mark.parametrize("mode", BLEND_MODES)
def test_blend_modes_match_the_spec_on_flat_squares(mode):
    cb, ab = [0.2, 0.7, 0.4], 0.9
    cs, a_s = [0.9, 0.3, 0.6], 0.7
    back = rect_path(2, 2, 20, 20, [*cb, ab])
    top = rect_path(10, 10, 20, 20, [*cs, a_s])
    sc = scene([back, top], S, S)
    sc.layers = [Layer(1, 2, blend=mode)]
    got = _premult(sc)
    b = _w3c_blend(mode, cb, cs)
    want_rgb = [(1 - ab) * a_s * s + (1 - a_s) * ab * c + a_s * ab * x
                for s, c, x in zip(cs, cb, b, strict=True)]
    want = np.array([*want_rgb, a_s + ab - a_s * ab])
    assert np.abs(got[15, 15] - want).max() < 1e-6, (got[15, 15], want)
    assert np.abs(got[25, 25] - np.array([*(a_s * np.array(cs)), a_s])).max() < 1e-6  # no backdrop
    assert np.abs(got[5, 5] - np.array([*(ab * np.array(cb)), ab])).max() < 1e-6  # no source


def test_a_blend_inside_an_isolated_group_sees_only_the_group():
    red = rect_path(0, 0, S, S, (1.0, 0.0, 0.0))
    blue = rect_path(8, 8, 16, 16, (0.0, 0.0, 1.0))
    sc = scene([red, blue], S, S)
    sc.layers = [Layer(1, 2, blend="multiply")]
    assert np.abs(_premult(sc)[16, 16] - [0, 0, 0, 1]).max() < 1e-6  # red × blue = black
    sc.layers = [Layer(1, 2, isolate=True), Layer(1, 2, blend="multiply")]
    assert np.abs(_premult(sc)[16, 16] - [0, 0, 1, 1]).max() < 1e-6  # nothing below it in the group


@pytest.mark.parametrize("kind", ["luminance", "alpha"])
def test_mask_coverage_luminance_alpha_and_region(kind):
    mc = [0.5, 0.25, 1.0, 0.8]
    mask = Mask(paths=[rect_path(0, 0, 16, S, mc)], kind=kind, region=(0, 0, S, 24))
    green = rect_path(4, 4, 24, 24, (0.0, 0.5, 0.0))
    sc = scene([green], S, S)
    sc.layers = [Layer(0, 1, mask=mask)]
    got = _premult(sc)
    m = mc[3] if kind == "alpha" else (0.2125 * mc[0] + 0.7154 * mc[1] + 0.0721 * mc[2]) * mc[3]
    assert np.abs(got[10, 10] - m * np.array([0, 0.5, 0, 1])).max() < 1e-6
    assert np.abs(got[10, 20]).max() < 1e-7  # right of the mask content
    assert np.abs(got[26, 10]).max() < 1e-7  # below the region


def test_mask_of_a_mask_multiplies():
    inner = Mask(paths=[rect_path(0, 0, S, 16, (1.0, 1.0, 1.0))])
    outer = Mask(paths=[rect_path(0, 0, 16, S, (0.5, 0.5, 0.5))], mask=inner)
    sc = scene([rect_path(0, 0, S, S, (1.0, 1.0, 1.0))], S, S)
    sc.layers = [Layer(0, 1, mask=outer, opacity=0.5)]
    got = _premult(sc)
    assert np.abs(got[8, 8] - 0.25).max() < 1e-6  # gray 0.5 luminance × inner 1 × opacity 0.5
    assert np.abs(got[24, 8]).max() < 1e-7 and np.abs(got[8, 24]).max() < 1e-7


def test_render_array_equals_render_with_layers():
    a, b = _two_rects(torch.float32)
    mask = Mask(paths=[fill_path(circle_points(16, 16, 12, torch.float32), [1.0, 1.0, 1.0, 1.0])])
    sc = scene([rect_path(0, 0, S, S, (0.9, 0.9, 0.2)), a, b], S, S)
    sc.layers = [Layer(1, 3, opacity=0.7, mask=mask), Layer(2, 3, blend="hue")]
    for backend in ("reference", "shader"):
        want = svgshade.render(sc, S, S, backend=backend, background="white").numpy()
        got = render_array(sc, S, S, backend=backend, background="white")
        assert np.abs(got - want).max() < 1e-6


def test_flatten_layers_folds_opacity_and_is_exact_without_overlap():
    a = rect_path(2, 2, 10, 10, (1.0, 0.0, 0.0))
    b = rect_path(18, 18, 10, 10, (0.0, 0.0, 1.0))
    sc = scene([a, b], S, S)
    sc.layers = [Layer(0, 2, opacity=0.4)]
    flat = sc.flatten_layers()
    assert flat.layers == [] and sc.layers and float(flat.paths[0].fill[3]) == pytest.approx(0.4)
    assert float(sc.paths[0].fill[3]) == 1.0  # the original is untouched
    assert np.abs(_premult(flat) - _premult(sc)).max() < 1e-6


def test_clone_copies_layers_and_mask_tensors():
    mpath = rect_path(0, 0, 8, 8, (1.0, 1.0, 1.0))
    sc = scene([rect_path(0, 0, 8, 8, (1.0, 0.0, 0.0))], S, S)
    sc.layers = [Layer(0, 1, opacity=torch.tensor(0.5, requires_grad=True), mask=Mask(paths=[mpath]))]
    c = sc.clone()
    assert c.layers[0] is not sc.layers[0] and not c.layers[0].opacity.requires_grad
    assert c.layers[0].mask.paths[0].points is not mpath.points
    assert torch.equal(c.layers[0].mask.paths[0].points, mpath.points)


# -- gradients ----------------------------------------------------------------------------------
EPS = 1e-5


def _fd_check(sc, params, seed, n=4):
    """Autograd of Σ render·w against central differences; ``params`` are float64 leaves."""
    rng = np.random.default_rng(seed)
    weight = torch.from_numpy(rng.uniform(-1, 1, (S, S, 4)))

    def loss():
        return (svgshade.render(sc, S, S, background="white", backend="reference") * weight).sum()

    checked, skipped, _ = central_differences(loss, params, rng, n, EPS, 1e-3, require_effect=True)
    assert checked >= 1 and skipped <= 0.25 * (checked + skipped), (checked, skipped)


def _leaf(t):
    return t.detach().to(torch.float64).requires_grad_()


def _curvy(cx, cy, r, color):
    p = fill_path(circle_points(cx, cy, r), color)
    p.points = _leaf(p.points + torch.from_numpy(np.random.default_rng(3).uniform(-1, 1, p.points.shape)))
    p.fill = _leaf(p.fill)
    return p


def test_gradient_of_group_opacity_and_points_inside():
    a, b = _curvy(12, 12, 8, [1.0, 0.0, 0.0, 1.0]), _curvy(19, 19, 8, [0.0, 0.3, 1.0, 0.9])
    op = torch.tensor(0.6, dtype=torch.float64, requires_grad=True)
    sc = scene([a, b], S, S)
    sc.layers = [Layer(0, 2, opacity=op)]
    _fd_check(sc, [("opacity", op), ("a.points", a.points), ("b.points", b.points), ("b.fill", b.fill)], 0)


def test_gradient_of_a_mask_path_and_a_path_under_the_mask():
    m = _curvy(16, 16, 10, [0.8, 0.6, 0.3, 0.9])
    under = _curvy(14, 17, 9, [0.1, 0.7, 0.2, 1.0])
    sc = scene([rect_path(0, 0, S, S, (0.2, 0.2, 0.8)), under], S, S)
    for p in sc.paths[:1]:
        p.points, p.fill = p.points.to(torch.float64), p.fill.to(torch.float64)
    sc.layers = [Layer(1, 2, mask=Mask(paths=[m], region=(3, 2, 26, 27)))]
    _fd_check(sc, [("mask.points", m.points), ("mask.fill", m.fill), ("under.points", under.points)], 1)


@pytest.mark.parametrize("mode", ["soft-light", "color"])
def test_gradient_through_a_blend_mode(mode):
    back = _curvy(13, 13, 9, [0.3, 0.8, 0.5, 0.9])
    top = _curvy(18, 18, 9, [0.9, 0.2, 0.6, 0.7])
    sc = scene([back, top], S, S)
    sc.layers = [Layer(1, 2, blend=mode)]
    _fd_check(sc, [("top.points", top.points), ("top.fill", top.fill), ("back.fill", back.fill)], 2)


def test_shader_matches_reference_through_layers():
    def build():
        a, b = _curvy(12, 12, 8, [1.0, 0.0, 0.0, 1.0]), _curvy(19, 19, 8, [0.0, 0.3, 1.0, 0.9])
        m = _curvy(16, 16, 11, [1.0, 1.0, 1.0, 1.0])
        for p in (a, b, m):
            p.points = p.points.detach().float().requires_grad_()
            p.fill = p.fill.detach().float()
        sc = scene([a, b], S, S)
        sc.layers = [Layer(0, 2, opacity=0.8, mask=Mask(paths=[m])), Layer(1, 2, blend="screen")]
        return sc, [a.points, b.points, m.points]

    w = torch.from_numpy(np.random.default_rng(5).uniform(-1, 1, (S, S, 4))).float()
    out = {}
    for backend in ("reference", "shader"):
        sc, params = build()
        img = svgshade.render(sc, S, S, background="white", backend=backend)
        (img * w).sum().backward()
        out[backend] = (img.detach().numpy(), [p.grad.numpy() for p in params])
    assert np.abs(out["shader"][0] - out["reference"][0]).max() < 1e-5
    for gs, gr in zip(out["shader"][1], out["reference"][1], strict=True):
        err = np.linalg.norm(gs - gr) / np.linalg.norm(gr)
        assert err < 1e-3, err


def test_render_batch_and_premultiplied_draw_layers():
    from svgshade.raster.batch import premultiplied, render_batch

    a, b = _two_rects(torch.float32)
    sc = scene([a, b], S, S)
    sc.layers = [Layer(0, 2, opacity=0.5)]
    plain = scene([rect_path(2, 2, 9, 9, (0.0, 1.0, 0.0))], S, S)
    want = svgshade.render(sc, S, S, backend="reference")
    got = render_batch([plain, sc], S, S, backend="reference")
    assert torch.allclose(got[1], want, atol=1e-6)
    assert torch.allclose(got[0], svgshade.render(plain, S, S, backend="reference"), atol=1e-6)
    assert np.abs(premultiplied(sc, S, S, "reference").numpy() - _premult(sc)).max() < 1e-6
