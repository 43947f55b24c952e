"""Gradient parameters (stop colours, offsets, linear x1 y1 x2 y2, radial cx cy r fx fy fr and the
gradientTransform) are differentiable: ``render``'s autograd against central finite differences of
the float64 numpy twin, the shader's dL/d(paint record) against the twin's, and an optimisation
that recovers a linear gradient from its image.

FD step 1e-6 in float64. The colour is piecewise smooth in each parameter: kinks where a pixel
centre's t crosses a stop offset, a reflect / repeat fold (integers) or a pad end. With the
parameters below no pixel centre sits within 1e-4 of a kink in t, so every entry is compared;
no tessellated line endpoint sits on a multiple of 1/2 px either (there the backward's snap shift
takes a one-sided derivative of the coverage, ~1e-5 off the central difference).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from svgshade import render
from svgshade.raster import gl_core
from svgshade.raster.contract import PAINT_AFFINE, PAINT_COORDS, PAINT_STOP_OFFSETS
from svgshade.raster.pack import pack, paint_record, paint_record_torch
from svgshade.scene import Canvas, Gradient, GradientStop, Path, Scene, Stroke

SIZE = 24
EPS = 1e-6
RTOL = 1e-5  # FD in float64: truncation ~EPS², rounding ~1e-16 / EPS of the loss


def _poly(corners: list[tuple[float, float]], dt=torch.float64) -> torch.Tensor:
    pts = []
    for i, a in enumerate(corners):
        a, b = np.array(a), np.array(corners[(i + 1) % len(corners)])
        pts += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
    return torch.tensor(np.array(pts), dtype=dt)


def _stops(dt=torch.float64) -> list[GradientStop]:
    rows = [(0.12, (0.9, 0.2, 0.1, 1.0)), (0.53, (0.1, 0.8, 0.3, 0.7)), (0.88, (0.2, 0.1, 0.9, 0.85))]
    return [GradientStop(torch.tensor(o, dtype=dt), torch.tensor(c, dtype=dt)) for o, c in rows]


def _gradient(kind: str, spread: str, dt=torch.float64) -> Gradient:
    if kind == "linear":
        return Gradient("linear", torch.tensor([3.3, 4.1, 19.2, 15.7], dtype=dt), _stops(dt), spread=spread,
                        transform=torch.tensor([1.0, 0.08, -0.05, 0.95, 0.3, 0.2], dtype=dt))
    if kind == "focal":  # SVG 2's focal radius fr, focal point inside the circle
        coords = [12.2, 11.1, 7.3, 10.2, 9.9, 1.1]
    elif kind == "clamped":  # focal point outside the circle: pack moves it onto 0.99 r
        coords = [12.2, 11.1, 5.3, 19.6, 13.1]
    else:
        coords = [12.2, 11.1, 7.3, 12.2, 11.1]
    return Gradient("radial", torch.tensor(coords, dtype=dt), _stops(dt), spread=spread,
                    transform=torch.tensor([1.0, 0.1, -0.05, 0.9, 0.3, 0.2], dtype=dt))


def _scene(g: Gradient, stroke: bool = False, dt=torch.float64) -> Scene:
    under = Path(_poly([(0.53, 0.71), (23.41, 1.13), (22.87, 23.29), (1.23, 22.67)], dt), [4], [True],
                 fill=torch.tensor([0.2, 0.4, 0.6, 0.8], dtype=dt))
    painted = Path(_poly([(2.31, 3.13), (21.43, 2.77), (20.27, 21.39), (3.61, 20.83)], dt), [4], [True],
                   fill=torch.tensor([0.0, 0.0, 0.0, 0.9], dtype=dt), fill_paint=g)
    paths = [under, painted]
    if stroke:  # a gradient-stroked line over it, and a translucent flat fill on top
        s = Stroke(torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dt), torch.tensor(2.3, dtype=dt), paint=g)
        paths.append(Path(_poly([(4.2, 16.3), (18.7, 6.1), (12.1, 19.4)], dt), [3], [True], stroke=s))
        paths.append(Path(_poly([(9.1, 8.3), (15.2, 8.9), (14.4, 14.6)], dt), [3], [True],
                          fill=torch.tensor([1.0, 1.0, 0.0, 0.4], dtype=dt)))
    return Scene(Canvas(SIZE, SIZE, (0, 0, SIZE, SIZE)), paths)


def _weights(seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).uniform(-1, 1, (SIZE, SIZE, 4)))


def _loss(sc: Scene, w: torch.Tensor, backend: str) -> torch.Tensor:
    return (render(sc, SIZE, SIZE, background=(1.0, 1.0, 1.0), backend=backend) * w).sum()


def _fd_check(g: Gradient, sc: Scene, w: torch.Tensor) -> None:
    params = g.tensors()
    for t in params:
        t.requires_grad_()
    _loss(sc, w, "reference").backward()
    for k, t in enumerate(params):
        assert t.grad is not None, k
        flat = t.data.view(-1)
        for i in range(flat.numel()):
            old = flat[i].item()
            with torch.no_grad():
                flat[i] = old + EPS
                lp = _loss(sc, w, "reference").item()
                flat[i] = old - EPS
                lm = _loss(sc, w, "reference").item()
                flat[i] = old
            fd = (lp - lm) / (2 * EPS)
            an = t.grad.view(-1)[i].item()
            assert abs(fd - an) <= RTOL * max(1.0, abs(fd)), (k, i, fd, an)


@pytest.mark.parametrize("kind,spread", [("linear", "pad"), ("linear", "reflect"), ("linear", "repeat"),
                                         ("radial", "pad"), ("radial", "reflect"), ("focal", "repeat"),
                                         ("clamped", "pad")])
def test_twin_gradients_match_central_differences(kind, spread):
    """Every coordinate, transform entry, stop offset and stop colour channel."""
    g = _gradient(kind, spread)
    sc = _scene(g)
    _fd_check(g, sc, _weights(1))
    # the gradient is not trivially zero: the stops and the geometry both move the image
    assert all(float(t.grad.abs().sum()) > 1e-3 for t in g.tensors())


def test_twin_gradients_of_strokes_and_layers_above_match_central_differences():
    """A Gradient shared by a fill and a stroke, under a translucent fill (transmittance)."""
    g = _gradient("linear", "reflect")
    _fd_check(g, _scene(g, stroke=True), _weights(2))


def _paint_grads(g: Gradient, sc: Scene, w: torch.Tensor, backend: str) -> torch.Tensor:
    for t in g.tensors():
        t.grad = None
        t.requires_grad_()
    _loss(sc, w, backend).backward()
    return torch.cat([t.grad.reshape(-1) for t in g.tensors()])


@pytest.mark.parametrize("kind,spread", [("linear", "pad"), ("linear", "repeat"), ("radial", "reflect"),
                                         ("focal", "pad")])
@pytest.mark.parametrize("reproducible", [False, True])
def test_shader_paint_gradients_match_the_twin(glr, kind, spread, reproducible):
    """backward.comp's PAINT_GRAD slots against paint_grad.py, on the float-atomics path and on
    the slot fallback (gl_core.reproducible); float32 tolerance."""
    g = _gradient(kind, spread, torch.float32)
    sc = _scene(g, stroke=True, dt=torch.float32)
    w = _weights(3).float()
    ref = _paint_grads(g, sc, w, "reference")
    if reproducible:
        with gl_core.reproducible():
            got = _paint_grads(g, sc, w, "shader")
    else:
        got = _paint_grads(g, sc, w, "shader")
    assert float(ref.norm()) > 1.0
    assert float((got - ref).norm() / ref.norm()) < 1e-4
    assert float((got - ref).abs().max()) < 1e-3 * float(ref.abs().max())


def test_float_gradients_keep_the_float32_record_and_render_the_same(glr):
    """A Gradient of floats packs the numpy record (float32, no autograd) exactly as before; the
    same values as tensors give the differentiable record with the same entries."""
    g = _gradient("radial", "reflect", torch.float32)
    plain = Gradient(g.kind, tuple(float(v) for v in g.coords),
                     [GradientStop(float(st.offset), tuple(float(v) for v in st.color)) for st in g.stops],
                     g.spread, tuple(float(v) for v in g.transform))
    assert not plain.has_tensors() and g.has_tensors()
    pk_plain = pack(_scene(plain, dt=torch.float32), SIZE, SIZE)
    pk_tens = pack(_scene(g.requires_grad_(transform=True), dt=torch.float32), SIZE, SIZE)
    assert pk_plain["paints"].dtype == torch.float32 and not pk_plain["paints"].requires_grad
    assert pk_tens["paints"].requires_grad
    np.testing.assert_array_equal(pk_plain["paints"].numpy(), paint_record(plain, 1.0, 0.0, 0.0)[None]
                                  .astype(np.float32))
    np.testing.assert_allclose(pk_tens["paints"].detach().numpy(), pk_plain["paints"].numpy(), atol=1e-6)
    a = render(_scene(plain, dt=torch.float32), SIZE, SIZE, backend="shader")
    b = render(_scene(g, dt=torch.float32), SIZE, SIZE, backend="shader")
    assert float((a - b.detach()).abs().max()) < 1e-5


def test_scene_parameters_lists_paint_tensors_once_and_clone_detaches():
    g = Gradient("linear", (0.0, 0.0, 10.0, 0.0),
                 [GradientStop(0.0, (1, 0, 0, 1)), GradientStop(1.0, (0, 0, 1, 1))])
    sc = _scene(g, stroke=True)
    assert sc.parameters(paints=True) == sc.parameters()  # floats: nothing to optimise yet
    g.requires_grad_()
    base = sc.parameters()
    extra = [t for t in sc.parameters(paints=True) if all(t is not u for u in base)]
    assert len(sc.parameters(paints=True)) == len(base) + 5
    assert [tuple(t.shape) for t in extra] == [(4,), (), (4,), (), (4,)]
    assert all(t.requires_grad and t.is_leaf for t in extra)
    assert sc.gradients() == [g]
    cl = sc.clone()
    assert cl.paths[1].fill_paint is cl.paths[2].stroke.paint  # still one shared Gradient
    assert cl.paths[1].fill_paint is not g
    assert all(not t.requires_grad for t in cl.paths[1].fill_paint.tensors())
    assert torch.equal(cl.paths[1].fill_paint.coords, g.coords.detach())


def test_optimisation_recovers_a_linear_gradient(glr):
    """Endpoints and stop colours of a linear gradient from its image (Adam, shader backend)."""
    size = 32

    def make(coords, c0, c1):
        g = Gradient("linear", coords,
                     [GradientStop(torch.tensor(0.0), c0), GradientStop(torch.tensor(1.0), c1)])
        # off the half-pixel grid: the backward needs no snap shift (and reuses the other tests' shader)
        square = _poly([(-0.37, -0.41), (32.43, -0.41), (32.43, 32.39), (-0.37, 32.39)], torch.float32)
        p = Path(square, [4], [True], fill=torch.tensor([0.0, 0.0, 0.0, 1.0]), fill_paint=g)
        return Scene(Canvas(size, size, (0, 0, size, size)), [p]), g

    target_sc, _ = make(torch.tensor([6.0, 5.0, 27.0, 24.0]), torch.tensor([0.9, 0.3, 0.1, 1.0]),
                        torch.tensor([0.1, 0.5, 0.9, 1.0]))
    with torch.no_grad():
        target = render(target_sc, size, size, backend="shader")
    coords = torch.tensor([10.0, 12.0, 22.0, 18.0], requires_grad=True)
    c0 = torch.tensor([0.5, 0.5, 0.5, 1.0], requires_grad=True)
    c1 = torch.tensor([0.5, 0.5, 0.5, 1.0], requires_grad=True)
    sc, _ = make(coords, c0, c1)
    opt = torch.optim.Adam([{"params": [coords], "lr": 0.6}, {"params": [c0, c1], "lr": 0.05}])
    losses = []
    for _ in range(80):
        opt.zero_grad()
        loss = ((render(sc, size, size, backend="shader") - target) ** 2).mean()
        loss.backward()
        opt.step()
        with torch.no_grad():
            c0.clamp_(0, 1)
            c1.clamp_(0, 1)
        losses.append(float(loss.detach()))
    assert losses[-1] < 1e-3 * losses[0]
    assert losses[-1] < 2e-5
    # a linear gradient's image fixes t(q) = (q - a)·v / v·v, not the endpoints themselves (they may
    # slide across v): compare v / v·v and a·v / v·v with the target's
    def t_map(c):
        a, v = c[:2], c[2:] - c[:2]
        return np.concatenate([v / (v @ v), [a @ v / (v @ v)]])

    np.testing.assert_allclose(t_map(coords.detach().double().numpy()),
                               t_map(np.array([6.0, 5.0, 27.0, 24.0])), atol=2e-3, rtol=2e-2)
    np.testing.assert_allclose(c0.detach()[:3].numpy(), [0.9, 0.3, 0.1], atol=0.03)
    np.testing.assert_allclose(c1.detach()[:3].numpy(), [0.1, 0.5, 0.9], atol=0.03)


def test_render_batch_gives_each_scene_its_paint_gradients(glr):
    """``svgshade.render_batch`` (scenes side by side in one pass) carries the paint gradients
    of each scene as ``render`` does."""
    from svgshade import render_batch

    gs = [_gradient("linear", "pad", torch.float32), _gradient("radial", "reflect", torch.float32)]
    w = _weights(5).float()
    singles = []
    for g in gs:
        singles.append(_paint_grads(g, _scene(g, dt=torch.float32), w, "shader"))
        for t in g.tensors():
            t.grad = None
    img = render_batch([_scene(g, dt=torch.float32) for g in gs], SIZE, SIZE, background=(1.0, 1.0, 1.0))
    (img * w).sum().backward()
    for g, single in zip(gs, singles, strict=True):
        got = torch.cat([t.grad.reshape(-1) for t in g.tensors()])
        assert float((got - single).norm() / single.norm()) < 1e-4


def test_pydiffvg_gradient_paints_get_exact_gradients(glr):
    """pydiffvg's LinearGradient / RadialGradient tensors (offsets and stop alphas included, over
    a layer below) against central differences of the shader forward (float32: steps 1e-2)."""
    from svgshade import pydiffvg as pd

    size = 32
    torch.manual_seed(0)
    begin = torch.tensor([4.3, 6.1], requires_grad=True)
    end = torch.tensor([27.2, 22.7], requires_grad=True)
    offs = torch.tensor([0.08, 0.47, 0.93], requires_grad=True)
    lin_cols = torch.tensor([[0.9, 0.2, 0.1, 0.8], [0.2, 0.7, 0.3, 0.6], [0.1, 0.2, 0.9, 0.9]],
                            requires_grad=True)
    center = torch.tensor([17.3, 15.2], requires_grad=True)
    radius = torch.tensor([9.1, 6.7], requires_grad=True)
    rad_cols = torch.tensor([[0.95, 0.9, 0.2, 0.7], [0.1, 0.3, 0.6, 0.5]], requires_grad=True)
    target = torch.rand(size, size, 4)

    def loss():
        shapes = [pd.Rect(torch.tensor([1.3, 1.7]), torch.tensor([30.6, 30.2])),
                  pd.Circle(torch.tensor(11.3), torch.tensor([16.6, 15.9])),
                  pd.Rect(torch.tensor([8.4, 9.2]), torch.tensor([26.3, 24.1]))]
        groups = [pd.ShapeGroup(torch.tensor([0]), torch.tensor([0.3, 0.5, 0.2, 1.0])),
                  pd.ShapeGroup(torch.tensor([1]), pd.LinearGradient(begin, end, offs, lin_cols)),
                  pd.ShapeGroup(torch.tensor([2]), pd.RadialGradient(center, radius, torch.tensor([0.0, 1.0]),
                                                                     rad_cols))]
        args = pd.RenderFunction.serialize_scene(size, size, shapes, groups)
        img = pd.RenderFunction.apply(size, size, 2, 2, 0, None, *args)
        return ((img - target) ** 2).sum()

    params = [begin, end, offs, lin_cols, center, radius, rad_cols]
    # every geometry entry and offset; of the stop colours one RGB channel and every alpha
    checked = [range(2), range(2), range(3), (1, 3, 7, 11), range(2), range(2), (2, 3, 7)]
    loss().backward()
    for k, (p, entries) in enumerate(zip(params, checked, strict=True)):
        assert p.grad is not None and float(p.grad.abs().sum()) > 0, k
        eps = 0.05 if k in (0, 1, 4, 5) else 0.01
        for i in entries:
            with torch.no_grad():
                p.view(-1)[i] += eps
                lp = float(loss())
                p.view(-1)[i] -= 2 * eps
                lm = float(loss())
                p.view(-1)[i] += eps
            fd = (lp - lm) / (2 * eps)
            an = float(p.grad.view(-1)[i])
            assert abs(an - fd) <= 0.03 * max(abs(fd), 2.0), (k, i, an, fd)


def test_svg_output_writes_a_differentiable_gradient_with_its_values():
    from svgshade import load_svg
    from svgshade.svg.write import scene_to_svg_string

    g = _gradient("radial", "reflect", torch.float32).requires_grad_(transform=True)
    sc = _scene(g, dt=torch.float32)
    text = scene_to_svg_string(sc)
    back = load_svg(text.encode())
    g2 = back.paths[1].fill_paint
    assert g2 is not None and g2.kind == "radial" and g2.spread == "reflect"
    np.testing.assert_allclose([st.offset for st in g2.stops], [0.12, 0.53, 0.88], atol=1e-6)
    np.testing.assert_allclose(g2.stops[1].color, [0.1, 0.8, 0.3, 0.7], atol=2e-3)


def test_paint_record_is_one_record_in_numpy_and_torch():
    """``paint_record`` is written once over the numpy | torch namespace: on floats and on tensors
    the same bits, across the branches (focal clamp, unsorted and out-of-range offsets, a
    degenerate transform, no stops); the clamped focal point lies on 0.99 r; the affine inverts
    the pixel map; tensors get gradients except where the transform is degenerate."""
    rng = np.random.default_rng(5)
    for trial in range(60):
        radial = trial % 2 == 1
        coords = list(rng.uniform(-20, 40, 6 if radial else 4))
        if radial:
            coords[2] = abs(coords[2]) + 1.0
        offs = rng.uniform(-0.3, 1.3, int(rng.integers(0, 5)))
        stops = [GradientStop(float(o), tuple(rng.uniform(0, 1, 4))) for o in offs]
        m = tuple(rng.normal(size=6)) if trial % 7 else (1.0, 2.0, 0.5, 1.0, 3.0, 4.0)  # det 0
        g = Gradient("radial" if radial else "linear", tuple(coords), stops, "pad", m)
        s, tx, ty = float(rng.uniform(0.2, 3)), float(rng.normal()), float(rng.normal())
        rec = paint_record(g, s, tx, ty)
        gt = Gradient(g.kind, torch.tensor(coords, dtype=torch.float64),
                      [GradientStop(torch.tensor(st.offset, dtype=torch.float64),
                                    torch.tensor(st.color, dtype=torch.float64)) for st in stops],
                      "pad", torch.tensor(m, dtype=torch.float64)).requires_grad_(True, torch.float64)
        rt = paint_record_torch(gt, s, tx, ty)
        assert rec.tobytes() == rt.detach().numpy().tobytes(), trial
        assert rt.requires_grad == bool(trial % 7), trial
        o = rec[PAINT_STOP_OFFSETS:PAINT_STOP_OFFSETS + int(rec[2])]  # a degenerate transform: 1
        assert np.all(np.diff(o) >= 0) and np.all((o >= 0) & (o <= 1))
        if trial % 7:  # the affine maps pixels back: inverse of pixel = s·(M·p) + t
            fwd = np.array([[s * m[0], s * m[2], s * m[4] + tx], [s * m[1], s * m[3], s * m[5] + ty],
                            [0, 0, 1]])
            a = rec[PAINT_AFFINE:PAINT_AFFINE + 6]
            inv = np.array([[a[0], a[2], a[4]], [a[1], a[3], a[5]], [0, 0, 1]])
            np.testing.assert_allclose(inv @ fwd, np.eye(3), atol=1e-9)
        if radial:
            cx, cy, r, fx, fy = coords[:5]
            d = np.hypot(*(rec[PAINT_COORDS + 3:PAINT_COORDS + 5] - [cx, cy]))
            want = 0.99 * r if np.hypot(fx - cx, fy - cy) > 0.99 * r else np.hypot(fx - cx, fy - cy)
            assert abs(d - want) <= 1e-9 * max(1.0, r), trial
