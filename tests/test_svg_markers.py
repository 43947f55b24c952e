"""Markers (instantiated as paths at load time), paint-order and context-fill / context-stroke.

Known geometry first (where each marker lands and how it is turned), then resvg's own suite
against its reference PNGs with the criterion of tools/resvg_suite.py where present.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from _suite import assert_suite_test_passes

import svgshade
from svgshade.svg import SvgUnsupportedWarning
from svgshade.svg.parse import paint_order
from svgshade.svg.shapes import marker_vertices, parse_path_data

NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'
# A marker whose content is a unit square at the marker origin, so its points show the transform.
MARKER = ('<marker id="m" markerWidth="10" markerHeight="10" overflow="visible" {extra}>'
          '<rect width="1" height="1" fill="blue"/></marker>')


def load(body: str) -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(f'<svg {NS} viewBox="0 0 200 200">{body}</svg>')


def square_frame(p: svgshade.Path) -> tuple[np.ndarray, np.ndarray]:
    """(origin, image of the x axis) of a marker's unit square."""
    pts = p.points.numpy()[::3]
    return pts[0], pts[1] - pts[0]


def test_vertices_and_auto_angles() -> None:
    verts = marker_vertices(parse_path_data("M 0 0 L 10 0 L 10 10"))
    assert [(x, y) for x, y, _ in verts] == [(0, 0), (10, 0), (10, 10)]
    assert [a for _, _, a in verts] == pytest.approx([0, 45, 90])
    closed = marker_vertices(parse_path_data("M 0 0 L 10 0 L 10 10 Z"))
    assert len(closed) == 4 and closed[0][:2] == closed[-1][:2] == (0, 0)
    # the closing segment (10,10)→(0,0) points at 225°, the first at 0°: the bisector is -67.5°
    assert (closed[0][2] - -67.5) % 360 == pytest.approx(0)
    curve = marker_vertices(parse_path_data("M 0 0 C 0 10 10 10 10 0"))
    assert [a for _, _, a in curve] == pytest.approx([90, -90])


def test_markers_land_on_vertices_in_order_after_the_path() -> None:
    s = load(MARKER.format(extra='orient="auto"') +
             '<path id="p" d="M 10 10 L 110 10 L 110 110" stroke="red" stroke-width="2" fill="none" '
             'marker-start="url(#m)" marker-mid="url(#m)" marker-end="url(#m)"/>')
    assert [p.id for p in s.paths][0] == "p" and len(s.paths) == 4
    want = [((10, 10), 0.0), ((110, 10), 45.0), ((110, 110), 90.0)]
    for p, ((x, y), deg) in zip(s.paths[1:], want, strict=True):
        o, ax = square_frame(p)
        assert o.tolist() == pytest.approx([x, y], abs=1e-5)
        # markerUnits=strokeWidth: the unit square is scaled by the stroke width (2)
        r = math.radians(deg)
        assert ax.tolist() == pytest.approx([2 * math.cos(r), 2 * math.sin(r)], abs=1e-5)


def test_orient_angle_start_reverse_user_space_units_and_ref_point() -> None:
    s = load(MARKER.format(extra='orient="auto-start-reverse" markerUnits="userSpaceOnUse" refX="1"') +
             '<path d="M 10 10 L 110 10" stroke="red" stroke-width="5" marker-start="url(#m)" '
             'marker-end="url(#m)"/>')
    start, end = s.paths[1:]
    o, ax = square_frame(start)
    assert ax.tolist() == pytest.approx([-1, 0], abs=1e-6)  # reversed, not scaled by the width
    assert o.tolist() == pytest.approx([11, 10], abs=1e-5)  # refX = 1 sits on the vertex
    o, ax = square_frame(end)
    assert ax.tolist() == pytest.approx([1, 0], abs=1e-6) and o.tolist() == pytest.approx([109, 10], abs=1e-5)
    s = load(MARKER.format(extra='orient="0.25turn"') + '<path d="M 10 10 L 110 10" marker-end="url(#m)"/>')
    assert square_frame(s.paths[1])[1].tolist() == pytest.approx([0, 1], abs=1e-6)


def test_marker_viewbox_and_clip_to_its_viewport() -> None:
    s = load('<marker id="m" markerWidth="4" markerHeight="4" viewBox="0 0 2 2" '
             'markerUnits="userSpaceOnUse">'
             '<rect x="-5" y="-5" width="20" height="20"/></marker>'
             '<path d="M 50 50 L 60 50" marker-end="url(#m)"/>')
    pts = s.paths[-1].points.numpy()
    # viewBox 2×2 onto 4×4, clipped to the 4×4 viewport at the vertex
    assert pts.min(0).tolist() == pytest.approx([60, 50], abs=1e-4)
    assert pts.max(0).tolist() == pytest.approx([64, 54], abs=1e-4)


def test_paint_order_with_markers() -> None:
    assert paint_order("normal") == ["fill", "stroke", "markers"]
    assert paint_order("stroke") == ["stroke", "fill", "markers"]
    assert paint_order("markers stroke") == ["markers", "stroke", "fill"]
    assert paint_order("fill fill") == ["fill", "stroke", "markers"]  # invalid: normal
    s = load(MARKER.format(extra="") + '<path id="p" d="M 10 10 L 110 10 L 110 110 Z" fill="green" '
             'stroke="blue" '
             'paint-order="fill markers" marker-start="url(#m)"/>')
    assert [p.id for p in s.paths] == ["p", None, "p-stroke"]
    assert s.paths[0].stroke is None and s.paths[2].fill is None


def test_context_fill_and_stroke() -> None:
    s = load('<marker id="m" overflow="visible"><rect width="1" height="1" fill="context-stroke" '
             'stroke="context-fill"/></marker><path d="M 0 0 L 10 0" stroke="#00ff00" fill="#ff0000" '
             'marker-end="url(#m)"/><g id="g"><rect width="5" height="5" fill="context-fill"/></g>'
             '<use href="#g" fill="#0000ff"/>')
    mark = s.paths[1]
    assert mark.fill is not None and mark.fill.tolist() == pytest.approx([0, 1, 0, 1])
    assert mark.stroke is not None and mark.stroke.color.tolist() == pytest.approx([1, 0, 0, 1])
    # outside a context element context-fill is none; through the <use> it is the use's fill
    assert len(s.paths) == 3 and s.paths[2].fill.tolist() == pytest.approx([0, 0, 1, 1])


def test_marker_attribute_shorthand_is_ignored_but_css_shorthand_works() -> None:
    s = load(MARKER.format(extra="") + '<path d="M 10 10 L 110 10" stroke="red" marker="url(#m)"/>'
             '<path d="M 10 10 L 110 10" stroke="red" style="marker: url(#m)"/>')
    assert len(s.paths) == 4  # the first path alone, the second with start and end markers


def test_markers_inside_marker_content_one_level_per_cycle() -> None:
    # The shape inside marker "a" takes marker "b" at its end (drawn, within a's frame) and "a"
    # itself at its start (a cycle: not drawn); inside "b" both are on the stack: nothing more.
    s = load('<marker id="a" markerWidth="10" markerHeight="10" overflow="visible" '
             'markerUnits="userSpaceOnUse">'
             '<path id="pa" d="M 0 0 L 4 0" stroke="red" marker-start="url(#a)" marker-end="url(#b)"/>'
             '</marker>'
             '<marker id="b" markerWidth="10" markerHeight="10" overflow="visible" '
             'markerUnits="userSpaceOnUse">'
             '<path id="pb" d="M 0 0 L 0 3" stroke="blue" marker-start="url(#a)" marker-end="url(#b)"/>'
             '</marker>'
             '<path id="p" d="M 10 10 L 110 10" stroke="green" marker-start="url(#a)"/>')
    got = [(p.id, p.points.numpy()[0].tolist(), p.points.numpy()[-1].tolist()) for p in s.paths]
    assert [g[0] for g in got] == ["p", "pa", "pb"]
    # pa at the start vertex (10, 10); pb at pa's end (14, 10), in a's frame
    assert got[1][1] == pytest.approx([10, 10]) and got[1][2] == pytest.approx([14, 10])
    assert got[2][1] == pytest.approx([14, 10]) and got[2][2] == pytest.approx([14, 13])


def test_markers_referencing_each_other_stay_within_a_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    # 8 markers whose 10-vertex content takes the next ones: 10^8 instances unbounded.
    from svgshade.svg import parse

    monkeypatch.setattr(parse, "MAX_NESTED_MARKERS", 50)
    pts = " ".join(f"{i} {i % 2}" for i in range(10))
    refs = [" ".join(f'marker-{w}="url(#m{(k + 1 + j) % 8})"' for j, w in enumerate(("start", "mid", "end")))
            for k in range(8)]
    ms = "".join(f'<marker id="m{k}" overflow="visible"><polyline points="{pts}" stroke="red" fill="none" '
                 f"{refs[k]}/></marker>" for k in range(8))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = svgshade.load_svg(f'<svg {NS} viewBox="0 0 100 100">{ms}'
                              '<path d="M 10 10 L 50 50" stroke="blue" marker-start="url(#m0)"/></svg>')
    assert any("more than 50 markers inside marker content" in str(w.message) for w in caught)
    # the path, its marker's polyline, and the 50 nested instances allowed
    assert len(s.paths) == 52


SUITE_TESTS = [
    "painting/marker/only-marker-mid", "painting/marker/orient=auto-on-M-L-L",
    "painting/marker/orient=auto-start-reverse", "painting/marker/with-viewBox-1",
    "painting/marker/with-markerUnits=userSpaceOnUse", "painting/marker/the-marker-property",
    "painting/marker/marker-on-polygon", "painting/paint-order/stroke-markers",
    "painting/paint-order/markers-stroke", "painting/context/in-use", "painting/marker/recursive-5",
]


@pytest.mark.parametrize("name", SUITE_TESTS)
def test_against_resvg_reference(name: str) -> None:
    assert_suite_test_passes(name)
