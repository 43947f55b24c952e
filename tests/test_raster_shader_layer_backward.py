"""backward.comp through the blend stack (BW_LAYERS: layers with opacity, luminance and alpha
masks; BW_BLEND_MODES: the other blend modes) against the numpy twin's backward (backward.py,
itself checked against central differences in tests/test_raster_layer_stack.py): on random
layered scenes, both reduction paths, the stage interface and the fused frame, every blend mode,
on resvg's layered test files, and through ``render`` against composite.py's passes per layer
kind."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _raster_scenes import circle_points, fill_path, random_layered_scene, rect_path, scene
from _stages import layered_stages
from test_raster_layer_stack import _kind_scene

import svgshade
from svgshade.raster import forward, gl_backward
from svgshade.raster import render as render_mod
from svgshade.raster.backward import backward as twin_backward
from svgshade.raster.contract import BLEND_MODES, KIND_END_LAYER
from svgshade.scene import Layer, Mask

S = 48
KEYS = ("grad_lines", "grad_color", "grad_width")


def _close(got: dict, want: dict, tol: float = 2e-5) -> None:
    for k in KEYS:
        a, b = np.asarray(got[k], np.float64), np.asarray(want[k], np.float64)
        assert a.shape == b.shape, k
        assert np.abs(a - b).max() <= tol * (np.abs(b).max() + 1.0), (k, np.abs(a - b).max(), np.abs(b).max())


def _both(sc, seed: int, size: int = S):
    pk, tess, b = layered_stages(sc, size)
    g = np.random.default_rng(seed).uniform(-1, 1, (size, size, 4)).astype(np.float32)
    args = (b, tess["lines"], tess["line_flags"], pk["items"], pk["item_color"], pk["item_width"],
            pk["paints"], size, size, g)
    return pk, args, twin_backward(*args)


@pytest.mark.parametrize("modes", ["normal", "all"])
@pytest.mark.parametrize("atomics", ["1", "0"])
@pytest.mark.parametrize("seed", range(5))
def test_shader_backward_equals_twin_on_random_layered_scenes(seed, atomics, modes, monkeypatch):
    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", atomics)
    sc = random_layered_scene(seed, 9, S, ["normal"] if modes == "normal" else BLEND_MODES)
    pk, args, want = _both(sc, seed)
    assert (pk["items"][:, 0] >= KIND_END_LAYER).any()
    got = forward.get_backend("shader").backward(*args)
    assert np.abs(want["grad_lines"]).max() > 0.1
    _close(got, want)
    # the opacities take gradients (END_LAYER's item_color[0])
    ends = pk["items"][:, 0] == KIND_END_LAYER
    assert np.abs(np.asarray(want["grad_color"])[ends, 0]).max() > 1e-3


def test_fused_frame_backward_equals_twin():
    sc = random_layered_scene(3, 10, S, ["normal"])
    pk, args, want = _both(sc, 7)
    glr = forward.get_backend("shader")
    _, frame = glr.forward(pk["cubics"], pk["seg_flags"], pk["seg_item"], pk["items"], pk["item_color"],
                           pk["item_width"], pk["paints"], S, S)
    _close(glr.backward_frame(frame, args[-1]), want)


def test_deep_nesting_and_a_canvas_of_many_tiles():
    """Seven open markers (the deepest stack) on a 100 px canvas (partial tiles at the edges)."""
    n = 100
    paths = [rect_path(0, 0, n, n, (0.2, 0.5, 0.8, 0.9))]
    paths += [fill_path(circle_points(50 + 4 * k, 48 - 3 * k, 40 - 4 * k), (0.1 * k, 0.9 - 0.1 * k, 0.5, 0.8))
              for k in range(7)]
    for p in paths:
        p.points = p.points.float()
        p.fill = torch.as_tensor(p.fill).float()
    sc = scene(paths, n, n)
    sc.layers = [Layer(k, 8, opacity=0.9 - 0.05 * k) for k in range(1, 8)]
    m = fill_path(circle_points(40, 40, 30), (0.9, 0.8, 0.7, 1.0))
    m.points = m.points.float()
    sc.layers[3].mask = Mask(paths=[m], kind="luminance")
    pk, args, want = _both(sc, 1, n)
    _close(forward.get_backend("shader").backward(*args), want)


def test_scratch_over_the_buffer_limit_takes_the_twin(monkeypatch):
    sc = random_layered_scene(1, 9, S, ["normal"])
    _, args, want = _both(sc, 2)
    monkeypatch.setattr(gl_backward.LayerPlan, "fits", lambda self: False)
    calls = []
    real = gl_backward._twin
    monkeypatch.setattr(gl_backward, "_twin", lambda *a: calls.append(1) or real(*a))
    _close(forward.get_backend("shader").backward(*args), want, 1e-6)
    assert calls


def test_scratch_over_the_buffer_limit_on_a_fused_frame_takes_the_twin(monkeypatch):
    sc = random_layered_scene(4, 9, S, ["normal", "multiply"])
    pk, args, want = _both(sc, 5)
    glr = forward.get_backend("shader")
    _, frame = glr.forward(pk["cubics"], pk["seg_flags"], pk["seg_item"], pk["items"], pk["item_color"],
                           pk["item_width"], pk["paints"], S, S)
    monkeypatch.setattr(gl_backward.LayerPlan, "fits", lambda self: False)
    calls = []
    real = gl_backward._twin_frame
    monkeypatch.setattr(gl_backward, "_twin_frame", lambda *a: calls.append(1) or real(*a))
    _close(glr.backward_frame(frame, args[-1]), want)  # the frame's lines are the shader's tessellation
    assert calls


def _blend_pile(n: int, mode: str) -> svgshade.Scene:
    """n sibling layers of one blend mode over one 16 px tile, each a translucent rectangle."""
    rng = np.random.default_rng(0)
    colours = [f"#{int(r):02x}{int(g):02x}f0" for r, g in rng.integers(200, 256, (n, 2))]
    body = "".join(f'<g style="mix-blend-mode:{mode}"><rect x="-10" y="-10" width="68" height="68" '
                   f'fill="{c}" fill-opacity="0.3"/></g>' for c in colours)
    svg = ('<svg xmlns="http://www.w3.org/2000/svg" width="16" height="16">'
           f'<rect width="16" height="16" fill="#8cf"/>{body}</svg>')
    return svgshade.load_svg(svg.encode())


def test_blend_layers_past_llvmpipes_loop_cap_take_the_twin(monkeypatch):
    """300 multiply layers over one tile: under the forward's loop check, but past the cap for the
    backward's blend-mode passes on llvmpipe, where the cut used to return wrong gradients for
    the top ~170 layers without a word. The shader path must equal the reference's gradients."""
    calls = []
    real = gl_backward._twin_frame
    monkeypatch.setattr(gl_backward, "_twin_frame", lambda *a: calls.append(1) or real(*a))
    grads = []
    for backend in ("shader", "reference"):
        sc = _blend_pile(300, "multiply")
        assert len(sc.layers) == 300
        fills = [p.fill.requires_grad_(True) for p in sc.paths]
        img = svgshade.render(sc, 16, 16, backend=backend)
        (img * torch.linspace(-1, 1, img.numel()).reshape(img.shape)).sum().backward()
        grads.append(torch.stack([f.grad for f in fills]))
    err = float((grads[0] - grads[1]).abs().max())
    assert err <= 1e-4 * float(grads[1].abs().max()), err
    from svgshade.raster import gl_core

    if gl_core.is_llvmpipe():
        assert calls  # the cap is llvmpipe's: there the twin took the frame


@pytest.mark.parametrize("mode", BLEND_MODES)
def test_every_blend_mode(mode):
    """Each mode's Jacobian (BW_BLEND_MODES, forward-mode derivatives in GLSL) against the twin's
    autograd, with overlapping translucent layers so that the modes' branches are hit. Colours
    stay off the kinks (no cb + cs = 1 for the dodge / burn clamp, no grey for the channel max):
    there float32 and float64 may take different sides, both right."""
    base = [rect_path(0, 0, S, 30, (0.2, 0.7, 0.4)), rect_path(0, 18, S, 30, (0.9, 0.3, 0.1, 0.6))]
    a = fill_path(circle_points(20, 20, 14), [1.0, 0.1, 0.55, 0.8])
    b = fill_path(circle_points(30, 28, 12), [0.1, 0.4, 1.0, 0.7])
    c = fill_path(circle_points(26, 14, 9), [0.5, 0.45, 0.62, 0.9])
    sc = scene([*base, a, b, c], S, S)
    for p in sc.paths:
        p.points = p.points.float()
        p.fill = torch.as_tensor(p.fill).float()
    sc.layers = [Layer(2, 5, opacity=0.8, blend=mode), Layer(3, 5, blend=mode, opacity=0.9)]
    pk, args, want = _both(sc, BLEND_MODES.index(mode))
    assert (pk["items"][pk["items"][:, 0] == KIND_END_LAYER, 2] == BLEND_MODES.index(mode)).all()
    _close(forward.get_backend("shader").backward(*args), want)


def test_shader_backward_equals_twin_on_the_suites_layer_tests():
    """resvg's layered files (those of tests/test_raster_layer_stack.py, mix-blend-mode's too):
    the shader's backward against the twin's."""
    from _suite import layered_suite_scenes

    n, size = 0, 64
    kinds = set()
    for _, sc in layered_suite_scenes():
        pk, args, want = _both(sc, n, size)
        _close(forward.get_backend("shader").backward(*args), want)
        kinds.update(int(k) for k in pk["items"][:, 0])
        n += 1
    assert n >= 20, n
    assert {3, 4, 5, 6} <= kinds  # layers and masks both


@pytest.mark.parametrize("kind", ["opacity", "luminance", "alpha", "soft-light", "hue", "paint"])
def test_render_takes_the_stack_and_matches_composite(kind, monkeypatch):
    """``render`` on the shader backend: the stack's gradients (one pass, backward.comp) equal
    autograd through composite.py's passes, per layer kind; the stack path is the one taken."""
    def grads(stack: bool):
        monkeypatch.setattr(render_mod, "SHADER_STACK_GRAD", stack)
        sc, params = _kind_scene(kind)
        w = torch.from_numpy(np.random.default_rng(9).uniform(-1, 1, (S, S, 4)))
        calls = []
        real = render_mod.composite
        monkeypatch.setattr(render_mod, "composite", lambda *a, **k: calls.append(1) or real(*a, **k))
        (svgshade.render(sc, S, S, backend="shader") * w).sum().backward()
        assert bool(calls) != stack
        return [p.grad.numpy().copy() for _, p in params]

    for gs, gc in zip(grads(True), grads(False), strict=True):
        assert np.abs(gs - gc).max() <= 5e-5 * (np.abs(gc).max() + 1e-6)
        assert np.abs(gc).max() > 0
