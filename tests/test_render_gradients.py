"""``render``'s autograd against central finite differences of the same renderer (float64 twin).

FD step 1e-5 px. Coverage is piecewise smooth: kinks where a vertex crosses a pixel boundary, a
coverage clamp saturates or the arg-max stroke line changes. An entry is compared only where the
one-sided differences agree (away from a kink); at most a fifth of the entries may be skipped.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _fd import central_differences
from _raster_scenes import random_scene, scene

import svgshade
from svgshade.scene import Path, Stroke

EPS = 1e-5
RTOL = 1e-3


def _leafify(sc):
    params = []
    for p in sc.paths:
        p.points = p.points.detach().to(torch.float64).requires_grad_()
        params.append(("points", p.points))
        if p.fill is not None:
            p.fill = p.fill.detach().to(torch.float64).requires_grad_()
            params.append(("fill", p.fill))
        if p.stroke is not None:
            p.stroke.color = p.stroke.color.detach().to(torch.float64).requires_grad_()
            p.stroke.width = p.stroke.width.detach().to(torch.float64).requires_grad_()
            params += [("stroke_color", p.stroke.color), ("stroke_width", p.stroke.width)]
    return params


def fd_check(sc, size, n_per_param, seed, background=None):
    rng = np.random.default_rng(seed)
    params = _leafify(sc)
    weight = torch.from_numpy(rng.uniform(-1, 1, (size, size, 4)))

    def loss():
        return (svgshade.render(sc, size, size, background=background, backend="reference") * weight).sum()

    checked, skipped, kinds = central_differences(loss, params, rng, n_per_param, EPS, RTOL)
    assert skipped <= 0.2 * (checked + skipped), (checked, skipped)
    return kinds


def test_random_scene_gradients_match_finite_differences():
    sc = random_scene(11, 6, 40)
    kinds = fd_check(sc, 40, 3, seed=0, background="white")
    assert kinds == {"points", "fill", "stroke_color", "stroke_width"}


def _open_stroke(pts, cap, width, color):
    return Path(points=torch.tensor(pts, dtype=torch.float64), segments=[(len(pts) - 1) // 3],
                closed=[False], fill=None,
                stroke=Stroke(color=torch.tensor(color, dtype=torch.float64),
                              width=torch.tensor(width, dtype=torch.float64), linecap=cap))


def test_stroke_caps_and_straight_output_gradients():
    paths = [
        _open_stroke([[5.3, 6.1], [20.2, 3.3], [12.7, 25.1], [30.4, 20.2]], "butt", 3.3,
                     [0.9, 0.2, 0.1, 0.8]),
        _open_stroke([[8.2, 30.3], [15.1, 38.7], [28.3, 26.9], [35.1, 36.2]], "square", 2.7,
                     [0.1, 0.5, 0.9, 1]),
        _open_stroke([[30.2, 5.4], [38.3, 9.8], [25.7, 14.2], [36.6, 17.3]], "round", 0.7,
                     [0.2, 0.8, 0.3, 0.9]),
    ]
    sc = scene(paths, 40, 40)
    kinds = fd_check(sc, 40, 5, seed=1, background=None)
    assert kinds == {"points", "stroke_color", "stroke_width"}


def test_emoji_scene_gradients_match_finite_differences(shared_data):
    path = shared_data / "twemoji" / "1f408.svg"
    if not path.is_file():
        pytest.skip("twemoji 1f408 not present")
    sc = svgshade.load_svg(path)
    kinds = fd_check(sc, 48, 2, seed=2, background="white")
    assert {"points", "fill"} <= kinds


def test_gradients_reach_every_parameter_and_follow_the_device():
    sc = random_scene(3, 4, 32)
    params = _leafify(sc)
    img = svgshade.render(sc, 32, 32, backend="reference")
    img.square().mean().backward()
    for name, t in params:
        assert t.grad is not None and torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0, name
        assert t.grad.dtype == t.dtype


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_tensors_work():
    sc = random_scene(4, 3, 32)
    cpu = svgshade.render(sc, 32, 32, backend="reference")
    for p in sc.paths:
        p.points = p.points.cuda().requires_grad_()
        p.fill = p.fill.cuda()
        if p.stroke is not None:
            p.stroke.color, p.stroke.width = p.stroke.color.cuda(), p.stroke.width.cuda()
    img = svgshade.render(sc, 32, 32, backend="reference")
    assert img.device.type == "cuda"
    torch.testing.assert_close(img.cpu(), cpu)
    img.sum().backward()
    assert sc.paths[0].points.grad.device.type == "cuda"


def _one_sided_check(sc, size, names, rtol, atol_frac):
    params = _leafify(sc)
    weight = torch.from_numpy(np.random.default_rng(7).uniform(0, 1, (size, size, 4)))

    def loss():
        return (svgshade.render(sc, size, size, background="white", backend="reference") * weight).sum()

    base = loss()
    base.backward()
    eps = 1e-7
    for name, t in params:
        if name not in names:
            continue
        flat, g = t.data.view(-1), t.grad.view(-1)
        assert g.abs().max() > 0, name  # the contract's strict rules alone gave exactly zero here
        fds = []
        for j in range(flat.numel()):
            old = flat[j].item()
            with torch.no_grad():
                flat[j] = old + eps
                fds.append((loss().item() - base.item()) / eps)
                flat[j] = old
        fd = torch.tensor(fds, dtype=torch.float64)
        tol = rtol * fd.abs() + atol_frac * fd.abs().max()
        assert torch.all((g - fd).abs() <= tol), (name, g, fd)


def test_pixel_aligned_fills_get_exact_one_sided_gradients():
    """Integer rectangles sit on kinks of coverage (f at u = 0/1, row clamps, cov at acc = 0/1):
    the backward returns the one-sided (+x, +y) derivative, checked by forward differences."""
    from _raster_scenes import fill_path, poly_points

    sc = scene([fill_path(poly_points([[4, 6], [20, 6], [20, 30], [4, 30]]), [0.8, 0.1, 0.1, 0.9]),
                fill_path(poly_points([[12, 2], [33, 2], [33, 17], [12, 17]]), [0.1, 0.2, 0.9, 0.7])],
               40, 40)
    _one_sided_check(sc, 40, ("points",), 1e-3, 1e-6)


def test_pixel_aligned_stroke_gradients_are_close_to_one_sided():
    """A 2 px stroke on pixel rows: ramps sit on their kinks; the shifted evaluation is a close,
    not exact, one-sided derivative (the ramp's credit can land on the neighbouring row)."""
    sc = scene([_open_stroke([[6.0, 35.0], [14.0, 35.0], [22.0, 35.0], [30.0, 35.0]], "butt", 2.0,
                             [0.0, 0.6, 0.2, 1.0])], 40, 40)
    _one_sided_check(sc, 40, ("points", "stroke_width"), 0.1, 0.05)
