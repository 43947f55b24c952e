"""Vector-level metrics: Sim_s against scipy and known transforms, Smooth against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.distance import directed_hausdorff

from svgshade.errors import InputError
from svgshade.metrics import (
    curvature_variation_terms,
    hausdorff,
    path_curvature_variation,
    shape_similarity,
    smoothness,
)
from svgshade.scene import Canvas, Path, Scene


def scene_of(paths: list[Path], view_box: tuple[float, float, float, float] = (0, 0, 1, 1)) -> Scene:
    return Scene(Canvas(view_box[2], view_box[3], view_box), paths)


def closed_path(points: np.ndarray) -> Path:
    pts = torch.tensor(np.asarray(points), dtype=torch.float32)
    return Path(points=pts, segments=[len(pts) // 3], closed=[True], fill=torch.tensor([0.2, 0.4, 0.6, 1.0]))


def circle_points(r: float = 0.3, c: tuple[float, float] = (0.5, 0.5), n: int = 4, phase: float = 0.0
                  ) -> np.ndarray:
    """A closed path of n cubic arcs approximating a circle (handle length 4/3·tan(θ/4)·r)."""
    out = []
    for i in range(n):
        a0, a1 = phase + 2 * math.pi * i / n, phase + 2 * math.pi * (i + 1) / n
        h = 4 / 3 * math.tan((a1 - a0) / 4) * r
        p0 = np.array([math.cos(a0), math.sin(a0)]) * r + c
        p3 = np.array([math.cos(a1), math.sin(a1)]) * r + c
        t0, t1 = np.array([-math.sin(a0), math.cos(a0)]), np.array([-math.sin(a1), math.cos(a1)])
        out += [p0, p0 + h * t0, p3 - h * t1]
    return np.array(out)


def polygon_points(vertices: list[tuple[float, float]], handles: str = "thirds") -> np.ndarray:
    """Straight cubic segments; handles at 1/3 and 2/3, or collapsed onto the ends."""
    v = np.asarray(vertices, dtype=np.float64)
    out = []
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        if handles == "thirds":
            out += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
        else:
            out += [a, a, b]
    return np.array(out)


# --------------------------------------------------------------------------------------------------
# Sim_s
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hausdorff_matches_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.random((int(rng.integers(5, 200)), 2))
    b = rng.random((int(rng.integers(5, 200)), 2)) * 1.3 - 0.1
    ref = max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0])
    assert hausdorff(a, b) == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hausdorff_equals_the_kd_tree_exactly_in_any_blocks(seed: int) -> None:
    """The brute-force blocks give scipy k-d tree's value to the bit (Sim_s did not move when
    it replaced the tree), whatever the block size (a block of 7 pairs crosses rows)."""
    from scipy.spatial import cKDTree

    from svgshade.metrics import _directed_sq

    rng = np.random.default_rng(seed)
    a = rng.random((int(rng.integers(1, 300)), 2)) * 2 - 0.5
    b = rng.random((int(rng.integers(1, 300)), 2))
    tree = max(cKDTree(b).query(a, k=1)[0].max(), cKDTree(a).query(b, k=1)[0].max())
    assert hausdorff(a, b) == float(tree)
    for block in (7, len(b), 1 << 22):
        assert float(np.sqrt(max(_directed_sq(a, b, block), _directed_sq(b, a, block)))) == float(tree)


def test_sim_s_shift_by_a_tenth_of_the_canvas() -> None:
    pts = circle_points(r=0.3, n=2)  # 6 control points, at least 0.3 apart
    ex = scene_of([closed_path(pts)])
    moved = scene_of([closed_path(pts + [0.1, 0.0])])
    assert shape_similarity(ex, moved) == pytest.approx(0.9, abs=1e-6)
    assert shape_similarity(moved, ex) == pytest.approx(0.9, abs=1e-6)
    assert shape_similarity(ex, ex) == 1.0


def test_sim_s_normalizes_each_scene_by_its_viewbox() -> None:
    pts = circle_points(r=0.3, n=2)
    # The exemplar in a 36-unit viewBox at an offset, the result in 224 units: the same drawing.
    ex = scene_of([closed_path(pts * 36 + [10, 20])], (10, 20, 36, 36))
    res = scene_of([closed_path(pts * 224)], (0, 0, 224, 224))
    assert shape_similarity(ex, res) == pytest.approx(1.0, abs=1e-6)
    res_shifted = scene_of([closed_path(pts * 224 + [0, 22.4])], (0, 0, 224, 224))
    assert shape_similarity(ex, res_shifted) == pytest.approx(0.9, abs=1e-5)


def test_sim_s_non_square_canvas_uses_the_longer_side() -> None:
    pts = circle_points(r=0.2, n=2) * [200, 100]  # ellipse-ish in a 200 × 100 viewBox
    ex = scene_of([closed_path(pts)], (0, 0, 200, 100))
    down = scene_of([closed_path(pts + [0, 20])], (0, 0, 200, 100))  # 20 units = 0.1 of the longer side
    assert shape_similarity(ex, down) == pytest.approx(0.9, abs=1e-6)


def test_sim_s_empty_scene_is_an_input_error() -> None:
    with pytest.raises(InputError, match="result SVG has no paths"):
        shape_similarity(scene_of([closed_path(circle_points())]), scene_of([]))


# --------------------------------------------------------------------------------------------------
# Smooth
# --------------------------------------------------------------------------------------------------


def test_circle_is_smooth_and_invariant() -> None:
    base = smoothness(scene_of([closed_path(circle_points())]))
    assert base is not None and 0.99 < base <= 1.0  # four cubics: curvature varies slightly
    finer = smoothness(scene_of([closed_path(circle_points(n=8))]))
    assert finer is not None and finer > 0.9995 > base  # a closer circle approximation
    # Scale, rotation and translation do not change it.
    small = smoothness(scene_of([closed_path(circle_points(r=0.01, c=(0.2, 0.7), phase=0.7))]))
    assert small == pytest.approx(base, abs=1e-5)  # float32 control points


def test_polygons_match_the_closed_form() -> None:
    """A corner of angle φ between straight runs adds 2|φ|; divided by the segment count."""
    square = [(0.1, 0.1), (0.9, 0.1), (0.9, 0.9), (0.1, 0.9)]
    for handles in ("thirds", "collapsed"):
        s = smoothness(scene_of([closed_path(polygon_points(square, handles))]))
        assert s == pytest.approx(1 / (1 + 4 * math.pi / 4), abs=1e-9), handles
    hexagon = [(0.5 + 0.4 * math.cos(a), 0.5 + 0.4 * math.sin(a)) for a in np.arange(6) * math.pi / 3]
    s6 = smoothness(scene_of([closed_path(polygon_points(hexagon))]))
    assert s6 == pytest.approx(1 / (1 + 6 * 2 * (math.pi / 3) / 6), abs=1e-6)
    both = smoothness(scene_of([closed_path(polygon_points(square)), closed_path(circle_points())]))
    v_circle = 1 / smoothness(scene_of([closed_path(circle_points())])) - 1
    assert both == pytest.approx(1 / (1 + (math.pi + v_circle) / 2), abs=1e-9)


def test_open_polyline_with_one_corner() -> None:
    pts = torch.tensor([[0.1, 0.1], [0.3, 0.1], [0.5, 0.1], [0.7, 0.1], [0.7, 0.3], [0.7, 0.5], [0.7, 0.7]])
    path = Path(points=pts, segments=[2], closed=[False], fill=None)
    sc = scene_of([path])
    # 33 samples along 2 segments; the right angle adds π, the straight runs nothing.
    assert path_curvature_variation(path, sc) == pytest.approx(math.pi / 2, abs=1e-9)
    straight = Path(points=torch.tensor([[0.1, 0.1], [0.2, 0.1], [0.3, 0.1], [0.4, 0.1]]), segments=[1],
                    closed=[False], fill=None)
    assert smoothness(scene_of([straight])) == 1.0


def test_noise_lowers_smoothness() -> None:
    rng = np.random.default_rng(0)
    clean = circle_points(n=8)
    values = [smoothness(scene_of([closed_path(clean)]))]
    for sigma in (0.003, 0.01, 0.03):
        values.append(smoothness(scene_of([closed_path(clean + rng.normal(0, sigma, clean.shape))])))
    assert all(a > b for a, b in zip(values, values[1:], strict=False)), values
    assert values[-1] < 0.6


def test_curvature_terms_of_a_sampled_circle_vanish() -> None:
    t = np.linspace(0, 2 * math.pi, 50, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], 1) * 3.0
    assert np.abs(curvature_variation_terms(ring, closed=True)).max() < 1e-12


def test_non_finite_points_are_an_input_error() -> None:
    pts = circle_points()
    pts[2, 0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        smoothness(scene_of([closed_path(pts)]))
    with pytest.raises(InputError, match="not finite"):
        shape_similarity(scene_of([closed_path(circle_points())]), scene_of([closed_path(pts)]))


def test_degenerate_paths_are_skipped() -> None:
    dot = Path(points=torch.full((3, 2), 0.5), segments=[1], closed=[True], fill=torch.ones(4))
    assert smoothness(scene_of([dot])) is None
    sq = closed_path(polygon_points([(0.1, 0.1), (0.9, 0.1), (0.9, 0.9), (0.1, 0.9)]))
    assert smoothness(scene_of([dot, sq])) == pytest.approx(1 / (1 + math.pi), abs=1e-9)


def test_real_clipart_noise_lowers_smoothness(shared_data) -> None:
    from svgshade.svg import load_svg

    files = sorted((shared_data / "twemoji").glob("*.svg"))[:5]
    assert files
    rng = np.random.default_rng(1)
    for f in files:
        scene = load_svg(f)
        s0 = smoothness(scene)
        assert s0 is not None and 0 < s0 <= 1
        noisy = scene.clone()
        size = max(scene.canvas.view_box[2:])
        for p in noisy.paths:
            p.points = p.points + torch.from_numpy(rng.normal(0, 0.01 * size, p.points.shape)).float()
        assert smoothness(noisy) < s0, f.name
