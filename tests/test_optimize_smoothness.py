"""Differentiable curvature variation: equal to the Smooth metric's v_path, gradient by finite differences."""

from __future__ import annotations

import torch

from svgshade.metrics import path_curvature_variation, smoothness
from svgshade.optimize.smoothness import curvature_variation, path_variation
from svgshade.scene import Canvas, Path, Scene


def _scene(seed: int = 0) -> Scene:
    g = torch.Generator().manual_seed(seed)
    fill = torch.tensor([1.0, 0.0, 0.0, 1.0])
    paths = [
        Path(points=torch.rand(12, 2, generator=g, dtype=torch.float64) * 30, segments=[4], closed=[True],
             fill=fill),
        Path(points=torch.rand(7, 2, generator=g, dtype=torch.float64) * 30, segments=[2], closed=[False],
             fill=fill),
        Path(points=torch.rand(9 + 6, 2, generator=g, dtype=torch.float64) * 30, segments=[3, 2],
             closed=[True, True], fill=fill),
    ]
    return Scene(canvas=Canvas(36, 36, (0, 0, 36, 36)), paths=paths)


def test_matches_the_metric() -> None:
    scene = _scene(1)
    for p in scene.paths:
        assert abs(float(path_variation(p, size=36.0)) - path_curvature_variation(p, scene)) < 1e-9
    assert abs(1.0 / (1.0 + float(curvature_variation(scene, scene))) - smoothness(scene)) < 1e-12
    # Zero-length handles (coincident samples) are merged as in the metric, and stay finite.
    sq = torch.tensor([[0, 0], [0, 0], [10, 0], [10, 0], [10, 0], [10, 10], [10, 10], [10, 10],
                       [0, 10], [0, 10], [0, 10], [0, 0]], dtype=torch.float64)
    scene.paths[0].points = sq.clone().requires_grad_(True)
    v = path_variation(scene.paths[0], size=36.0)
    assert abs(float(v.detach()) - path_curvature_variation(scene.paths[0], scene)) < 1e-9
    v.backward()
    assert torch.isfinite(scene.paths[0].points.grad).all()


def test_gradient_matches_finite_differences() -> None:
    scene = _scene(2)
    pts = [p.points.clone().requires_grad_(True) for p in scene.paths]
    curvature_variation(pts, scene).backward()
    h = 1e-6
    for k in (0, 2):
        for i in (1, 5):
            for d in (0, 1):
                plus = [q.detach().clone() for q in pts]
                minus = [q.detach().clone() for q in pts]
                plus[k][i, d] += h
                minus[k][i, d] -= h
                fd = (curvature_variation(plus, scene) - curvature_variation(minus, scene)) / (2 * h)
                assert abs(float(fd) - float(pts[k].grad[i, d])) < 1e-4 * max(1.0, abs(float(fd)))


def test_descent_raises_the_smooth_metric() -> None:
    scene = _scene(3)
    before = smoothness(scene)
    pts = [p.points.clone().requires_grad_(True) for p in scene.paths]
    opt = torch.optim.Adam(pts, lr=0.05)
    for _ in range(30):
        opt.zero_grad()
        curvature_variation(pts, scene).backward()
        opt.step()
    out = scene.clone()
    for p, q in zip(out.paths, pts, strict=True):
        p.points = q.detach()
    assert smoothness(out) > before + 0.02


def test_whole_scene_equals_the_metric_on_real_svgs(shared_data) -> None:
    """The vectorized scene term against the metric's numpy loop, path by path, on emoji with open
    subpaths, multi-subpath paths and zero-length handles (openmoji strokes, fluent outlines)."""
    import warnings

    import svgshade
    from svgshade.optimize.smoothness import CurvatureVariation

    names = ["openmoji/1F600.svg", "openmoji/1F9D1-200D-1F680.svg", "fluent-emoji-flat/man-cook.svg",
             "twemoji/1f3c3.svg"]
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene = svgshade.load_svg(shared_data / name)
        values, valid = CurvatureVariation(scene).per_path([p.points.double() for p in scene.paths])
        for k, p in enumerate(scene.paths):
            ref = path_curvature_variation(p, scene)
            assert valid[k] == (ref is not None), (name, k)
            if ref is not None:
                assert abs(float(values[k]) - ref) < 1e-9 * max(1.0, ref), (name, k)
        mean = curvature_variation([p.points.double() for p in scene.paths], scene)
        assert abs(1.0 / (1.0 + float(mean)) - smoothness(scene)) < 1e-9


def test_one_instance_follows_topology_changes() -> None:
    """The index tensors are cached between calls: an instance fed points whose open subpath
    closes (end moved onto its start), opens again, and whose handles collapse must give what a
    fresh instance and the metric give for each of them, values and gradients."""
    from svgshade.optimize.smoothness import CurvatureVariation

    scene = _scene(4)
    term = CurvatureVariation(scene)
    base = [p.points.detach().clone() for p in scene.paths]
    closed_open = [q.clone() for q in base]
    closed_open[1][-1] = closed_open[1][0]  # the open subpath now ends on its start: closed
    collapsed = [q.clone() for q in base]
    collapsed[0][1] = collapsed[0][0]  # a zero-length handle: coincident samples are merged
    collapsed[2][4] = collapsed[2][3]
    for pts in (base, closed_open, base, collapsed, collapsed, base):
        mine = [q.clone().requires_grad_(True) for q in pts]
        fresh = [q.clone().requires_grad_(True) for q in pts]
        v_mine, valid_mine = term.per_path(mine)
        v_fresh, valid_fresh = CurvatureVariation(scene).per_path(fresh)
        assert torch.equal(v_mine, v_fresh) and (valid_mine == valid_fresh).all()
        v_mine[torch.from_numpy(valid_mine)].mean().backward()
        v_fresh[torch.from_numpy(valid_fresh)].mean().backward()
        for a, b in zip(mine, fresh, strict=True):
            assert torch.equal(a.grad, b.grad)
        probe = scene.clone()
        for p, q in zip(probe.paths, pts, strict=True):
            p.points = q
        for k, p in enumerate(probe.paths):
            ref = path_curvature_variation(p, probe)
            assert valid_mine[k] == (ref is not None)
            if ref is not None:
                assert abs(float(v_mine[k]) - ref) < 1e-9 * max(1.0, ref)
    # the three kinds of points gave three different values: the cache was not simply reused
    vals = {round(float(term(pts)), 12) for pts in (base, closed_open, collapsed)}
    assert len(vals) == 3
