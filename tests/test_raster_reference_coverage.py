"""The numpy twin's coverage against exact areas (polygon clipping), known shapes and a brute-force
evaluation that skips the tiling, so binning and backdrops are checked independently."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from _raster_scenes import circle_points, fill_path, poly_points, scene

import svgshade
from svgshade.raster import binning, fine, pack, tessellate
from svgshade.raster.fine import fill_contrib, fill_cov_from_acc, stroke_cov
from svgshade.raster.tessellate import TOL
from svgshade.scene import Path, Stroke


def alpha(sc, w, h=None, backend="reference") -> np.ndarray:
    return svgshade.render(sc, w, h or w, backend=backend)[..., 3].detach().numpy()


def clip_area(poly: np.ndarray, x0: float, y0: float) -> float:
    """Exact area of a polygon clipped to the pixel box [x0, x0+1]×[y0, y0+1] (Sutherland-Hodgman)."""
    pts = [tuple(p) for p in poly]
    for axis, bound, keep_less in ((0, x0, False), (0, x0 + 1, True), (1, y0, False), (1, y0 + 1, True)):
        out = []
        for i in range(len(pts)):
            a, b = pts[i], pts[(i + 1) % len(pts)]
            ina = a[axis] <= bound if keep_less else a[axis] >= bound
            inb = b[axis] <= bound if keep_less else b[axis] >= bound
            if ina:
                out.append(a)
            if ina != inb:
                t = (bound - a[axis]) / (b[axis] - a[axis])
                out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
        pts = out
        if not pts:
            return 0.0
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    return abs(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def exact_coverage(poly: np.ndarray, w: int, h: int) -> np.ndarray:
    out = np.zeros((h, w))
    x0, y0 = np.floor(poly.min(0)).astype(int)
    x1, y1 = np.ceil(poly.max(0)).astype(int)
    for py in range(max(y0, 0), min(y1, h)):
        for px in range(max(x0, 0), min(x1, w)):
            out[py, px] = clip_area(poly, px, py)
    return out


def test_square_on_half_pixel_offsets():
    sq = poly_points([[2.5, 2.5], [10.5, 2.5], [10.5, 8.5], [2.5, 8.5]])
    sc = scene([fill_path(sq, [1, 0, 0, 1])], 16, 16)
    a = alpha(sc, 16)
    expect = np.zeros((16, 16))
    expect[3:8, 3:10] = 1
    expect[2, 3:10] = expect[8, 3:10] = expect[3:8, 2] = expect[3:8, 10] = 0.5
    expect[2, 2] = expect[2, 10] = expect[8, 2] = expect[8, 10] = 0.25
    np.testing.assert_allclose(a, expect, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_convex_polygons_match_exact_clipped_areas(seed):
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 7))
    c = rng.uniform(14, 26, 2)
    r = rng.uniform(6, 14)
    poly = np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)], 1)
    if seed == 2:  # reversed orientation, partly outside the canvas on the left and top
        poly = poly[::-1] - 12
    sc = scene([fill_path(poly_points(poly.tolist()), [0, 0, 1, 1])], 40, 40)
    np.testing.assert_allclose(alpha(sc, 40), exact_coverage(poly, 40, 40), atol=1e-9)


def test_pixel_straddling_slanted_edge_and_near_vertical_edge_in_float32():
    # A near-vertical edge (slope 1e-5): the naive (F(ub) - F(ua)) / (ub - ua) loses ~3e-3 in f32.
    poly = np.array([[3.3, 1.2], [20.7, 2.9], [9.40027, 29.0], [9.4, 1.7]])
    sc = scene([fill_path(poly_points(poly.tolist(), dtype=torch.float32), [0, 0, 0, 1])], 32, 32)
    got = alpha(sc, 32)
    np.testing.assert_allclose(got, exact_coverage(poly, 32, 32), atol=2e-5)


def test_circle_area_is_pi_r_squared():
    cx, cy, r = 32.2, 31.7, 20.3
    sc = scene([fill_path(circle_points(cx, cy, r), [0, 1, 0, 1])], 64, 64)
    a = alpha(sc, 64)
    # Chords lie inside the curve by at most TOL: the area sits in [πr² − 2πr·TOL, πr²(1 + 3e-4)]
    # (the cubic circle itself bulges out by at most 2.7e-4 r).
    assert math.pi * r * r - 2 * math.pi * r * TOL <= a.sum() <= math.pi * r * r * (1 + 3e-4)
    yy, xx = np.mgrid[0:64, 0:64] + 0.5
    d = np.hypot(xx - cx, yy - cy)
    assert np.all(a[d < r - 1] == 1) and np.all(a[d > r + 1] == 0)


def _two_squares(inner_reverse: bool, rule: str, offset: float = 10.0, inner: float = 20.0):
    outer = poly_points([[4, 4], [44, 4], [44, 44], [4, 44]])
    o = 4 + offset
    sq = [[o, o], [o + inner, o], [o + inner, o + inner], [o, o + inner]]
    if inner_reverse:
        sq = sq[::-1]
    pts = torch.cat([outer, poly_points(sq)])
    return scene([Path(points=pts, segments=[4, 4], closed=[True, True],
                       fill=torch.tensor([0, 0, 0, 1.0], dtype=torch.float64), fill_rule=rule)], 48, 48)


def test_evenodd_hole_and_nonzero_winding():
    assert alpha(_two_squares(False, "evenodd"), 48).sum() == pytest.approx(1600 - 400, abs=1e-9)
    assert alpha(_two_squares(False, "nonzero"), 48).sum() == pytest.approx(1600, abs=1e-9)
    assert alpha(_two_squares(True, "nonzero"), 48).sum() == pytest.approx(1200, abs=1e-9)
    assert alpha(_two_squares(True, "evenodd"), 48).sum() == pytest.approx(1200, abs=1e-9)


def test_nonzero_overlap_counts_once_and_evenodd_cancels():
    a = [[2.5, 2.5], [22.5, 2.5], [22.5, 22.5], [2.5, 22.5]]
    # Edges cross on pixel boundaries, where accumulated winding is exact (inside a pixel two
    # crossing edges of one path overlap-count their shared area, as in any winding rasterizer).
    b = [[12, 12], [32, 12], [32, 32], [12, 32]]
    pts = torch.cat([poly_points(a), poly_points(b)])
    overlap = 10.5 * 10.5
    for rule, area in (("nonzero", 800 - overlap), ("evenodd", 800 - 2 * overlap)):
        sc = scene([Path(points=pts, segments=[4, 4], closed=[True, True],
                         fill=torch.tensor([0, 0, 0, 1.0], dtype=torch.float64), fill_rule=rule)], 40, 40)
        assert alpha(sc, 40).sum() == pytest.approx(area, abs=1e-9)


def _stroke_line(p0, p1, width, cap):
    pts = torch.tensor([p0, [p0[0] + (p1[0] - p0[0]) / 3, p0[1] + (p1[1] - p0[1]) / 3],
                        [p0[0] + 2 * (p1[0] - p0[0]) / 3, p0[1] + 2 * (p1[1] - p0[1]) / 3], p1],
                       dtype=torch.float64)
    st = Stroke(color=torch.tensor([0, 0, 0, 1.0], dtype=torch.float64),
                width=torch.tensor(float(width), dtype=torch.float64), linecap=cap)
    return Path(points=pts, segments=[1], closed=[False], fill=None, stroke=st)


@pytest.mark.parametrize("cap,ext", [("butt", 0.0), ("square", 2.0)])
def test_axis_aligned_stroke_is_exact_box_area(cap, ext):
    # Stroke from x = 5.25 to 30.75 at y = 16.5, width 4: the box [5.25-ext, 30.75+ext] x [14.5, 18.5].
    a = alpha(scene([_stroke_line([5.25, 16.5], [30.75, 16.5], 4, cap)], 40, 32), 40, 32)
    box = np.array([[5.25 - ext, 14.5], [30.75 + ext, 14.5], [30.75 + ext, 18.5], [5.25 - ext, 18.5]])
    np.testing.assert_allclose(a, exact_coverage(box, 40, 32), atol=1e-12)


def test_round_cap_area_and_thin_stroke_coverage():
    a = alpha(scene([_stroke_line([8.0, 16.0], [28.0, 16.0], 6, "round")], 40, 32), 40, 32)
    assert a.sum() == pytest.approx(20 * 6 + math.pi * 9, rel=0.01)
    thin = alpha(scene([_stroke_line([10.5, 2.0], [10.5, 30.0], 0.5, "butt")], 20, 32), 20, 32)
    np.testing.assert_allclose(thin[5:25, 10], 0.5, atol=1e-12)
    assert thin[5:25].sum() == pytest.approx(20 * 0.5, abs=1e-9)


def test_tessellate_follows_wang_bound_and_keeps_ends_exact():
    rng = np.random.default_rng(3)
    cubics = rng.uniform(-20, 80, (30, 8))
    cubics[0] = [1, 1, 2, 2, 3, 3, 4, 4]  # straight: one line
    flags = rng.integers(0, 4, 30).astype(np.int32)
    t = tessellate(cubics, flags, 64, 64)
    c = cubics.reshape(-1, 4, 2)
    m = np.maximum(np.linalg.norm(c[:, 0] - 2 * c[:, 1] + c[:, 2], axis=1),
                   np.linalg.norm(c[:, 1] - 2 * c[:, 2] + c[:, 3], axis=1))
    n = np.clip(np.ceil(np.sqrt(0.75 * m / TOL)), 1, 64)
    n = np.where(np.linalg.norm(c[:, 3] - c[:, 0], axis=1) >= 2, np.maximum(n, 2), n)
    np.testing.assert_array_equal(t["seg_count"], n)
    assert t["seg_count"][0] == 2 and t["seg_count"][1:].min() >= 1
    first = t["line_offset"]
    last = first + t["seg_count"] - 1
    np.testing.assert_array_equal(t["lines"][first, :2], c[:, 0])
    np.testing.assert_array_equal(t["lines"][last, 2:], c[:, 3])
    np.testing.assert_array_equal(t["line_flags"][first] & 1, flags & 1)
    np.testing.assert_array_equal(t["line_flags"][last] & 2, flags & 2)
    # Chord error of each line at its midpoint parameter stays under TOL.
    tm = t["line_t"].mean(1)
    s = 1 - tm
    b = np.stack([s ** 3, 3 * s * s * tm, 3 * s * tm * tm, tm ** 3], 1)
    mid = np.einsum("lk,lkd->ld", b, c[t["line_seg"]])
    chord = (t["lines"][:, :2] + t["lines"][:, 2:]) / 2
    assert np.all(np.linalg.norm(mid - chord, axis=1) <= TOL + 1e-9)


def _brute_force(sc, w, h):
    """Composite without tiles: every line of an item against every pixel."""
    pk = pack(sc, w, h)
    cub = pk["cubics"].detach().numpy()
    t = tessellate(cub, pk["seg_flags"].numpy(), w, h)
    items = pk["items"].numpy()
    col = pk["item_color"].detach().numpy()
    wid = pk["item_width"].detach().numpy()
    item_of_line = pk["seg_item"].numpy()[t["line_seg"]]
    py, px = np.mgrid[0:h, 0:w].astype(np.float64)
    img = np.zeros((h, w, 4))
    for k in range(items.shape[0]):
        ln = t["lines"][item_of_line == k]
        if items[k, 0] == 2:
            cov = np.zeros((h, w))
            for l, fl in zip(ln, t["line_flags"][item_of_line == k], strict=True):
                cov = np.maximum(cov, stroke_cov(*l, px + 0.5, py + 0.5, wid[k] / 2, fl, items[k, 2]))
        else:
            acc = np.zeros((h, w))
            for l in ln:
                acc += fill_contrib(*l, px, py)
            cov = fill_cov_from_acc(acc, items[k, 0] == 1)
        a = col[k, 3] * cov
        img = np.concatenate([col[k, :3] * a[..., None], a[..., None]], -1) + (1 - a[..., None]) * img
    return img


def test_tiled_fine_matches_brute_force_without_tiles():
    from _raster_scenes import random_scene

    sc = random_scene(5, 7, 60)
    # Move one path partly off the left and top edges, one off the right, canvas not a tile multiple.
    sc.paths[0].points = sc.paths[0].points - torch.tensor([40.0, 25.0], dtype=torch.float64)
    sc.paths[1].points = sc.paths[1].points + torch.tensor([30.0, 0.0], dtype=torch.float64)
    w, h = 70, 45
    sc.canvas.view_box = (0, 0, w, h)
    pk = pack(sc, w, h)
    t = tessellate(pk["cubics"].detach().numpy(), pk["seg_flags"].numpy(), w, h)
    args = (t["lines"], t["line_seg"], t["line_flags"], pk["seg_item"].numpy(), pk["items"].numpy(),
            pk["item_width"].detach().numpy(), w, h)
    b = binning(*args)
    img = fine(b, t["lines"], t["line_flags"], pk["items"].numpy(), pk["item_color"].detach().numpy(),
               pk["item_width"].detach().numpy(), pk["paints"].numpy(), w, h)
    np.testing.assert_allclose(img, _brute_force(sc, w, h), atol=1e-10)
    starts = b["tile_start"]
    for i in range(len(starts) - 1):  # references sorted ascending within each path-tile
        refs = b["tile_refs"][starts[i]:starts[i + 1]]
        assert np.all(np.diff(refs) > 0)


def test_backdrop_matches_its_definition():
    from _raster_scenes import random_scene

    sc = random_scene(9, 4, 80, strokes=False)
    w = h = 80
    pk = pack(sc, w, h)
    t = tessellate(pk["cubics"].detach().numpy(), pk["seg_flags"].numpy(), w, h)
    items = pk["items"].numpy()
    b = binning(t["lines"], t["line_seg"], t["line_flags"], pk["seg_item"].numpy(), items,
                pk["item_width"].detach().numpy(), w, h)
    item_of_line = pk["seg_item"].numpy()[t["line_seg"]]
    for k in range(items.shape[0]):
        tx0, ty0, tx1, ty1 = b["item_bbox"][k]
        ln = t["lines"][item_of_line == k]
        cmax = np.clip(np.floor(np.maximum(ln[:, 0], ln[:, 2]) / 16), tx0, tx1 - 1)
        for ty in range(ty0, ty1):
            for tx in range(tx0, tx1):
                pt = b["item_tile_offset"][k] + (ty - ty0) * (tx1 - tx0) + (tx - tx0)
                for r in range(16):
                    y = 16 * ty + r
                    dy = np.clip(ln[:, 3], y, y + 1) - np.clip(ln[:, 1], y, y + 1)
                    want = dy[cmax < tx].sum()
                    assert b["tile_backdrop"][pt, r] == pytest.approx(want, abs=1e-9)


def test_fill_larger_than_canvas_covers_it_all():
    # Only the left edge stays on the canvas side (top/bottom above/below, right edge past W).
    big = fill_path(poly_points([[-10, -10], [200, -10], [200, 200], [-10, 200]]), [0, 0, 0, 1])
    np.testing.assert_allclose(alpha(scene([big], 40, 40), 40), 1.0, atol=1e-12)
    # Left edge wholly left of the canvas as well: only "right of the canvas" lines remain.
    big2 = fill_path(poly_points([[-50, -10], [200, -10], [200, 30.5], [-50, 30.5]]), [0, 0, 0, 1])
    a = alpha(scene([big2], 40, 40), 40)
    np.testing.assert_allclose(a[:30], 1.0, atol=1e-12)
    np.testing.assert_allclose(a[30], 0.5, atol=1e-12)
    np.testing.assert_allclose(a[31:], 0.0, atol=1e-12)
