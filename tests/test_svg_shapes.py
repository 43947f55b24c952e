"""Geometry of every element type against hand-computed values and svgpathtools."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import svgpathtools as spt

from svgshade.errors import SvgParseError
from svgshade.svg.shapes import cubic_bbox, element_subpaths, parse_path_data, parse_path_prefix


def _segments(pts: np.ndarray, closed: bool) -> list[np.ndarray]:
    k = pts.shape[0]
    n = k // 3
    return [np.stack([pts[3 * j], pts[3 * j + 1], pts[3 * j + 2], pts[(3 * j + 3) % k]]) for j in range(n)]


def _bez(seg: np.ndarray, t: np.ndarray) -> np.ndarray:
    u = 1.0 - t
    w = np.stack([u**3, 3 * u * u * t, 3 * u * t * t, t**3], axis=1)
    return w @ seg


def _samples(subpaths: list[tuple[np.ndarray, bool]], n: int = 64) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return np.concatenate([_bez(s, t) for pts, c in subpaths for s in _segments(pts, c)])


def test_circle_lies_on_radius() -> None:
    (sp,) = element_subpaths("circle", {"cx": "10", "cy": "-5", "r": "7"}, 100, 100)
    pts, closed = sp
    assert closed and pts.shape == (12, 2)
    d = np.linalg.norm(_samples([sp], 200) - [10.0, -5.0], axis=1)
    assert np.abs(d - 7.0).max() < 1e-3 * 7.0
    assert np.abs(d - 7.0).max() > 0.0  # the cubic is an approximation, not a sample copy
    assert cubic_bbox([sp]) == pytest.approx((3.0, -12.0, 17.0, 2.0), abs=1e-3)


def test_ellipse_equation() -> None:
    (sp,) = element_subpaths("ellipse", {"cx": "1", "cy": "2", "rx": "30", "ry": "10"}, 100, 100)
    s = _samples([sp], 200)
    e = ((s[:, 0] - 1) / 30) ** 2 + ((s[:, 1] - 2) / 10) ** 2
    assert np.abs(np.sqrt(e) - 1.0).max() < 1e-3
    # rx alone sets ry (SVG 2 auto)
    (sp2,) = element_subpaths("ellipse", {"rx": "4"}, 100, 100)
    assert np.abs(np.linalg.norm(_samples([sp2]), axis=1) - 4).max() < 4e-3


def test_rect_plain_and_percent() -> None:
    (sp,) = element_subpaths("rect", {"x": "10%", "y": "5", "width": "20", "height": "50%"}, 200, 80)
    pts, closed = sp
    assert closed and pts.shape == (12, 2)
    corners = pts[::3]
    assert corners.tolist() == [[20, 5], [40, 5], [40, 45], [20, 45]]
    # straight sides: handles at 1/3 and 2/3
    assert np.allclose(pts[1:3], [[20 + 20 / 3, 5], [20 + 40 / 3, 5]])


def test_rounded_rect() -> None:
    (sp,) = element_subpaths("rect", {"width": "40", "height": "20", "rx": "5"}, 100, 100)
    s = _samples([sp], 400)
    assert cubic_bbox([sp]) == pytest.approx((0, 0, 40, 20), abs=1e-9)
    # points near the top-left corner lie on the circle of radius 5 around (5, 5)
    near = s[(s[:, 0] < 5) & (s[:, 1] < 5)]
    assert len(near) > 10
    assert np.abs(np.linalg.norm(near - [5, 5], axis=1) - 5).max() < 5e-3
    # rx larger than half the width is clamped: a full stadium, no straight vertical side
    (sp2,) = element_subpaths("rect", {"width": "10", "height": "10", "rx": "50", "ry": "50"}, 100, 100)
    assert np.abs(np.linalg.norm(_samples([sp2]) - [5, 5], axis=1) - 5).max() < 5e-3


@pytest.mark.parametrize(
    "attrs", [{"width": "0", "height": "5"}, {"width": "5"}, {"width": "-1", "height": "3"}]
)
def test_degenerate_rect_renders_nothing(attrs: dict[str, str]) -> None:
    assert element_subpaths("rect", attrs, 100, 100) == []


def test_line_polyline_polygon() -> None:
    (sp,) = element_subpaths("line", {"x1": "0", "y1": "0", "x2": "3", "y2": "6"}, 100, 100)
    pts, closed = sp
    assert not closed
    assert np.allclose(pts, [[0, 0], [1, 2], [2, 4], [3, 6]])
    (pl,) = element_subpaths("polyline", {"points": "0,0 10,0 10-10"}, 100, 100)
    assert not pl[1] and pl[0].shape == (7, 2) and pl[0][-1].tolist() == [10, -10]
    (pg,) = element_subpaths("polygon", {"points": "0 0,10 0 10 10"}, 100, 100)
    assert pg[1] and pg[0].shape == (9, 2)  # 3 segments including the closing one
    assert element_subpaths("polygon", {"points": "5 5"}, 100, 100) == []
    with pytest.raises(SvgParseError):
        element_subpaths("polygon", {"points": "0 0 1 1 2"}, 100, 100)
    with pytest.raises(SvgParseError):
        element_subpaths("polygon", {"points": "0 0 1 x"}, 100, 100)
    # a negative radius is an error, read as auto: the other one serves for both
    (neg,) = element_subpaths("rect", {"width": "40", "height": "40", "rx": "-5", "ry": "8"}, 100, 100)
    (pos,) = element_subpaths("rect", {"width": "40", "height": "40", "rx": "8", "ry": "8"}, 100, 100)
    assert np.allclose(neg[0], pos[0])
    # with on_error (the loader's): reported, and the points before the error are drawn
    seen: list[str] = []
    (odd,) = element_subpaths("polyline", {"points": "0 0 1 1 2 2 3"}, 100, 100, on_error=seen.append)
    (bad,) = element_subpaths("polyline", {"points": "0 0 1 1 2 2 x 3"}, 100, 100, on_error=seen.append)
    assert np.allclose(odd[0][::3], [[0, 0], [1, 1], [2, 2]]) and np.allclose(bad[0], odd[0])
    assert "odd number" in seen[0] and "bad points" in seen[1]
    assert element_subpaths("polyline", {"points": "0 0 1"}, 100, 100, on_error=seen.append) == []


def test_path_subpaths_and_closing() -> None:
    sps = parse_path_data("M0 0 L10 0 L10 10 Z m 20 0 h 5 v 5 M 100 100 L 101 101 z l 1 1")
    assert [(p.shape[0], c) for p, c in sps] == [(9, True), (7, False), (6, True), (4, False)]
    # after z the current point is the subpath start; "l 1 1" draws from (100, 100)
    assert sps[3][0][0].tolist() == [100, 100] and sps[3][0][-1].tolist() == [101, 101]
    assert sps[1][0][0].tolist() == [20, 0]  # m after z is relative to the closed start
    # a close that lands exactly on the start adds no extra segment
    assert parse_path_data("M0 0 L5 0 L0 5 L0 0 Z")[0][0].shape == (9, 2)
    assert parse_path_data("") == [] and parse_path_data("M 5 5") == []


def test_arc_semicircle_and_radius_scaling() -> None:
    (sp,) = parse_path_data("M 0 0 A 10 10 0 0 1 20 0")
    s = _samples([sp], 200)
    assert np.abs(np.linalg.norm(s - [10, 0], axis=1) - 10).max() < 1e-3 * 10
    assert s[:, 1].min() == pytest.approx(-10, abs=1e-2)  # sweep 1 goes over the top (y down)
    # radii too small are scaled up until the arc fits (here: to 10)
    (sp2,) = parse_path_data("M 0 0 A 1 1 0 0 0 20 0")
    s2 = _samples([sp2], 200)
    assert np.abs(np.linalg.norm(s2 - [10, 0], axis=1) - 10).max() < 1e-2
    assert s2[:, 1].max() == pytest.approx(10, abs=1e-2)
    # rx = 0 → straight line
    (sp3,) = parse_path_data("M 0 0 A 0 5 0 0 0 20 0")
    assert sp3[0].shape == (4, 2) and np.allclose(sp3[0][:, 1], 0)
    # packed flags: "a5 5 0 1 0 10 0" written as "a5,5,0,1010,0"
    packed = parse_path_data("M0 0a5,5,0,1010,0")[0][0]
    assert np.allclose(packed, parse_path_data("M0 0a5 5 0 1 0 10 0")[0][0])


def _random_path(rng: random.Random) -> str:
    parts = [f"M {rng.uniform(-50, 50):.3f} {rng.uniform(-50, 50):.3f}"]
    for _ in range(12):
        c = rng.choice("LlHhVvCcSsQqTtAaZzMm")
        f = [f"{rng.uniform(-40, 40):.3f}" for _ in range(6)]
        if c in "Zz":
            parts.append(c)
        elif c in "LlMmTt":
            parts.append(f"{c}{f[0]},{f[1]}")
        elif c in "HhVv":
            parts.append(f"{c}{f[0]}")
        elif c in "Cc":
            parts.append(f"{c}{' '.join(f)}")
        elif c in "SsQq":
            parts.append(f"{c}{' '.join(f[:4])}")
        else:
            rx, ry = abs(float(f[0])) + 1, abs(float(f[1])) + 1
            parts.append(f"{c}{rx:.3f} {ry:.3f} {rng.uniform(0, 90):.1f} {rng.randint(0, 1)} "
                         f"{rng.randint(0, 1)} {f[2]} {f[3]}")
    return " ".join(parts)


@pytest.mark.parametrize("seed", range(16))
def test_path_matches_svgpathtools(seed: int) -> None:
    """Every command, absolute and relative, against svgpathtools' own (exact-arc) parser."""
    d = _random_path(random.Random(seed))
    ours = parse_path_data(d)
    ref = spt.parse_path(d)
    tt = np.linspace(0.0, 1.0, 300)
    zs = [np.asarray(seg.point(tt)) for seg in ref]
    ref_poly = [np.stack([np.real(z), np.imag(z)], axis=1) for z in zs]
    a = np.concatenate([q[:-1] for q in ref_poly])
    b = np.concatenate([q[1:] for q in ref_poly])
    ours_pts = _samples(ours, 64) if ours else np.zeros((0, 2))
    scale = max(np.abs(a).max(), 1.0)
    # every point of ours is on the reference curve (distance to its dense polyline)
    if len(ours_pts):
        ab = b - a
        num = ((ours_pts[:, None, :] - a[None]) * ab[None]).sum(-1)
        t = np.clip(num / np.maximum((ab * ab).sum(-1), 1e-300), 0.0, 1.0)
        proj = a[None] + t[..., None] * ab[None]
        d2 = np.sqrt(((ours_pts[:, None, :] - proj) ** 2).sum(-1)).min(1)
        assert d2.max() < 1e-3 * scale, d
    # and the reference curve is covered by ours (no segment dropped)
    non_degenerate = [seg for seg in ref if seg.length() > 1e-9]
    if non_degenerate:
        mids = np.array([[seg.point(0.5).real, seg.point(0.5).imag] for seg in non_degenerate])
        d3 = np.sqrt(((mids[:, None, :] - ours_pts[None, :, :]) ** 2).sum(-1)).min(1)
        assert d3.max() < 2e-2 * scale, d


def test_quadratic_is_exact() -> None:
    (sp,) = parse_path_data("M 0 0 Q 10 20 30 0 T 60 0")
    q1 = spt.QuadraticBezier(0j, 10 + 20j, 30 + 0j)
    q2 = spt.QuadraticBezier(30 + 0j, 50 - 20j, 60 + 0j)
    segs = _segments(*sp)
    for seg, q in zip(segs, (q1, q2), strict=True):
        for t in np.linspace(0, 1, 11):
            p = _bez(seg, np.array([t]))[0]
            assert abs(complex(*p) - q.point(t)) < 1e-12


@pytest.mark.parametrize(
    "d",
    [
        "M 0 0 L 10 10 X 5 5",  # unknown command
        "10 10 L 5 5",  # starts with numbers
        "L 1 1",  # does not start with a moveto
        "M 0 0 L nan 5",
        "M 0 0 L inf 5",
        "M 0 0 L 1e999 0",
        "M 0 0 L 5",  # truncated
        "M 0 0 A 1 1 0 2 0 5 5",  # bad arc flag
        "M 0 0 Z 5 5",
        "M 0 0 L 1 1 #",
    ],
)
def test_bad_path_data(d: str) -> None:
    """The strict parser (the API's) raises; the prefix parser returns the same message."""
    with pytest.raises(SvgParseError) as info:
        parse_path_data(d)
    assert "\n" not in str(info.value)
    assert parse_path_prefix(d)[1] == str(info.value)


def test_path_prefix_stops_before_the_command_in_error() -> None:
    """SVG 2: everything up to the last complete command before the error is kept."""
    sps, err = parse_path_prefix("M 30 40 L 110 160 L 150#80")
    assert "unexpected '#'" in err
    (pts, closed), = sps
    assert not closed and np.allclose(pts[[0, -1]], [[30, 40], [110, 160]]) and len(pts) == 4
    # the subpath before a bad one survives; a second subpath cut in its moveto leaves nothing
    sps, err = parse_path_prefix("M 0 0 h 10 v 10 z M 5")
    assert err and len(sps) == 1 and sps[0][1] and len(sps[0][0]) == 9
    # an implicit lineto pair cut short: the pairs before it are drawn
    sps, _ = parse_path_prefix("M 0 0 L 1 1 2 2 3")
    assert np.allclose(sps[0][0][::3], [[0, 0], [1, 1], [2, 2]])
    assert parse_path_prefix("M 0 0 L 1 1")[1] is None


def test_exact_bbox_of_curve() -> None:
    # The control points reach y = 10 but the curve only reaches 7.5.
    bb = cubic_bbox([(np.array([[0, 0], [0, 10], [10, 10], [10, 0]], dtype=float), False)])
    assert bb == pytest.approx((0, 0, 10, 7.5))
    assert math.isfinite(bb[0])


def _arc_length(pts: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(_samples([(pts, False)], 2000), axis=0), axis=1).sum())


def test_dashes_on_a_circle() -> None:
    from svgshade.svg.shapes import dash_subpaths

    circle = element_subpaths("circle", {"r": "30"}, 100, 100)
    total = 2 * math.pi * 30
    pieces = dash_subpaths(circle, [10.0, 5.0], 0.0)
    assert pieces is not None and all(not c for _, c in pieces)
    assert len(pieces) == math.ceil(total / 15)
    lengths = [_arc_length(p) for p, _ in pieces]
    assert np.allclose(lengths[:-1], 10.0, rtol=2e-3)
    # dashes start at the subpath start and stay on the circle
    assert np.allclose(pieces[0][0][0], [30, 0])
    assert np.abs(np.linalg.norm(_samples(pieces), axis=1) - 30).max() < 30 * 1e-3
    # an offset shifts the pattern: the first dash is shortened by it
    shifted = dash_subpaths(circle, [10.0, 5.0], 4.0)
    assert shifted is not None and _arc_length(shifted[0][0]) == pytest.approx(6.0, rel=2e-3)
    # an odd list repeats: 3 1 2 → dash 3, gap 1, dash 2, gap 3, dash 1, gap 2, ...
    odd = dash_subpaths(element_subpaths("line", {"x2": "18"}, 100, 100), [3.0, 1.0, 2.0], 0.0)
    assert odd is not None
    assert [round(_arc_length(p), 6) for p, _ in odd] == [3.0, 2.0, 1.0, 3.0, 2.0]
    # zero-length dashes are dots (one degenerate segment each, for round caps)
    dots = dash_subpaths(element_subpaths("line", {"x2": "12"}, 100, 100), [0.0, 5.0], 0.0)
    assert dots is not None and len(dots) == 3 and all(np.ptp(p, axis=0).max() == 0 for p, _ in dots)
