"""The fine stage's blend stack (layer markers in the item list, ``layer_items.py``) against
``composite.py``'s separate passes, its reference: the shader and the numpy twin, on random
layered scenes (nested layers, every blend mode, luminance and alpha masks with regions, masks
of masks, layers inside masks) and on hand-made ones; plus the shader against the twin stage by
stage, and the item lists of scenes without layers unchanged."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _fd import central_differences
from _raster_scenes import circle_points, fill_path, random_layered_scene, random_scene, rect_path, scene

import svgshade
from svgshade.raster import forward
from svgshade.raster import render as render_mod
from svgshade.raster.composite import NumpyOps, composite
from svgshade.raster.contract import BLEND_MODES, LAYER_DEPTH_MAX
from svgshade.raster.gl_frame import tile_item_lists
from svgshade.raster.layer_items import flatten, layer_tile_lists
from svgshade.scene import BLEND_MODES as SCENE_BLEND_MODES
from svgshade.scene import Gradient, GradientStop, Layer, Mask

S = 48


def _layered(seed: int, n: int = 9, size: int = S):
    return random_layered_scene(seed, n, size, BLEND_MODES)


def _composite(sc, backend: str) -> np.ndarray:
    def draw(paths):
        return forward._premult(type(sc)(sc.canvas, paths), S, S, backend)

    return np.asarray(composite(sc, S, S, draw, NumpyOps(np.float32)))


def _stack(sc, backend: str) -> np.ndarray:
    flat = flatten(sc)
    assert flat is not None
    return forward._premult(flat[0], S, S, backend, flat[1])


def test_blend_codes_are_the_scenes():
    assert tuple(BLEND_MODES) == tuple(SCENE_BLEND_MODES)


@pytest.mark.parametrize("seed", range(6))
def test_stack_equals_composite_on_random_layered_scenes(seed):
    sc = _layered(seed)
    ref = _composite(sc, "reference")
    twin = _stack(sc, "reference")
    shader = _stack(sc, "shader")
    assert np.abs(ref).max() > 0.1
    assert np.abs(twin - ref).max() < 2e-5
    assert np.abs(shader - _composite(sc, "shader")).max() < 2e-5
    assert np.abs(shader - twin).max() < 2e-5


@pytest.mark.parametrize("mode", BLEND_MODES)
def test_every_blend_mode_on_the_stack(mode):
    base = [rect_path(0, 0, S, 30, (0.2, 0.7, 0.4)), rect_path(0, 18, S, 30, (0.9, 0.3, 0.1, 0.6))]
    a = fill_path(circle_points(20, 20, 14), [1.0, 0.1, 0.6, 0.8])
    b = fill_path(circle_points(30, 28, 12), [0.1, 0.4, 1.0, 0.7])
    sc = scene([*base, a, b], S, S)
    sc.layers = [Layer(2, 4, opacity=0.8, blend=mode), Layer(3, 4, blend="multiply")]
    ref = _composite(sc, "reference")
    assert np.abs(_stack(sc, "reference") - ref).max() < 2e-5
    assert np.abs(_stack(sc, "shader") - ref).max() < 2e-5
    # and the layer did something: the folded render differs
    sc.layers = []
    assert np.abs(forward.premult_array(sc, S, S, "shader") - ref).max() > 0.02


def test_render_array_takes_the_stack_on_the_shader_backend(monkeypatch):
    sc = _layered(11)
    got = forward.premult_array(sc, S, S, "shader")
    monkeypatch.setattr(forward, "LAYER_STACK", False)
    calls = []
    real = forward._premult

    def spy(*a, **k):
        calls.append(k.get("markers") or (a[4] if len(a) > 4 else None))
        return real(*a, **k)

    monkeypatch.setattr(forward, "_premult", spy)
    want = forward.premult_array(sc, S, S, "shader")
    assert calls and all(c is None for c in calls)  # composite's passes: no markers
    assert np.abs(got - want).max() < 2e-5


def test_a_mask_outside_its_layer_draws_nothing_there():
    # the mask's content reaches tiles the layer does not: those tiles keep the backdrop exactly
    under = rect_path(0, 0, S, S, (0.3, 0.3, 0.9))
    inner = rect_path(2, 2, 10, 10, (1.0, 0.0, 0.0))
    sc = scene([under, inner], S, S)
    sc.layers = [Layer(1, 2, mask=Mask(paths=[rect_path(0, 0, S, S, (1.0, 1.0, 1.0))], kind="luminance"))]
    got = _stack(sc, "shader")
    flat_under = forward.premult_array(scene([under], S, S), S, S, "shader")
    assert np.array_equal(got[16:, 16:], flat_under[16:, 16:])
    assert np.abs(got - _composite(sc, "reference")).max() < 2e-5


def test_too_deep_or_with_images_stays_on_composite():
    paths = [rect_path(4, 4, 20, 20, (1.0, 0.0, 0.0))]
    sc = scene(paths, S, S)
    sc.layers = [Layer(0, 1, opacity=0.9) for _ in range(LAYER_DEPTH_MAX + 1)]
    assert flatten(sc) is None
    sc.layers = sc.layers[:LAYER_DEPTH_MAX]
    flat = flatten(sc)
    assert flat is not None
    assert np.abs(_stack(sc, "shader") - _composite(sc, "reference")).max() < 2e-5


def test_item_lists_without_layers_are_unchanged():
    from svgshade.raster.binning import binning
    from svgshade.raster.tessellate import tessellate

    sc = random_scene(3, 12, S, strokes=False, dtype=torch.float32)
    pk = forward.pack_arrays(sc, S, S)
    tess = tessellate(pk["cubics"], pk["seg_flags"], S, S)
    b = binning(tess["lines"], tess["line_seg"], tess["line_flags"], pk["seg_item"], pk["items"],
                pk["item_width"], S, S)
    args = (b["item_bbox"], b["item_tile_offset"], len(b["tile_start"]) - 1, 3, 3)
    s0, p0 = tile_item_lists(*args)
    s1, p1 = layer_tile_lists(pk["items"], *args)
    assert np.array_equal(s0, s1) and np.array_equal(p0, p1)


def test_fine_stage_shader_equals_twin_with_markers():
    from _stages import layered_stages

    from svgshade.raster.fine import fine
    from svgshade.raster.forward import get_backend

    pk, tess, b = layered_stages(_layered(5), S)
    args = (b, tess["lines"], tess["line_flags"], pk["items"], pk["item_color"], pk["item_width"],
            pk["paints"], S, S)
    twin = fine(*args)
    gpu = get_backend("shader").fine(*args)
    assert np.abs(twin).max() > 0.1
    assert np.abs(np.asarray(gpu, np.float64) - twin).max() < 2e-5


# -- gradients through the stack (the twin's backward, render on the reference backend) ---------
def _leaf(t):
    return t.detach().to(torch.float64).requires_grad_()


def _curvy(cx, cy, r, color, seed):
    p = fill_path(circle_points(cx, cy, r), color)
    p.points = _leaf(p.points + torch.from_numpy(np.random.default_rng(seed).uniform(-1, 1, p.points.shape)))
    p.fill = _leaf(p.fill)
    return p


def _kind_scene(kind: str):
    """A float64 scene with one layer kind and the leaves it should move."""
    back = _curvy(20, 22, 14, [0.3, 0.8, 0.5, 0.9], 1)
    a = _curvy(18, 18, 10, [0.9, 0.2, 0.6, 0.7], 2)
    b = _curvy(28, 27, 11, [0.1, 0.3, 1.0, 0.8], 3)
    sc = scene([back, a, b], S, S)
    params = [("a.points", a.points), ("b.points", b.points), ("a.fill", a.fill)]
    if kind == "opacity":
        op = torch.tensor(0.6, dtype=torch.float64, requires_grad=True)
        sc.layers = [Layer(1, 3, opacity=op)]
        params.append(("opacity", op))
    elif kind == "paint":  # a gradient paint's coordinates and stop colour inside a faded layer
        coords = torch.tensor([8.0, 10.0, 36.0, 30.0], dtype=torch.float64, requires_grad=True)
        c0 = torch.tensor([0.9, 0.1, 0.2, 1.0], dtype=torch.float64, requires_grad=True)
        stops = [GradientStop(0.0, c0), GradientStop(1.0, (0.1, 0.2, 0.9, 0.8))]
        a.fill_paint = Gradient("linear", coords, stops)
        sc.layers = [Layer(1, 3, opacity=0.7, blend="overlay")]
        params = [("coords", coords), ("stop0", c0), ("b.points", b.points)]
    elif kind in BLEND_MODES:
        sc.layers = [Layer(1, 3, opacity=0.9, blend=kind), Layer(2, 3, isolate=True)]
        params.append(("back.fill", back.fill))
    else:  # masks: luminance with a region and a mask of its own, or alpha inside a layer
        m = _curvy(22, 20, 13, [0.8, 0.6, 0.3, 0.9], 4)
        mm = _curvy(24, 24, 15, [1.0, 1.0, 1.0, 0.8], 5)
        mask = Mask(paths=[m], kind=kind, region=(3.0, 2.0, 38.0, 40.0),
                    mask=Mask(paths=[mm], kind="alpha") if kind == "luminance" else None)
        if kind == "alpha":
            mask.paths = [m, mm]
            mask.layers = [Layer(1, 2, opacity=0.7, blend="multiply")]
        sc.layers = [Layer(1, 3, mask=mask), Layer(2, 3, blend="screen")]
        params += [("mask.points", m.points), ("mask.fill", m.fill), ("mask2.points", mm.points)]
    return sc, params


KINDS = ["opacity", "paint", "multiply", "soft-light", "color-dodge", "hue", "luminosity", "luminance",
         "alpha"]


@pytest.mark.parametrize("kind", KINDS)
def test_stack_backward_against_central_differences(kind):
    sc, params = _kind_scene(kind)
    rng = np.random.default_rng(KINDS.index(kind))
    weight = torch.from_numpy(rng.uniform(-1, 1, (S, S, 4)))

    def loss():
        return (svgshade.render(sc, S, S, background="white", backend="reference") * weight).sum()

    checked, skipped, names = central_differences(loss, params, rng, 4, 1e-5, 1e-3, require_effect=True)
    assert checked >= len(params) and skipped <= 0.25 * (checked + skipped), (checked, skipped)


@pytest.mark.parametrize("kind", KINDS)
def test_stack_backward_equals_composites(kind, monkeypatch):
    """The twin's backward through the stack against autograd through composite.py's passes."""
    def grads(stack: bool):
        monkeypatch.setattr(render_mod, "LAYER_STACK_GRAD", ("reference",) if stack else ())
        sc, params = _kind_scene(kind)
        w = torch.from_numpy(np.random.default_rng(9).uniform(-1, 1, (S, S, 4)))
        (svgshade.render(sc, S, S, backend="reference") * w).sum().backward()
        return [p.grad.numpy().copy() for _, p in params]

    for gs, gc in zip(grads(True), grads(False), strict=True):
        assert np.abs(gs - gc).max() <= 1e-9 * (np.abs(gc).max() + 1e-9)


def test_stack_equals_composite_on_the_suites_layer_tests():
    """Every layered file of resvg's masking, mix-blend-mode, opacity, style and group tests (where
    ../shared/data/resvg-suite is present): the shader's stack and the twin against composite."""
    from _suite import layered_suite_scenes

    n = 0
    for f, sc in layered_suite_scenes():
        n += 1
        ref = _composite(sc, "shader")
        assert np.abs(_stack(sc, "shader") - ref).max() < 2e-5, f.name
        assert np.abs(_stack(sc, "reference") - _composite(sc, "reference")).max() < 2e-5, f.name
    assert n >= 20, n


def test_a_layered_tile_too_dense_for_llvmpipe_falls_back_to_the_twins_stack():
    from svgshade.raster.gl_core import is_llvmpipe

    if not is_llvmpipe():
        pytest.skip("only llvmpipe has the loop cap")
    rng = np.random.default_rng(0)
    tri = []
    for _ in range(1500):  # 1500 slivers in one tile: over the cap of 65535 / 17 references
        x, y = rng.uniform(1, 14), rng.uniform(1, 14)
        tri += [(x, y), (x + 1.5, y + 0.3), (x + 0.4, y + 1.2)]
    from _raster_scenes import poly_points

    pts = torch.cat([poly_points(tri[3 * i:3 * i + 3]) for i in range(1500)])
    path = fill_path(pts, (0.9, 0.1, 0.1, 1.0), segments=[3] * 1500, closed=[True] * 1500)
    sc = scene([rect_path(0, 0, 16, 16, (0.1, 0.5, 0.9)), path], 16, 16)
    sc.layers = [Layer(1, 2, opacity=0.6, blend="difference")]
    with pytest.warns(RuntimeWarning, match="drawn by the numpy twin"):
        got = forward.premult_array(sc, 16, 16, "shader")
    def draw(paths):
        return forward._premult(type(sc)(sc.canvas, paths), 16, 16, "reference")

    want = np.asarray(composite(sc, 16, 16, draw, NumpyOps(np.float32)))
    assert np.abs(got - want).max() < 2e-5 and np.abs(want[8, 8] - [0.1, 0.5, 0.9, 1.0]).max() > 0.05


def test_the_shader_backward_takes_every_marker():
    """backward.comp on a fused frame with every blend mode and mask kind: the twin's gradients
    (more in tests/test_raster_shader_layer_backward.py)."""
    from svgshade.raster.backward import backward
    from svgshade.raster.binning import binning
    from svgshade.raster.tessellate import tessellate

    sc = _layered(2)
    flat = flatten(sc)
    assert flat is not None
    pk = forward._pack_for_forward(flat[0], S, S, markers=flat[1])
    glr = forward.get_backend("shader")
    _, frame = glr.forward(pk["cubics"], pk["seg_flags"], pk["seg_item"], pk["items"], pk["item_color"],
                           pk["item_width"], pk["paints"], S, S)
    g = np.random.default_rng(0).uniform(-1, 1, (S, S, 4)).astype(np.float32)
    got = glr.backward_frame(frame, g)
    tess = tessellate(pk["cubics"], pk["seg_flags"], S, S)
    b = binning(tess["lines"], tess["line_seg"], tess["line_flags"], pk["seg_item"], pk["items"],
                pk["item_width"], S, S)
    want = backward(b, tess["lines"], tess["line_flags"], pk["items"], pk["item_color"], pk["item_width"],
                    pk["paints"], S, S, g)
    for k in ("grad_lines", "grad_color"):
        assert np.abs(got[k] - want[k]).max() <= 2e-5 * (np.abs(want[k]).max() + 1), k
