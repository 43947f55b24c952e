"""Local Procrustes loss: closed form against an SVD implementation, invariance, finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from svgshade.optimize.optimizer import procrustes_path_weights
from svgshade.optimize.procrustes import LocalProcrustes, procrustes_distances, window_index
from svgshade.scene import Canvas, Path, Scene


def _scene(seed: int = 0) -> Scene:
    g = torch.Generator().manual_seed(seed)
    paths = [
        Path(points=torch.rand(12, 2, generator=g, dtype=torch.float64) * 30, segments=[4], closed=[True],
             fill=torch.tensor([1.0, 0.0, 0.0, 1.0])),
        Path(points=torch.rand(7, 2, generator=g, dtype=torch.float64) * 30, segments=[2], closed=[False],
             fill=torch.tensor([0.0, 1.0, 0.0, 1.0])),
        Path(points=torch.rand(9 + 6, 2, generator=g, dtype=torch.float64) * 30, segments=[3, 2],
             closed=[True, True], fill=torch.tensor([0.0, 0.0, 1.0, 1.0])),
    ]
    return Scene(canvas=Canvas(36, 36, (0, 0, 36, 36)), paths=paths)


def _svd_prodist(x: np.ndarray, y: np.ndarray) -> float:
    """Umeyama: the similarity s·R·x + t closest to y, by SVD; residual norm."""
    xc, yc = x - x.mean(0), y - y.mean(0)
    u, s, vt = np.linalg.svd(yc.T @ xc)
    d = np.sign(np.linalg.det(u @ vt))
    dm = np.diag([1.0, d])
    r = u @ dm @ vt
    scale = np.trace(np.diag(s) @ dm) / (xc**2).sum()
    res = yc - scale * xc @ r.T
    return math.sqrt((res**2).sum() + 1e-8)


def test_window_index_counts_and_wrap() -> None:
    idx = window_index([(6, True), (7, False)], window=4)
    assert idx.shape == (6 + 4, 4)
    assert idx[5].tolist() == [5, 0, 1, 2]  # cyclic on the closed subpath
    assert idx[6].tolist() == [6, 7, 8, 9] and idx[-1].tolist() == [9, 10, 11, 12]  # sliding, offset


def test_closed_form_matches_svd() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 4, 2))
    y = x @ np.array([[0.9, 0.3], [-0.2, 1.1]]) + rng.normal(scale=0.3, size=x.shape)
    got = procrustes_distances(torch.from_numpy(x), torch.from_numpy(y)).numpy()
    want = np.array([_svd_prodist(a, b) for a, b in zip(x, y, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_similarity_moved_paths_have_zero_loss() -> None:
    scene = _scene()
    loss = LocalProcrustes(scene, scale=224 / 36)
    moved = scene.clone()
    for k, p in enumerate(moved.paths):
        a = 0.4 + k
        rot = torch.tensor([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]], dtype=torch.float64)
        p.points = (1.7 - 0.3 * k) * p.points @ rot.T + torch.tensor([3.0 * k, -5.0], dtype=torch.float64)
    d = loss.distances(moved)
    # Only the 1e-8 floor remains (sqrt(1e-8) = 1e-4 per window), up to float64 rounding of
    # windows whose squared size is ~1e4 px².
    assert (d.square() - 1e-8).abs().max() < 1e-9
    # A shear is not a similarity: clearly positive.
    sheared = scene.clone()
    for p in sheared.paths:
        p.points = p.points @ torch.tensor([[1.0, 0.5], [0.0, 1.0]], dtype=torch.float64).T
    assert loss.distances(sheared).min() > 1e-2
    # A mirror image is not reachable by rotation either.
    mirrored = scene.clone()
    for p in mirrored.paths:
        p.points = p.points * torch.tensor([-1.0, 1.0], dtype=torch.float64)
    assert loss(mirrored) > 100 * loss(moved)


def test_gradient_matches_finite_differences() -> None:
    scene = _scene(3)
    loss = LocalProcrustes(scene, scale=2.0)
    cur = scene.clone()
    g = torch.Generator().manual_seed(5)
    pts = [(p.points + torch.randn(p.points.shape, generator=g, dtype=torch.float64)).requires_grad_(True)
           for p in cur.paths]
    value = loss(pts)
    value.backward()
    h = 1e-6
    for p in pts:
        for i in range(p.shape[0]):
            for j in range(2):
                plus = [q.detach().clone() for q in pts]
                minus = [q.detach().clone() for q in pts]
                k = next(n for n, q in enumerate(pts) if q is p)
                plus[k][i, j] += h
                minus[k][i, j] -= h
                fd = (loss(plus) - loss(minus)).item() / (2 * h)
                assert abs(fd - p.grad[i, j].item()) < 1e-5 * max(1.0, abs(fd)), (i, j, fd, p.grad[i, j])


def test_sum_over_windows_and_mean() -> None:
    scene = _scene(2)
    cur = scene.clone()
    for p in cur.paths:
        p.points = p.points + 0.5 * torch.sin(p.points)
    s = LocalProcrustes(scene)(cur)
    m = LocalProcrustes(scene, reduction="mean")(cur)
    n_windows = 12 + (7 - 3) + 15
    assert torch.isclose(s, m * n_windows)
    # Coordinates scaled by 2 before comparison: distances double.
    assert torch.isclose(LocalProcrustes(scene, scale=2.0)(cur), 2 * s, rtol=1e-6)


def test_path_weights_scale_each_paths_windows() -> None:
    """Weighted loss = Σ_paths w_p · (that path's own loss), independently computed per path."""
    scene = _scene(3)
    cur = scene.clone()
    for p in cur.paths:
        p.points = p.points + 0.7 * torch.cos(p.points)
    weights = [3.0, 1.0, 0.5]
    total = LocalProcrustes(scene, path_weights=weights)(cur)
    parts = [
        LocalProcrustes(Scene(canvas=scene.canvas, paths=[p0]))([p1.points])
        for p0, p1 in zip(scene.paths, cur.paths, strict=True)
    ]
    expect = sum(w * v for w, v in zip(weights, parts, strict=True))
    assert torch.isclose(total, expect, rtol=1e-9)
    assert not torch.isclose(total, LocalProcrustes(scene)(cur), rtol=1e-3)
    n_windows = 12 + (7 - 3) + 15
    mean = LocalProcrustes(scene, reduction="mean", path_weights=weights)(cur)
    assert torch.isclose(mean * n_windows, expect, rtol=1e-9)
    with pytest.raises(ValueError):
        LocalProcrustes(scene, path_weights=[1.0])


def test_traced_paths_get_the_traced_weight() -> None:
    scene = _scene(4)
    scene.paths[1].attrs = {"data-source": "traced"}
    assert procrustes_path_weights(scene, 4.0) == [1.0, 4.0, 1.0]
