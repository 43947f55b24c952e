"""Structure features of SVG 2 / CSS: transform-origin, the CSS transform property, every CSS
length unit, internal entities, conditional attributes, invalid attributes read as unspecified.

Checked against known geometry, and on resvg's own suite (its reference PNGs) with the criterion
of tools/resvg_suite.py where ../shared/data/resvg-suite is present.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
from _suite import assert_suite_test_passes

import svgshade
from svgshade.errors import SvgParseError
from svgshade.svg import SvgUnsupportedWarning
from svgshade.svg.style import LengthContext, parse_length

NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'


def load(body: str, head: str = 'viewBox="0 0 200 200"') -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(f"<svg {NS} {head}>{body}</svg>")


def corners(p: svgshade.Path) -> np.ndarray:
    """The on-curve points of a path (every third point)."""
    return p.points.numpy()[::3]


# -- transform-origin and the CSS transform property ------------------------------------------
@pytest.mark.parametrize("origin, point", [
    ("center", (100, 100)), ("50% 50%", (100, 100)), ("100px 100px", (100, 100)),
    ("bottom", (100, 200)), ("25% top", (50, 0)), ("top left", (0, 0)), ("right 10", (200, 10)),
    ("left bottom", (0, 200)), ("30", (30, 100)),
])
def test_transform_origin_equals_translate_rotate_translate(origin: str, point: tuple[float, float]) -> None:
    ox, oy = point
    s = load(f'<rect x="80" y="80" width="40" height="40" transform="rotate(45)" '
             f'transform-origin="{origin}"/>'
             f'<rect x="80" y="80" width="40" height="40" '
             f'transform="translate({ox} {oy}) rotate(45) translate({-ox} {-oy})"/>')
    a, b = s.paths
    assert np.allclose(a.points.numpy(), b.points.numpy(), atol=1e-4)


def test_transform_origin_in_style_and_on_groups() -> None:
    s = load('<g transform="scale(2)" style="transform-origin: 100px 100px"><rect x="90" y="90" '
             'width="20" height="20"/></g>')
    pts = corners(s.paths[0])
    assert pts.min(0).tolist() == pytest.approx([80, 80]) and pts.max(0).tolist() == pytest.approx([120, 120])


def test_transform_origin_without_transform_changes_nothing() -> None:
    s = load('<rect x="80" y="80" width="40" height="40" transform-origin="top left"/>')
    assert corners(s.paths[0]).min(0).tolist() == pytest.approx([80, 80])


def test_css_transform_property_wins_over_the_attribute() -> None:
    s = load('<rect x="10" y="10" width="80" height="80" transform="scale(5)" style="transform: scale(2)"/>'
             '<rect width="10" height="10" style="transform: translate(10px, 20px) rotate(0.25turn)"/>')
    a, b = s.paths
    assert corners(a).max(0).tolist() == pytest.approx([180, 180])
    # rotate 90° then translate: (10, 0) → (0, 10) → (10, 30)
    assert corners(b)[1].tolist() == pytest.approx([10, 30], abs=1e-5)


def test_transform_origin_on_a_user_space_gradient() -> None:
    s = load('<radialGradient id="g" gradientUnits="userSpaceOnUse" gradientTransform="scale(2)" '
             'transform-origin="center" cx="100" cy="100" r="50"><stop/><stop offset="1" stop-color="red"/>'
             '</radialGradient><rect width="200" height="200" fill="url(#g)"/>')
    g = s.paths[0].fill_paint
    assert g is not None
    # scale(2) about (100, 100) keeps the centre where it is: x' = 2x - 100
    assert g.transform == pytest.approx((2, 0, 0, 2, -100, -100))


def test_invalid_or_singular_transforms_are_ignored() -> None:
    with pytest.warns(SvgUnsupportedWarning, match="bad transform"):
        s = svgshade.load_svg(f'<svg {NS}><rect width="10" height="10" transform="qwe"/></svg>')
    assert corners(s.paths[0]).max(0).tolist() == pytest.approx([10, 10])
    s = load('<linearGradient id="g" gradientTransform="matrix(0 0 0 0 0 0)"><stop/>'
             '<stop offset="1" stop-color="red"/></linearGradient>'
             '<rect width="10" height="10" fill="url(#g)"/>')
    g = s.paths[0].fill_paint
    assert g is not None and g.transform == pytest.approx((10, 0, 0, 10, 0, 0))  # the bbox mapping only


# -- lengths ---------------------------------------------------------------------------------
def test_every_css_length_unit() -> None:
    ctx = LengthContext(font_size=20.0, root_font_size=32.0, viewport=(400.0, 200.0))
    want = {
        "2em": 40, "2ex": 20, "2ch": 20, "1ic": 20, "1lh": 24, "2rem": 64, "1rex": 16, "1rlh": 38.4,
        "10vw": 40, "10vh": 20, "10vi": 40, "10vb": 20, "10vmin": 20, "10vmax": 40,
        "1in": 96, "72pt": 96, "6pc": 96, "25.4mm": 96, "2.54cm": 96, "101.6Q": 96, "7px": 7, "7": 7,
        "50%": 25, "1E1PX": 10,
    }
    for text, value in want.items():
        assert parse_length(text, 50.0, ctx=ctx) == pytest.approx(value), text
    for bad in ("44mmx", "inherit", "1 0", "px", "10 px%"):
        assert parse_length(bad, ctx=ctx) is None, bad


def test_font_relative_lengths_follow_the_cascade() -> None:
    s = load('<g font-size="20"><rect x="1em" y="1em" width="8em" height="8em"/>'
             '<g font-size="50%"><rect width="2em" height="1rem"/></g></g>', head='viewBox="0 0 200 200" '
             'font-size="32"')
    a, b = s.paths
    assert corners(a).min(0).tolist() == pytest.approx([20, 20])
    assert corners(a).max(0).tolist() == pytest.approx([180, 180])
    assert corners(b).max(0).tolist() == pytest.approx([20, 32])  # 2 × 10 px, 1 × the root's 32 px


def test_viewport_units_use_the_root_viewport() -> None:
    s = load('<rect x="5vw" y="5vh" width="30vw" height="30vh"/>', head='width="400" height="200" '
             'viewBox="0 0 400 200"')
    pts = corners(s.paths[0])
    assert pts.min(0).tolist() == pytest.approx([20, 10]) and pts.max(0).tolist() == pytest.approx([140, 70])


def test_stroke_lengths_in_em() -> None:
    s = load('<path d="M0 0 H100" stroke="red" stroke-width="0.5em" font-size="20"/>')
    assert s.paths[0].stroke is not None and float(s.paths[0].stroke.width) == pytest.approx(10)


def test_invalid_length_reads_as_unspecified() -> None:
    with pytest.warns(SvgUnsupportedWarning, match="bad length"):
        s = svgshade.load_svg(f'<svg {NS}><rect width="44mmx" height="10"/><rect x="inherit" width="5" '
                              'height="5"/></svg>')
    assert len(s.paths) == 1  # no width: the first rect is not drawn
    assert corners(s.paths[0]).min(0).tolist() == pytest.approx([0, 0])


# -- entities --------------------------------------------------------------------------------
def test_internal_entities_expand_like_illustrator_exports() -> None:
    text = ('<?xml version="1.0"?><!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" '
            '"http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd" [\n'
            '<!ENTITY ns_svg "http://www.w3.org/2000/svg">\n<!-- a comment -->\n'
            '<!ENTITY st0 "fill:#FF0000;">'
            '<!ENTITY shape "<rect width=\'4\' height=\'2\' style=\'&st0;\'/>">\n'
            ']><svg xmlns="&ns_svg;" viewBox="0 0 10 10"><!-- &undefined; in a comment -->&shape;'
            '<rect x="5" width="1" height="1" style="&st0;"/><desc>&amp;&lt;</desc></svg>')
    s = svgshade.load_svg(text)
    assert len(s.paths) == 2
    assert [float(v) for v in s.paths[0].fill] == pytest.approx([1, 0, 0, 1])
    assert corners(s.paths[0]).max(0).tolist() == pytest.approx([4, 2])


@pytest.mark.parametrize("decl, msg", [
    ('<!ENTITY x SYSTEM "file:///etc/passwd">', "external"),
    ('<!ENTITY x PUBLIC "-//x" "http://example.com/x">', "external"),
    ('<!ENTITY % x "a">', "parameter"),
    ('<!ENTITY x "&y;"><!ENTITY y "&x;">', "itself"),
    ('<!ENTITY x "&nope;">', "undefined"),
])
def test_unsafe_entities_are_refused(decl: str, msg: str) -> None:
    with pytest.raises(SvgParseError, match=msg):
        svgshade.load_svg(f'<!DOCTYPE svg [{decl}]><svg xmlns="http://www.w3.org/2000/svg"><desc>&x;</desc></svg>')


def test_billion_laughs_fails_fast() -> None:
    decls = '<!ENTITY lol "lol">' + "".join(
        f'<!ENTITY lol{i} "{("&lol%s;" % (i - 1 if i > 1 else "")) * 10}">' for i in range(1, 10))
    t0 = time.perf_counter()
    with pytest.raises(SvgParseError, match="budget"):
        svgshade.load_svg(f'<!DOCTYPE svg [{decls}]><svg xmlns="http://www.w3.org/2000/svg">&lol9;</svg>')
    assert time.perf_counter() - t0 < 0.5
    # Many references to a modest entity also hit the budget of the whole document.
    big = "x" * 5000
    with pytest.raises(SvgParseError, match="budget"):
        svgshade.load_svg(f'<!DOCTYPE svg [<!ENTITY a "{big}">]><svg xmlns="http://www.w3.org/2000/svg">'
                          + "<desc>&a;</desc>" * 300 + "</svg>")


# -- conditional processing, href precedence -------------------------------------------------
def test_system_language_applies_outside_switch() -> None:
    s = load('<rect width="1" height="1" systemLanguage="ru-RU"/>'
             '<rect width="2" height="2" systemLanguage="en"/>'
             '<rect width="3" height="3" requiredExtensions="http://example.com/x"/>')
    assert len(s.paths) == 1 and corners(s.paths[0]).max() == pytest.approx(2)


def test_plain_href_wins_over_xlink_href() -> None:
    s = load('<rect id="a" width="1" height="1"/><rect id="b" width="5" height="5"/>'
             '<g id="defs" display="none"/><use href="#b" xlink:href="#a" x="100"/>')
    assert corners(s.paths[-1]).max(0).tolist() == pytest.approx([105, 5])


# -- clipPathUnits=objectBoundingBox ---------------------------------------------------------
def test_clip_path_in_object_bounding_box_units_of_a_group() -> None:
    pytest.importorskip("pathops")
    s = load('<clipPath id="c" clipPathUnits="objectBoundingBox"><rect width="0.5" height="1"/></clipPath>'
             '<g clip-path="url(#c)"><rect x="20" y="20" width="160" height="160" opacity="0"/>'
             '<rect x="40" y="40" width="120" height="120" fill="green"/></g>')
    # the group's box is 20..180 (the transparent rect counts): the clip keeps x < 100
    pts = np.concatenate([p.points.numpy() for p in s.paths])
    assert pts[:, 0].max() == pytest.approx(100, abs=1e-3) and pts[:, 0].min() == pytest.approx(20, abs=1e-3)


def test_clip_path_on_a_clip_path_child_and_recursion() -> None:
    pytest.importorskip("pathops")
    s = load('<clipPath id="half"><rect width="50" height="200"/></clipPath>'
             '<clipPath id="c"><rect width="100" height="100" clip-path="url(#half)"/></clipPath>'
             '<rect width="200" height="200" clip-path="url(#c)"/>'
             '<clipPath id="r" clip-path="url(#r)"><rect width="10" height="10"/></clipPath>'
             '<rect width="200" height="200" clip-path="url(#r)"/>')
    a, b = s.paths
    assert a.points.numpy().max(0).tolist() == pytest.approx([50, 100], abs=1e-3)
    assert b.points.numpy().max(0).tolist() == pytest.approx([10, 10], abs=1e-3)  # recursion cut


def test_clip_path_on_the_root_and_clip_rule_inherited_where_defined() -> None:
    pytest.importorskip("pathops")
    s = load('<g clip-rule="evenodd"><clipPath id="c"><path d="M0 0H100V100H0Z M25 25H75V75H25Z"/>'
             '</clipPath></g><rect width="200" height="200"/>',
             head='viewBox="0 0 200 200" clip-path="url(#c)"')
    (p,) = s.paths
    assert p.points.numpy().max(0).tolist() == pytest.approx([100, 100], abs=1e-3)
    assert len(p.segments) == 2  # the hole of the even-odd clip


def test_context_gradient_uses_the_use_bounding_box() -> None:
    s = load('<linearGradient id="g"><stop/><stop offset="1" stop-color="red"/></linearGradient>'
             '<g id="a"><rect x="50" width="50" height="10" fill="context-fill"/>'
             '<rect width="10" height="10"/></g><use href="#a" fill="url(#g)"/>')
    # drawn: the black rect of the group itself (context-fill outside a context is none), then
    # through the use the context-filled rect and the rect that inherits the gradient
    assert len(s.paths) == 3 and s.paths[0].fill_paint is None
    ctx, own = s.paths[1].fill_paint, s.paths[2].fill_paint
    assert ctx is not None and ctx.transform[0] == pytest.approx(100)  # the use's box is 0..100 wide
    assert own is not None and own.transform[0] == pytest.approx(10)  # its own box


def test_symbol_clips_to_its_viewport() -> None:
    pytest.importorskip("pathops")
    s = load('<symbol id="s"><rect x="-20" y="-10" width="120" height="120"/></symbol>'
             '<use href="#s" width="50" height="60" transform="translate(50 50)"/>'
             '<symbol id="t" overflow="visible"><rect x="-20" width="10" height="10"/></symbol>'
             '<use href="#t"/>')
    a, b = s.paths
    assert a.points.numpy().min(0).tolist() == pytest.approx([50, 50], abs=1e-3)
    assert a.points.numpy().max(0).tolist() == pytest.approx([100, 110], abs=1e-3)
    assert b.points.numpy().min(0).tolist() == pytest.approx([-20, 0])


def test_root_background_color() -> None:
    s = load('<rect width="10" height="10"/>', head='viewBox="0 0 200 100" width="200" height="100" '
             'style="background-color: #0000ff80"')
    bg, r = s.paths
    assert bg.fill is not None and bg.fill.tolist() == pytest.approx([0, 0, 1, 128 / 255], abs=1e-6)
    assert bg.points.numpy().max(0).tolist() == pytest.approx([200, 100])
    assert r.fill is not None and r.fill.tolist() == [0, 0, 0, 1]
    assert len(load('<rect width="10" height="10" style="background-color: red"/>').paths) == 1  # root only


# -- resvg's suite: the features above against resvg's reference PNGs ------------------------
SUITE_TESTS = [
    "structure/transform-origin/on-shape", "structure/transform-origin/on-group",
    "structure/transform-origin/bottom", "structure/transform-origin/keyword-length",
    "structure/transform-origin/on-gradient-user-space-on-use",
    "structure/style-attribute/transform", "structure/systemLanguage/ru-Ru",
    "structure/svg/elements-via-ENTITY-reference-1", "structure/svg/elements-via-ENTITY-reference-3",
    "structure/use/indirect-recursive-3", "structure/use/self-recursive", "shapes/rect/em-values",
    "shapes/rect/invalid-length", "shapes/rect/invalid-coordinates",
    "paint-servers/linearGradient/href-precedence-over-xlink",
    "paint-servers/linearGradient/invalid-gradientTransform", "painting/opacity/bBox-impact",
    "masking/clipPath/transform-on-clipPath", "structure/symbol/content-outside-the-viewbox",
    "structure/symbol/with-viewBox-and-custom-use-rect", "structure/svg/background-color",
    "structure/svg/zero-size", "shapes/rect/negative-rx-attribute-resolving",
    "shapes/path/invalid-data-in-L", "shapes/path/negative-sweep-flag-value",
    "shapes/path/no-commawsp-before-arc-flags", "shapes/polyline/ignore-odd-points",
    "shapes/polyline/stop-processing-on-invalid-data",
]



def test_preserve_aspect_ratio_none_stretches_the_points() -> None:
    """``none`` maps the viewBox onto the viewport per axis: the stretch is baked into the points
    and the view_box is the stretched one (the Scene maps it uniformly)."""
    sc = svgshade.load_svg(f'<svg {NS} width="200" height="100" viewBox="10 0 100 200" '
                           'preserveAspectRatio="none"><rect x="10" y="20" width="50" height="60"/></svg>')
    assert sc.canvas.view_box == pytest.approx((20.0, 0.0, 200.0, 100.0))
    pts = sc.paths[0].points.numpy()
    assert pts.min(0) == pytest.approx((20.0, 10.0)) and pts.max(0) == pytest.approx((120.0, 40.0))
    same = svgshade.load_svg(f'<svg {NS} width="200" height="100" viewBox="0 0 100 200"><rect/></svg>')
    assert same.canvas.view_box != sc.canvas.view_box  # meet (the default) is not stretched


def test_zero_size_draws_nothing() -> None:
    """SVG: a zero width or height disables rendering (resvg's structure/svg/zero-size: an empty
    image); warned, not refused."""
    with pytest.warns(SvgUnsupportedWarning, match="empty size"):
        sc = svgshade.load_svg(f'<svg {NS} width="0" height="0"><rect width="10" height="10"/></svg>')
    assert sc.paths == [] and sc.canvas.width > 0
    img = svgshade.render(sc, 20, 20, backend="reference")
    assert float(img[..., 3].max()) == 0.0


@pytest.mark.parametrize("name", SUITE_TESTS)
def test_against_resvg_reference(name: str) -> None:
    assert_suite_test_passes(name)
