"""Exact strokes (``svgshade/raster/stroke_expand.py``): outline geometry, gradients, backends, resvg.

Geometry is checked three independent ways: analytic join / cap areas (differences of the
outline's signed area, which add piece by piece), the union area against Skia's stroker
(``skia-pathops``, a different algorithm: offset quads and conics), and renders against resvg's
own stroke tests with the project's pass criterion. Gradients: central finite differences of the
float64 reference backend.
"""

from __future__ import annotations

import math
from pathlib import Path as FsPath

import numpy as np
import pytest
import torch
from _raster_scenes import scene
from test_render_gradients import fd_check

import svgshade
from svgshade.raster import pack, stroke_expand
from svgshade.raster.stroke_expand import MEASURE_TOL, STRAIGHT, dash_intervals, measure_knots, outline_area
from svgshade.scene import Path, Stroke


def stroked(pts, width, join="miter", cap="butt", ml=4.0, closed=False, segments=None, dash=None,
            offset=0.0, color=(0.1, 0.3, 0.8, 0.9)) -> Path:
    pts = torch.tensor(pts, dtype=torch.float64)
    n = segments if segments is not None else [(pts.shape[0] - (0 if closed else 1)) // 3]
    return Path(points=pts, segments=n, closed=[closed] if isinstance(closed, bool) else closed, fill=None,
                stroke=Stroke(color=torch.tensor(color, dtype=torch.float64),
                              width=torch.tensor(float(width), dtype=torch.float64), linecap=cap,
                              linejoin=join, miterlimit=ml,
                              dasharray=None if dash is None else tuple(dash), dashoffset=offset))


def polyline(xy: list[tuple[float, float]], closed: bool = False) -> list[list[float]]:
    """Straight cubics through the points (handles at 1/3, 2/3), in Path's layout."""
    ring = list(xy) + ([xy[0]] if closed else [])
    out: list[list[float]] = []
    for (x0, y0), (x1, y1) in zip(ring[:-1], ring[1:], strict=True):
        dx, dy = x1 - x0, y1 - y0
        out += [[x0, y0], [x0 + dx / 3, y0 + dy / 3], [x0 + 2 * dx / 3, y0 + 2 * dy / 3]]
    if not closed:
        out.append(list(ring[-1]))
    return out


def area(path: Path) -> float:
    """Signed outline area, orientation removed (join and cap pieces add to it one by one)."""
    return abs(outline_area(outline_lines(path)))


def outline_lines(path: Path, size: int = 100) -> np.ndarray:
    """The outline lines [M, 4] of one stroked path (pixel space = user space here)."""
    pk = pack(scene([path], size, size), size, size)
    assert pk["items"][0, 0] == 0 and (pk["seg_flags"].numpy() == STRAIGHT).all()
    c = pk["cubics"].detach().numpy().reshape(-1, 4, 2)
    return np.concatenate([c[:, 0], c[:, 3]], 1)


def union_area(lines: np.ndarray) -> float:
    """Area of the nonzero-filled line soup (contours are runs of connected lines), by Skia."""
    pathops = pytest.importorskip("pathops")
    p = pathops.Path()
    prev = None
    for x0, y0, x1, y1 in lines:
        if prev is None or (x0, y0) != prev:
            if prev is not None:
                p.close()
            p.moveTo(float(x0), float(y0))
        p.lineTo(float(x1), float(y1))
        prev = (x1, y1)
    p.close()
    p.fillType = pathops.FillType.WINDING
    p.simplify()
    return abs(p.area)


def skia_area(path: Path) -> float:
    pathops = pytest.importorskip("pathops")
    from svgshade.svg.clip import stroke_outline

    pts = path.points.detach().numpy()
    subs, at = [], 0
    for n, c in zip(path.segments, path.closed, strict=True):
        k = 3 * n + (0 if c else 1)
        subs.append((pts[at:at + k], c))
        at += k
    st = path.stroke
    o = stroke_outline(subs, float(st.width), st.linecap, st.linejoin, st.miterlimit)
    q = pathops.Path()
    q.addPath(o)
    q.fillType = pathops.FillType.WINDING
    q.simplify()
    return abs(q.area)


# ------------------------------------------------------------------------------ analytic areas
PHI = 2.3  # turn angle of the V (rad)
L = 40.0
H = 5.0  # half width


def v_shape(join: str, ml: float = 4.0, cap: str = "butt") -> Path:
    b = (50.0, 30.0)
    a = (b[0] - L, b[1])
    c = (b[0] + L * math.cos(PHI), b[1] + L * math.sin(PHI))
    return stroked(polyline([a, b, c]), 2 * H, join=join, cap=cap, ml=ml)


def test_join_areas_are_the_analytic_wedges() -> None:
    bevel = area(v_shape("bevel"))
    wedge_bevel = 0.5 * H * H * math.sin(PHI)
    kite = H * H * math.tan(PHI / 2)  # the miter wedge
    ratio = 1 / math.cos(PHI / 2)  # 2.46
    miter = area(v_shape("miter", ml=3.0))
    assert math.isclose(miter - bevel, kite - wedge_bevel, rel_tol=1e-9)
    # over the limit: miter falls back to bevel; miter-clip cuts the kite at ml·h from the vertex
    over = area(v_shape("miter", ml=2.0))
    assert math.isclose(over, bevel, rel_tol=1e-12)
    clip = area(v_shape("miter-clip", ml=2.0))
    tip = H * ratio - 2.0 * H
    clipped_kite = kite - tip * tip / math.tan(PHI / 2)
    assert math.isclose(clip - bevel, clipped_kite - wedge_bevel, rel_tol=1e-9)
    # under the limit miter-clip is the miter; arcs is drawn as miter
    assert math.isclose(area(v_shape("miter-clip", ml=3.0)), miter, rel_tol=1e-12)
    assert math.isclose(area(v_shape("arcs", ml=3.0)), miter, rel_tol=1e-12)
    # round: the circular sector, polygonal within TOL of the arc
    rnd = area(v_shape("round"))
    sector = 0.5 * H * H * PHI
    assert abs((rnd - bevel) - (sector - wedge_bevel)) <= stroke_expand.TOL * H * PHI
    assert rnd - bevel < sector - wedge_bevel


def test_cap_areas() -> None:
    butt = area(v_shape("bevel", cap="butt"))
    square = area(v_shape("bevel", cap="square"))
    rnd = area(v_shape("bevel", cap="round"))
    assert math.isclose(square - butt, 2 * (2 * H * H), rel_tol=1e-9)
    assert 0 < math.pi * H * H - (rnd - butt) <= stroke_expand.TOL * 2 * math.pi * H


def test_stroke_area_of_a_straight_segment_is_exact() -> None:
    lines = outline_lines(stroked(polyline([(10.3, 20.1), (70.6, 61.7)]), 7.0))
    assert math.isclose(abs(outline_area(lines)), 7.0 * math.hypot(60.3, 41.6), rel_tol=1e-12)


# ------------------------------------------------------------------------------ against Skia
CURVES = {
    "s-curve": [[10, 60], [30, 0], [60, 100], [90, 40]],
    "tight-loop": [[20, 50], [90, 10], [90, 90], [30, 45]],  # curvature radius below the half width
    "cusp": [[10, 50], [90, 80], [10, 80], [90, 50]],
}


@pytest.mark.parametrize("join", ["miter", "bevel", "round"])
@pytest.mark.parametrize("cap", ["butt", "round", "square"])
def test_union_area_matches_skia_on_polylines(join: str, cap: str) -> None:
    xy = [(12, 15), (80, 22), (30, 45), (85, 60), (70, 90), (20, 70), (22, 68)]
    p = stroked(polyline(xy), 9.0, join=join, cap=cap, ml=3.0)
    ours, skia = union_area(outline_lines(p)), skia_area(p)
    assert abs(ours - skia) <= 2e-3 * skia, (ours, skia)


def winding_grid(lines: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Winding number of the line soup at every grid point (xs × ys), by crossings of each row."""
    g = xs[1] - xs[0]
    crossings = np.zeros((len(ys), len(xs) + 1), np.int64)
    x0, y0, x1, y1 = lines.T
    for k in np.nonzero(y0 != y1)[0]:
        j = np.nonzero((ys >= min(y0[k], y1[k])) & (ys < max(y0[k], y1[k])))[0]
        xi = x0[k] + (ys[j] - y0[k]) * (x1[k] - x0[k]) / (y1[k] - y0[k])
        col = np.clip(np.ceil((xi - xs[0]) / g).astype(np.int64), 0, len(xs))
        np.add.at(crossings, (j, col), 1 if y1[k] > y0[k] else -1)
    return np.cumsum(crossings[:, ::-1], axis=1)[:, ::-1][:, 1:]  # crossings right of each point


@pytest.mark.parametrize(("name", "width"), [("s-curve", 3.0), ("s-curve", 16.0), ("tight-loop", 16.0),
                                             ("cusp", 16.0)])
def test_round_stroke_of_a_curve_is_the_distance_set(name: str, width: float) -> None:
    """Round joins and caps: the stroke is exactly {x : dist(x, curve) ≤ w/2}. On a 0.25 px grid the
    outline's nonzero region and the distance set differ only within TOL of the boundary."""
    from scipy.spatial import cKDTree

    c = np.asarray(CURVES[name], float)
    t = np.linspace(0, 1, 4001)[:, None]
    curve = (1 - t) ** 3 * c[0] + 3 * (1 - t) ** 2 * t * c[1] + 3 * (1 - t) * t * t * c[2] + t ** 3 * c[3]
    g = 0.25
    xs = ys = np.arange(0, 100, g) + g / 2
    X, Y = np.meshgrid(xs, ys)
    dist, _ = cKDTree(curve).query(np.stack([X.ravel(), Y.ravel()], 1))
    ref = (dist <= width / 2).reshape(X.shape)
    ours = winding_grid(outline_lines(stroked(CURVES[name], width, join="round", cap="round")), xs, ys) != 0
    length = float(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum())
    perimeter = 2 * length + math.pi * width
    assert (ref ^ ours).sum() * g * g <= stroke_expand.TOL * perimeter
    assert abs(int(ours.sum()) - int(ref.sum())) * g * g <= 2e-3 * ref.sum() * g * g


def test_closed_subpaths() -> None:
    sq = stroked(polyline([(20, 20), (80, 20), (80, 80), (20, 80)], closed=True), 10.0, closed=True)
    # a closed square with miter joins: the ring between the 70² and 50² squares
    assert math.isclose(union_area(outline_lines(sq)), 70 * 70 - 50 * 50, rel_tol=1e-9)
    k = 30 * 0.5523
    circ = stroked([[80, 50], [80, 50 + k], [50 + k, 80], [50, 80], [50 - k, 80], [20, 50 + k], [20, 50],
                    [20, 50 - k], [50 - k, 20], [50, 20], [50 + k, 20], [80, 50 - k]], 6.0, closed=True)
    assert math.isclose(union_area(outline_lines(circ)), math.pi * (33 ** 2 - 27 ** 2), rel_tol=1e-3)


# ------------------------------------------------------------------------------ dashes
def test_dash_intervals_follow_the_spec() -> None:
    assert dash_intervals(10.0, [3.0, 1.0], 0.0) == [(0.0, 3.0), (4.0, 7.0), (8.0, 10.0)]
    # an odd list repeats: 3 1 2 → 3 on, 1 off, 2 on, 3 off, 1 on, 2 off
    assert dash_intervals(12.0, [3.0, 1.0, 2.0], 0.0) == [(0.0, 3.0), (4.0, 6.0), (9.0, 10.0)]
    # the offset shifts the start into the pattern; a negative one works backwards
    assert dash_intervals(10.0, [3.0, 1.0], 1.0) == [(0.0, 2.0), (3.0, 6.0), (7.0, 10.0)]
    assert dash_intervals(10.0, [3.0, 1.0], -1.0) == [(1.0, 4.0), (5.0, 8.0), (9.0, 10.0)]
    # zero-length dashes are dots (at both ends too)
    assert dash_intervals(10.0, [0.0, 5.0], 0.0) == [(0.0, 0.0), (5.0, 5.0), (10.0, 10.0)]


def test_dash_measure_is_skias_chord_sum() -> None:
    """Dashes are laid along Skia's contour measure (resvg's and Chromium's): a cubic is halved
    while a control point is over MEASURE_TOL (L∞) from its chord's thirds, and each leaf counts
    its chord. On a quarter circle of radius 105 px (resvg's dashed-circle tests at 300 px) that
    is a chord sum at dyadic t, every leaf within the tolerance, shorter than the arc; a straight
    cubic measures its length exactly."""
    from svgshade.svg.shapes import _split

    r = 105.0
    k = 4.0 * (np.sqrt(2.0) - 1.0) / 3.0
    c = np.array([[r, 0.0], [r, k * r], [k * r, r], [0.0, r]])
    kc, t, fp = measure_knots(c[None])
    assert np.all(kc == 0)
    assert t[0] == 0.0 and t[-1] == 1.0 and np.all(np.diff(t) > 0)
    assert np.all((t * 2 ** 10) % 1 == 0)  # dyadic: halvings
    pts = ((1 - t) ** 3)[:, None] * c[0] + (3 * (1 - t) ** 2 * t)[:, None] * c[1] \
        + (3 * (1 - t) * t * t)[:, None] * c[2] + (t ** 3)[:, None] * c[3]
    np.testing.assert_allclose(fp, np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    for t0, t1 in zip(t[:-1], t[1:], strict=True):
        q = _split(c, t0, t1)
        third = np.abs(q[1] - (q[0] + (q[3] - q[0]) / 3)).max()
        two = np.abs(q[2] - (q[0] + (q[3] - q[0]) * 2 / 3)).max()
        assert max(third, two) <= MEASURE_TOL
    assert np.pi * r / 2 - fp[-1] > 0.05  # measured 0.089 px short of the arc on a quarter
    assert len(measure_knots(c[None], MEASURE_TOL * 4)[0]) < len(t)
    line = np.array([[[0.0, 0.0], [10.0, 5.0], [20.0, 10.0], [30.0, 15.0]]])
    np.testing.assert_allclose(measure_knots(line)[2][-1], np.hypot(30.0, 15.0))


def test_dashed_segment_areas() -> None:
    line = polyline([(10.0, 50.0), (90.0, 50.0)])  # length 80
    d = outline_lines(stroked(line, 4.0, dash=[10, 5]))  # dashes 0-10, 15-25, ... 75-80
    assert math.isclose(union_area(d), 4.0 * (5 * 10 + 5), rel_tol=1e-9)
    sq = outline_lines(stroked(line, 4.0, cap="square", dash=[0, 20]))  # 5 squares of side 4
    assert math.isclose(union_area(sq), 5 * 16, rel_tol=1e-9)
    dots = outline_lines(stroked(line, 4.0, cap="round", dash=[0, 20]))
    assert 0 < 5 * math.pi * 4 - union_area(dots) <= 5 * stroke_expand.TOL * 2 * math.pi * 2
    assert len(outline_lines(stroked(line, 4.0, cap="butt", dash=[0, 20]))) == 0  # butt dots: nothing
    # closed: the dash through the start is one piece with a miter join at that corner; the
    # other corners are dash ends with butt caps (as resvg's stroke-dasharray/n-0 reference)
    sq_ring = stroked(polyline([(20, 20), (80, 20), (80, 80), (20, 80)], closed=True), 10.0, closed=True,
                      dash=[60, 0])
    assert math.isclose(union_area(outline_lines(sq_ring)), 70 * 70 - 50 * 50 - 3 * 25, rel_tol=1e-9)


def test_pack_turns_strokes_into_fill_items() -> None:
    p = stroked(polyline([(1, 1), (8, 1), (12, 3)]), 2.0, cap="square")
    p.fill = torch.tensor([1, 0, 0, 1.0], dtype=torch.float64)
    pk = pack(scene([p], 20, 20), 40, 40)  # scale 2
    np.testing.assert_array_equal(pk["items"].numpy(), [[0, -1, 0, 0], [0, -1, 0, 0]])
    assert pk["item_width"].tolist() == [0.0, 0.0]
    items = pk["seg_item"].numpy()
    flags = pk["seg_flags"].numpy()
    assert (flags[items == 0] == 0).all() and (flags[items == 1] == STRAIGHT).all()
    c = pk["cubics"].detach().numpy().reshape(-1, 4, 2)[items == 1]
    np.testing.assert_allclose(c[:, 1], c[:, 0] + (c[:, 3] - c[:, 0]) / 3)
    # outline in pixels: width 4, square caps of 2 px
    lines = np.concatenate([c[:, 0], c[:, 3]], 1)
    assert math.isclose(union_area(lines), union_area(outline_lines(stroked(
        polyline([(2, 2), (16, 2), (24, 6)]), 4.0, cap="square"), 40)), rel_tol=1e-12)
    with stroke_expand.ramp_strokes():
        assert pack(scene([p], 20, 20), 40, 40)["items"][1, 0] == 2


# ------------------------------------------------------------------------------ gradients
GRAD_CASES = {
    "miter": dict(join="miter", cap="butt"),
    "miter-clip": dict(join="miter-clip", cap="square", ml=1.5),
    "bevel": dict(join="bevel", cap="round"),
    "round": dict(join="round", cap="square"),
    "dashes": dict(join="miter", cap="round", dash=[4.3, 2.1], offset=1.7),
}


@pytest.mark.parametrize("case", sorted(GRAD_CASES))
def test_gradients_match_finite_differences(case: str) -> None:
    kw = GRAD_CASES[case]
    pts = [[5.3, 6.1], [20.2, 3.3], [12.7, 25.1], [30.4, 20.2], [31.1, 28.3], [18.2, 30.9], [9.6, 33.4]]
    p = stroked(pts, 3.3, **kw)
    q = stroked(polyline([(6.2, 36.3), (20.4, 37.1), (14.3, 27.6)]), 2.6, **kw)
    sc = scene([p, q], 40, 40)
    kinds = fd_check(sc, 40, 6, seed=3, background="white")
    assert kinds == {"points", "stroke_color", "stroke_width"}


# ------------------------------------------------------------------------------ backends
def _has_gl() -> bool:
    from svgshade.errors import RenderError
    from svgshade.raster import gl

    try:
        gl.context()
        return True
    except RenderError:
        return False


@pytest.mark.skipif(not _has_gl(), reason="no OpenGL 4.3 context over EGL")
def test_shader_matches_reference_on_strokes() -> None:
    paths = [stroked(CURVES["tight-loop"], 9.0, join="round", cap="round"),
             stroked(polyline([(10, 10), (60, 15), (20, 40), (90, 90)]), 6.0, join="miter", cap="square"),
             stroked(CURVES["s-curve"], 4.0, join="bevel", cap="butt", dash=[7, 3, 1]),
             stroked(polyline([(30, 70), (70, 70), (70, 95)], closed=True), 5.0, closed=True,
                     join="miter-clip", ml=1.2)]
    sc = scene(paths, 100, 100)
    ref = svgshade.render(sc, 100, 100, backend="reference").detach().numpy()
    for p in sc.paths:
        p.points = p.points.float()
        p.stroke.width, p.stroke.color = p.stroke.width.float(), p.stroke.color.float()
    img = svgshade.render(sc, 100, 100, backend="shader").detach().double().numpy()
    assert np.abs(img - ref).max() < 2e-4  # measured 3.5e-5: float32 expansion against float64
    w = sc.paths[0].points.clone().requires_grad_()
    sc.paths[0].points = w
    svgshade.render(sc, 100, 100, backend="shader").sum().backward()
    assert torch.isfinite(w.grad).all() and w.grad.abs().sum() > 0


# ------------------------------------------------------------------------------ resvg's suite
SUITE = ("painting/stroke-linejoin", "painting/stroke-miterlimit", "painting/stroke-linecap",
         "painting/stroke-width", "painting/stroke-opacity", "painting/stroke-dasharray",
         "painting/stroke-dashoffset",
         "painting/stroke/line-as-curve-1", "painting/stroke/linear-gradient",
         "painting/stroke/radial-gradient")


def _suite_files(root: FsPath) -> list[FsPath]:
    out = []
    for s in SUITE:
        f = root / "tests" / (s + ".svg")
        out += [f] if f.is_file() else sorted((root / "tests" / s).glob("*.svg"))
    return out


def test_resvg_stroke_tests_pass(shared_data: FsPath) -> None:
    """The project's pass criterion: over white, at most 0.1 % of pixels off by > 32/255."""
    from PIL import Image

    root = shared_data / "resvg-suite"
    files = _suite_files(root)
    if not files:
        pytest.skip("resvg suite not present")
    failed = []
    for f in files:
        ref = np.asarray(Image.open(f.with_suffix(".png")).convert("RGBA"), np.float64) / 255
        sc = svgshade.load_svg(f)
        img = svgshade.render(sc, ref.shape[1], ref.shape[0], backend="shader").detach().double().numpy()

        def white(x: np.ndarray) -> np.ndarray:
            return x[..., :3] * x[..., 3:] + 1 - x[..., 3:]

        bad = float((np.abs(white(img) - white(ref)) > 32 / 255).any(-1).mean())
        if bad > 1e-3:
            failed.append((f.relative_to(root).as_posix(), round(100 * bad, 3)))
    assert not failed, failed


def test_stroke_under_a_non_uniform_transform_scales_each_side() -> None:
    """scale(2, 1) on a stroked square: vertical sides twice as wide as horizontal ones (the
    stroke is expanded in the map's preimage and mapped forward, contract.STROKE_TRANSFORM_ATTR),
    so the ring's area is exact: 44·22 − 36·18 = 320 px² (sqrt(|det|) widths would give 339.5)."""
    src = ('<svg xmlns="http://www.w3.org/2000/svg" width="80" height="40"><g transform="scale(2, 1)">'
           '<rect x="10" y="10" width="20" height="20" fill="none" stroke="black" stroke-width="2"/>'
           '</g></svg>')
    sc = svgshade.load_svg(src)
    for backend in ("reference", "shader"):
        img = svgshade.render(sc, 80, 40, backend=backend).detach().double().numpy()
        assert abs(img[..., 3].sum() - 320.0) < 0.05, backend
    assert img[20, 19, 3] > 0.99 and img[20, 21, 3] > 0.99 and img[20, 22, 3] < 0.01  # x: 18..22
    assert img[10, 40, 3] > 0.99 and img[11, 40, 3] < 0.01  # y: 9..11
