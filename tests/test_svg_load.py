"""load_svg semantics: the cascade, canvas, transforms, paint, use, switch, errors and warnings."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch

import svgshade
from svgshade.errors import SvgParseError
from svgshade.svg import SvgUnsupportedWarning

NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'


def load(body: str, head: str = 'viewBox="0 0 100 100"') -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(f"<svg {NS} {head}>{body}</svg>")


def rgba(p: svgshade.Path) -> list[float]:
    assert p.fill is not None
    return [round(float(v), 6) for v in p.fill]


# -- cascade -------------------------------------------------------------------------------------
def test_style_precedence() -> None:
    s = load(
        "<style>rect { fill: blue } .a { fill: lime } #r3 { fill: yellow }"
        " .i { fill: red !important }</style>"
        '<rect width="1" height="1" fill="black"/>'
        '<rect width="1" height="1" fill="black" class="a"/>'
        '<rect id="r3" width="1" height="1" class="a"/>'
        '<rect width="1" height="1" class="a" style="fill: #00f"/>'
        '<rect width="1" height="1" class="i" style="fill: #00f"/>'
    )
    assert [rgba(p)[:3] for p in s.paths] == [
        [0, 0, 1], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 0]
    ]


def test_selectors_descendant_child_and_compound() -> None:
    s = load(
        "<style>g.k path { fill: #ff0000 } g > circle.c { fill: #00ff00 } path.x.y { fill: #0000ff }</style>"
        '<g class="k"><g><path d="M0 0H1V1Z"/></g></g>'
        '<g><circle class="c" r="1"/></g>'
        '<g><a><circle class="c" r="1" fill="#777777"/></a></g>'
        '<path class="x y" d="M0 0H1V1Z"/><path class="x" d="M0 0H1V1Z"/>'
    )
    assert [rgba(p)[:3] for p in s.paths] == [
        [1, 0, 0], [0, 1, 0], [round(0x77 / 255, 6)] * 3, [0, 0, 1], [0, 0, 0]
    ]


def test_inheritance_current_color_and_inherit() -> None:
    s = load(
        '<g fill="red" stroke="blue" color="#00ff00" opacity="0.5">'
        '<rect width="1" height="1"/>'
        '<rect width="1" height="1" fill="currentColor"/>'
        '<g fill="none"><rect width="1" height="1" fill="inherit"/></g>'
        "</g>"
    )
    p0, p1, p2 = s.paths
    assert [(la.start, la.stop, la.opacity) for la in s.layers] == [(0, 3, 0.5)]  # opacity: a layer
    assert rgba(p0) == [1, 0, 0, 1]
    assert p0.stroke is not None and [float(v) for v in p0.stroke.color] == [0, 0, 1, 1]
    assert rgba(p1) == [0, 1, 0, 1]
    assert p2.fill is None and p2.stroke is not None  # fill="inherit" took the group's "none"


def test_opacity_folding() -> None:
    # one fill: group opacities fold into its alpha exactly (no layer)
    s = load('<g opacity="0.5"><g opacity="50%"><rect width="1" height="1" fill="rgba(0,0,255,0.5)" '
             'fill-opacity="0.5" opacity="0.8"/></g></g>')
    (p,) = s.paths
    assert s.layers == []
    assert rgba(p)[3] == pytest.approx(0.5 * 0.5 * 0.8 * 0.5 * 0.5)
    # a fill and its stroke overlap: the opacities make one layer over both
    s = load('<g opacity="0.5"><g opacity="50%"><rect width="1" height="1" fill="rgba(0,0,255,0.5)" '
             'fill-opacity="0.5" opacity="0.8" stroke="red" stroke-opacity="0.25"/></g></g>')
    (p,) = s.paths
    assert [(la.start, la.stop) for la in s.layers] == [(0, 1)]
    assert s.layers[0].opacity == pytest.approx(0.5 * 0.5 * 0.8)
    assert rgba(p)[3] == pytest.approx(0.5 * 0.5)
    assert p.stroke is not None and float(p.stroke.color[3]) == pytest.approx(0.25)


def test_display_visibility_and_no_paint() -> None:
    s = load(
        '<g display="none"><rect width="1" height="1"/></g>'
        '<g style="visibility:hidden"><rect id="hidden" width="1" height="1"/>'
        '<rect id="shown" width="1" height="1" visibility="visible"/></g>'
        '<rect id="nopaint" width="1" height="1" fill="none"/>'
        '<rect id="strokeonly" width="1" height="1" fill="none" stroke="#000"/>'
        '<rect id="zerostroke" width="1" height="1" fill="none" stroke="#000" stroke-width="0"/>'
    )
    assert [p.id for p in s.paths] == ["shown", "strokeonly"]
    assert s.paths[1].fill is None


def test_fill_rule_and_stroke_properties() -> None:
    s = load('<g transform="scale(2)"><path d="M0 0H10V10Z" fill-rule="evenodd" stroke="red" '
             'stroke-width="1.5" stroke-linecap="round" stroke-linejoin="bevel" stroke-miterlimit="7"/></g>')
    (p,) = s.paths
    assert p.fill_rule == "evenodd"
    st = p.stroke
    assert st is not None
    assert float(st.width) == pytest.approx(3.0)
    assert (st.linecap, st.linejoin, st.miterlimit) == ("round", "bevel", 7.0)


def test_stroke_under_non_uniform_scale_carries_its_map() -> None:
    """The width is scaled by sqrt(|det|) and the unit-determinant linear map is kept for the
    stroker (exact non-uniform widths, tests/test_raster_stroke_expand.py); no warning."""
    from svgshade.raster.contract import stroke_transform

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = svgshade.load_svg(f'<svg {NS} viewBox="0 0 10 10"><path d="M0 0H1" stroke="red" '
                              'stroke-width="2" transform="scale(2,8)"/></svg>')
    assert float(s.paths[0].stroke.width) == pytest.approx(2 * 4.0)  # sqrt(|det|) = 4
    assert stroke_transform(s.paths[0]) == pytest.approx((0.5, 0.0, 0.0, 2.0))
    plain = svgshade.load_svg(f'<svg {NS}><path d="M0 0H1" stroke="red" transform="scale(3)"/></svg>')
    assert stroke_transform(plain.paths[0]) is None


def test_attrs_ids_and_data_kept() -> None:
    s = load('<path id="p1" data-part="eye" class="c" d="M0 0H1V1Z" fill="red" xlink:title="t"/>')
    (p,) = s.paths
    assert p.id == "p1" and p.attrs["id"] == "p1"
    assert p.attrs["data-part"] == "eye" and p.attrs["class"] == "c"
    assert p.points.dtype == torch.float32 and p.fill.dtype == torch.float32


# -- canvas ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("head", "size", "vb"),
    [
        ('width="2in" height="96pt" viewBox="0 0 10 5"', (192, 128), None),
        ('width="100%" height="100%" viewBox="1 2 30 40"', (30, 40), (1, 2, 30, 40)),
        ('viewBox="0 0 30 40"', (30, 40), (0, 0, 30, 40)),
        ('width="50" height="20"', (50, 20), (0, 0, 50, 20)),
        ("", (100, 100), (0, 0, 100, 100)),
        ('width="10mm" height="10mm" viewBox="0 0 10 10"', (96 / 2.54, 96 / 2.54), (0, 0, 10, 10)),
    ],
)
def test_canvas(head: str, size: tuple[float, float], vb: tuple[float, ...] | None) -> None:
    s = load("", head)
    assert (s.canvas.width, s.canvas.height) == pytest.approx(size)
    if vb is not None:
        assert s.canvas.view_box == pytest.approx(vb)


def test_preserve_aspect_ratio_becomes_equivalent_viewbox() -> None:
    # 100x50 viewBox shown in a 100x100 viewport with xMidYMid meet: 25 units of space above and below.
    s = load("", 'width="100" height="100" viewBox="0 0 100 50"')
    assert s.canvas.view_box == pytest.approx((0, -25, 100, 100))
    s = load("", 'width="100" height="100" viewBox="0 0 100 50" preserveAspectRatio="xMinYMin slice"')
    assert s.canvas.view_box == pytest.approx((0, 0, 50, 50))
    # none stretches: y × 2 goes into the points, the view_box is the stretched one
    s = load('<rect width="10" height="10"/>', 'width="100" height="100" viewBox="0 0 100 50" '
             'preserveAspectRatio="none"')
    assert s.canvas.view_box == pytest.approx((0, 0, 100, 100))
    assert s.paths[0].points.numpy().max(0) == pytest.approx((10, 20))


def test_transforms_baked_into_points() -> None:
    s = load('<g transform="translate(10 20)"><g transform="rotate(90)">'
             '<rect x="1" y="0" width="2" height="1" transform="scale(2)"/></g></g>')
    (p,) = s.paths
    # rect corner (1,0) → scale (2,0) → rotate (0,2) → translate (10,22)
    assert p.points[0].tolist() == pytest.approx([10, 22], abs=1e-5)
    assert p.segments == [4] and p.closed == [True]


def test_nested_svg_viewport() -> None:
    s = load('<svg x="10" y="10" width="20" height="20" viewBox="0 0 2 2"><rect width="1" height="1"/>'
             '<circle cx="2" cy="2" r="1"/></svg>'
             '<svg x="10" y="10" width="20" height="20" viewBox="0 0 2 2" overflow="visible">'
             '<circle id="free" cx="2" cy="2" r="1"/></svg>')
    pts = s.paths[0].points.numpy()
    assert pts.min(0).tolist() == pytest.approx([10, 10]) and pts.max(0).tolist() == pytest.approx([20, 20])
    # the circle at the viewport's corner is clipped to its quarter inside the viewport
    q = s.paths[1].points.numpy()
    assert q.min(0) == pytest.approx([20, 20], abs=1e-3) and q.max(0) == pytest.approx([30, 30], abs=1e-3)
    assert s.paths[2].points.numpy().max(0) == pytest.approx([40, 40], abs=1e-3)


# -- use / symbol / switch -----------------------------------------------------------------------
def test_use_translation_and_style_inheritance() -> None:
    s = load('<defs><path id="tri" d="M0 0H10V10Z"/></defs>'
             '<use id="u1" xlink:href="#tri" x="5" y="7" fill="#00ff00"/>'
             '<use href="#tri" transform="scale(2)"/>')
    assert len(s.paths) == 2
    a, b = s.paths
    assert a.points[0].tolist() == [5, 7] and rgba(a)[:3] == [0, 1, 0] and a.id == "u1"
    assert b.points[3].tolist() == [20, 0] and rgba(b)[:3] == [0, 0, 0] and b.id == "tri"


def test_use_symbol_with_viewbox() -> None:
    s = load('<symbol id="s" viewBox="0 0 1 1"><rect width="1" height="1" fill="red"/></symbol>'
             '<use href="#s" x="10" y="10" width="30" height="30"/>')
    pts = s.paths[0].points.numpy()
    assert pts.min(0).tolist() == pytest.approx([10, 10]) and pts.max(0).tolist() == pytest.approx([40, 40])


def test_empty_or_missing_use_reference_draws_nothing() -> None:
    s = load('<use href=""/><use xlink:href="#nope"/><rect width="1" height="1"/>')
    assert len(s.paths) == 1 and s.warnings and "missing" in s.warnings[0]


def test_use_cycle_is_skipped_and_the_rest_drawn() -> None:
    with pytest.warns(SvgUnsupportedWarning, match="recursive <use>"):
        s = svgshade.load_svg(f'<svg {NS}><g id="a"><use href="#b"/><rect width="1" height="1"/></g>'
                              '<g id="b"><use href="#a"/></g><use id="u" href="#u"/></svg>')
    # resvg (structure/use/indirect-recursive-*) skips every <use> in the cycle: the rect of
    # group a is drawn once, where it stands, and not again through the uses.
    assert len(s.paths) == 1


def test_switch_picks_first_passing_child() -> None:
    s = load('<switch><foreignObject requiredExtensions="http://ns.adobe.com/AdobeIllustrator/10.0/"/>'
             '<rect id="de" systemLanguage="de" width="1" height="1"/>'
             '<rect id="ok" width="1" height="1"/><rect id="later" width="1" height="1"/></switch>')
    assert [p.id for p in s.paths] == ["ok"]


# -- gradients ---------------------------------------------------------------------------------
def test_linear_gradient_object_bounding_box() -> None:
    s = load('<linearGradient id="g"><stop offset="0" stop-color="red"/>'
             '<stop offset="100%" stop-color="blue" stop-opacity="0.5"/></linearGradient>'
             '<rect x="10" y="20" width="100" height="50" fill="url(#g)" fill-opacity="0.8"/>')
    (p,) = s.paths
    g = p.fill_paint
    assert g is not None and g.kind == "linear" and g.coords == (0, 0, 1, 0)
    a, b, c, d, e, f = g.transform
    m = np.array([[a, c, e], [b, d, f], [0, 0, 1]])
    assert (m @ [1, 0, 1])[:2].tolist() == pytest.approx([110, 20])
    assert (m @ [0, 1, 1])[:2].tolist() == pytest.approx([10, 70])
    assert [st.color for st in g.stops] == [(1, 0, 0, 1), (0, 0, 1, 0.5)]
    # fill = (average rgb of the ramp, opacity multiplier)
    assert rgba(p) == pytest.approx([0.5, 0, 0.5, 0.8])


def test_gradient_href_inheritance_and_units() -> None:
    s = load('<linearGradient id="base" x1="0" x2="0" y2="1" spreadMethod="reflect">'
             '<stop offset="0.2" stop-color="#fff"/><stop offset="0.1" style="stop-color:#000"/>'
             '</linearGradient>'
             '<radialGradient id="r" xlink:href="#base" cx="50" cy="60" r="10" fx="55" '
             'gradientUnits="userSpaceOnUse" gradientTransform="translate(1 2)"/>'
             '<linearGradient id="l2" xlink:href="#base" x2="1"/>'
             '<g transform="translate(100 0)"><circle r="5" fill="url(#r)"/></g>'
             '<rect width="10" height="10" fill="url(#l2)"/>')
    gr = s.paths[0].fill_paint
    assert gr is not None and gr.kind == "radial" and gr.coords == (50, 60, 10, 55, 60)
    assert gr.spread == "reflect"
    assert [st.offset for st in gr.stops] == [0.2, 0.2]  # offsets never decrease
    assert gr.transform == pytest.approx((1, 0, 0, 1, 101, 2))
    gl = s.paths[1].fill_paint
    assert gl is not None and gl.coords == (0, 0, 1, 1)  # x1/x2/y2 inherited, then x2 overridden


def test_degenerate_gradients() -> None:
    s = load('<linearGradient id="one"><stop stop-color="#0f0"/></linearGradient>'
             '<linearGradient id="none"/>'
             '<linearGradient id="zero" x1="0.5" x2="0.5"><stop stop-color="red"/><stop offset="1" '
             'stop-color="blue"/></linearGradient>'
             '<rect id="a" width="1" height="1" fill="url(#one)"/>'
             '<rect id="b" width="1" height="1" fill="url(#none)"/>'
             '<rect id="c" width="1" height="1" fill="url(#zero)"/>'
             '<rect id="d" width="1" height="1" fill="url(#missing) #ff0000"/>'
             '<path id="e" d="M0 0H10" stroke="url(#zero)" fill="url(#zero)"/>')
    by = {p.id: p for p in s.paths}
    assert rgba(by["a"]) == [0, 1, 0, 1] and by["a"].fill_paint is None
    assert "b" not in by
    assert rgba(by["c"]) == [0, 0, 1, 1]
    assert rgba(by["d"]) == [1, 0, 0, 1]


# -- errors and safety -----------------------------------------------------------------------------
BAD = {
    "malformed": "<svg><path d='M0 0'></svg>",
    "billion_laughs": ('<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
                       + "".join(f'<!ENTITY lol{i} "{("&lol%s;" % (i - 1 if i > 1 else "")) * 10}">'
                                 for i in range(1, 10))
                       + f']><svg {NS}><text>&lol9;</text></svg>'),
    "external_entity": ('<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>'
                        f'<svg {NS}><desc>&xxe;</desc></svg>'),
    "external_dtd_entity": ('<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY % remote SYSTEM '
                            f'"http://example.com/x.dtd"> %remote;]><svg {NS}/>'),
    "use_file_href": f'<svg {NS}><use xlink:href="/etc/passwd#x"/></svg>',
    "gradient_file_href": f'<svg {NS}><linearGradient id="g" href="other.svg#g"/></svg>',
    "not_svg": '<html xmlns="http://www.w3.org/1999/xhtml"><body/></html>',
    "bad_viewbox": f'<svg {NS} viewBox="0 0 -1 5"/>',
    "float32_overflow": f'<svg {NS}><rect width="1" height="1" transform="scale(1e200)"/></svg>',
    "gradient_overflow": (f'<svg {NS}><linearGradient id="g" gradientTransform="scale(1e308) scale(1e308)">'
                          '<stop/><stop offset="1" stop-color="red"/></linearGradient>'
                          '<rect width="1" height="1" fill="url(#g)"/></svg>'),
    "empty": "",
    "not_xml": "this is not xml",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_svgs_raise_one_line(name: str) -> None:
    with pytest.raises(SvgParseError) as info:
        svgshade.load_svg(BAD[name].encode())
    msg = str(info.value)
    assert msg and "\n" not in msg


@pytest.mark.parametrize(("d", "points"), [
    ("M0 0 L 10 0 L 10 10 X 2 2", [[0, 0], [10, 0], [10, 10]]),  # unknown command
    ("M0 0 L 10 0 L 10 10 L NaN 1", [[0, 0], [10, 0], [10, 10]]),
    ("M0 0 L 10 0 L 10 10 L 150#80", [[0, 0], [10, 0], [10, 10]]),  # a stray character
    ("M0 0 L 10 0 L 10 10 L 5", [[0, 0], [10, 0], [10, 10]]),  # truncated
    ("M0 0 L 10 0 L 10 10 Z 5 5", [[0, 0], [10, 0], [10, 10]]),  # numbers after Z (closed)
    ("M0 0 L 10 0 L 10 10 a 5 5 0 1 -1 5 5", [[0, 0], [10, 0], [10, 10]]),  # a bad arc flag
    ("10 10 20 20", None),  # no command: nothing is drawn
])
def test_path_data_in_error_draws_up_to_the_error(d: str, points: list | None) -> None:
    """SVG 2 (and resvg, browsers): the commands before the error are drawn, with a warning."""
    src = f'<svg {NS} width="20" height="20"><path d="{d}"/><rect x="1" width="1" height="1"/></svg>'
    with pytest.warns(SvgUnsupportedWarning, match="path data.*drawn up to the error"):
        sc = svgshade.load_svg(src.encode())
    if points is None:
        assert len(sc.paths) == 1  # the rect after it is still drawn
        return
    pts = sc.paths[0].points.detach().numpy()
    assert np.allclose(pts[::3][: len(points)], points)
    closed = "Z" in d
    assert list(sc.paths[0].closed) == [closed]
    assert len(pts) == (3 * len(points) if closed else 3 * (len(points) - 1) + 1)
    assert len(sc.paths) == 2


def test_points_in_error_draw_up_to_the_error() -> None:
    """An odd count drops the last number, an invalid token ends the list (SVG 2, resvg)."""
    for pts in ("0 0 10 0 10 10 7", "0 0 10 0 10 10 x 3"):
        src = f'<svg {NS} width="20" height="20"><polyline points="{pts}"/></svg>'
        with pytest.warns(SvgUnsupportedWarning, match="points.*drawn up to the error"):
            sc = svgshade.load_svg(src.encode())
        assert np.allclose(sc.paths[0].points.detach().numpy()[::3], [[0, 0], [10, 0], [10, 10]])


def test_missing_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SvgParseError, match="cannot read"):
        svgshade.load_svg(tmp_path / "nope.svg")


def test_doctype_without_entities_is_fine() -> None:
    s = svgshade.load_svg('<?xml version="1.0"?><!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" '
                          '"http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd">'
                          f'<svg {NS}><rect width="1" height="1"/></svg>')
    assert len(s.paths) == 1


def test_use_bomb_is_capped(monkeypatch: pytest.MonkeyPatch) -> None:
    import svgshade.svg.parse as parse_mod

    monkeypatch.setattr(parse_mod, "MAX_ELEMENTS", 5000)  # the real cap (100k) only takes longer
    body = '<rect id="l0" width="1" height="1"/>'
    for i in range(1, 20):
        body += f'<g id="l{i}"><use href="#l{i - 1}"/><use href="#l{i - 1}"/></g>'
    with pytest.raises(SvgParseError, match="more than"):
        load(f"<defs>{body}</defs><use href='#l19'/>")


# -- warnings --------------------------------------------------------------------------------------
def test_one_warning_per_unsupported_kind() -> None:
    text = (f'<svg {NS} viewBox="0 0 10 10"><defs><mask id="m"/><filter id="f"/><clipPath id="c"/>'
            '<pattern id="pt"/></defs>'
            '<rect id="a" width="1" height="1" mask="url(#m)"/>'
            '<rect id="b" width="1" height="1" mask="url(#m)"/>'
            '<rect id="c1" width="1" height="1" filter="url(#f)"/><rect id="c2" width="1" height="1" '
            'filter="url(#f)" clip-path="url(#c)"/>'
            '<text>hi</text><text>again</text><image href="data:image/png;base64,AAAA"/>'
            '<rect id="p" width="1" height="1" fill="url(#pt) green"/><rect id="q" width="1" height="1" '
            'fill="url(#pt)"/></svg>')
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        s = svgshade.load_svg(text)
    msgs = [str(w.message) for w in rec if issubclass(w.category, SvgUnsupportedWarning)]
    assert len(msgs) == 3, msgs  # filter, text, image (masks are drawn)
    assert msgs == s.warnings
    assert [(la.start, la.stop, la.mask.paths) for la in s.layers] == [(0, 1, []), (1, 2, [])]
    # never silently dropped: filtered shapes are still drawn; c2 is clipped by an empty
    # clipPath, which (as SVG says) hides it entirely; a pattern without children is a valid
    # paint server that paints nothing (its fallback is for a missing reference only)
    assert [p.id for p in s.paths] == ["a", "b", "c1"]


def test_clip_path_by_geometry() -> None:
    s = load('<defs><circle id="disc" cx="10" cy="10" r="10"/></defs>'
             '<clipPath id="c" transform="translate(5 0)"><use href="#disc"/></clipPath>'
             '<g clip-path="url(#c)"><rect id="r" width="40" height="20" fill="red" stroke="blue" '
             'stroke-width="2"/></g>'
             '<clipPath id="half"><rect width="50" height="100"/></clipPath>'
             '<path id="l" d="M0 50H100" stroke="#000" stroke-width="4" stroke-linecap="butt" '
             'clip-path="url(#half)" transform="translate(0 1)"/>')
    assert s.warnings == []
    fill, stroke, line = s.paths
    assert (fill.id, stroke.id, line.id) == ("r", "r-stroke", "l")
    # the fill is the disc (centre (15, 10), r 10) cut by the rectangle: x in [5, 25], y in [0, 20]
    pts = fill.points.numpy()
    assert pts.min(0) == pytest.approx([5, 0], abs=1e-3) and pts.max(0) == pytest.approx([25, 20], abs=1e-3)
    assert fill.stroke is None and all(fill.closed)
    assert np.abs(np.linalg.norm(pts[::3] - [15, 10], axis=1) - 10).max() < 1e-3  # on-curve points
    # the stroke became a filled outline in the stroke colour, also inside the disc
    assert stroke.stroke is None and rgba(stroke)[:3] == [0, 0, 1]
    assert np.linalg.norm(stroke.points.numpy()[::3] - [15, 10], axis=1).max() < 10.01
    # a clipped stroke of a line: its outline is the 4-wide band, cut at x = 50 (in the clip's space)
    lp = line.points.numpy()
    assert lp.min(0) == pytest.approx([0, 49], abs=1e-4) and lp.max(0) == pytest.approx([50, 53], abs=1e-4)


def test_clean_file_has_no_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = svgshade.load_svg(f'<svg {NS} viewBox="0 0 10 10"><circle r="3" fill="red"/></svg>')
    assert s.warnings == []
    assert math.isclose(float(s.paths[0].points[:, 0].max()), 3.0, abs_tol=1e-6)


def test_dash_pattern_goes_to_the_stroke() -> None:
    # Dashes are cut by the renderer's stroker (svgshade/raster/stroke_expand.py, exact strokes),
    # so the element stays one path with the pattern on its Stroke, scaled to root user units.
    s = load('<rect id="r" width="20" height="10" fill="red" stroke="blue" stroke-dasharray="4 2"/>'
             '<path id="solid" d="M0 0H10" stroke="#000" stroke-dasharray="-1 2"/>'
             '<path id="zero" d="M0 0H10" stroke="#000" stroke-dasharray="0 0"/>'
             '<g transform="scale(2)"><path id="odd" d="M0 0H10" stroke="#000" stroke-dasharray="1 2 3"'
             ' stroke-dashoffset="1"/></g>')
    assert [p.id for p in s.paths] == ["r", "solid", "zero", "odd"]
    rect, solid, zero, odd = s.paths
    assert rect.fill is not None and rect.segments == [4] and rect.closed == [True]
    assert rect.stroke is not None and rect.stroke.dasharray == (4.0, 2.0) and rect.stroke.dashoffset == 0.0
    assert solid.stroke.dasharray is None and zero.stroke.dasharray is None  # invalid / all-zero: solid
    assert odd.stroke.dasharray == (2.0, 4.0, 6.0) and odd.stroke.dashoffset == 2.0


def test_paint_order_stroke_first() -> None:
    s = load('<rect id="a" width="2" height="2" fill="red" stroke="blue" paint-order="stroke"/>'
             '<rect id="b" width="2" height="2" fill="red" stroke="blue" paint-order="markers fill"/>')
    assert [p.id for p in s.paths] == ["a-stroke", "a", "b"]
    assert s.paths[0].fill is None and s.paths[0].stroke is not None and s.paths[1].stroke is None
    assert s.paths[2].fill is not None and s.paths[2].stroke is not None
    assert s.warnings == []


def test_clip_path_without_skia_pathops_warns(monkeypatch: pytest.MonkeyPatch) -> None:
    import svgshade.svg.clip as clip_mod

    monkeypatch.setattr(clip_mod, "pathops", None)
    s = load('<clipPath id="c"><rect width="1" height="1"/></clipPath>'
             '<rect id="r" width="10" height="10" clip-path="url(#c)"/>')
    assert [p.id for p in s.paths] == ["r"] and s.paths[0].points.numpy().max() == 10
    assert len(s.warnings) == 1 and s.warnings[0].startswith("clip-path")


def test_focal_radius_and_an_invalid_paint_fallback() -> None:
    """SVG 2's ``fr`` reaches the gradient (objectBoundingBox: a fifth of a 100 px box = 20);
    a url() whose fallback is not a colour (``icc-color``, gone from SVG 2) makes the whole fill
    declaration invalid: the initial black, as resvg and Chromium draw it."""
    src = f"""<svg {NS} width="200" height="100">
      <radialGradient id="g" fr="0.2"><stop offset="0"/><stop offset="1" stop-color="white"/></radialGradient>
      <rect width="100" height="100" fill="url(#g)"/>
      <rect x="100" width="100" height="100" fill="url(#g) green icc-color(acme, 0.1, 0.2, 0.3)"/>
      <rect x="100" width="10" height="10" fill="url(#g) green"/></svg>"""
    sc = svgshade.load_svg(src.encode())
    g = sc.paths[0].fill_paint
    assert g.kind == "radial" and g.coords == pytest.approx((0.5, 0.5, 0.5, 0.5, 0.5, 0.2))
    assert sc.paths[1].fill_paint is None and sc.paths[1].fill.tolist() == [0.0, 0.0, 0.0, 1.0]
    assert sc.paths[2].fill_paint is not None  # a colour fallback is valid
