"""The loader's layers: group opacity (folded only where exact), ``mask`` (maskUnits,
maskContentUnits, mask-type, mask on mask, mask on a child), ``mix-blend-mode`` and
``isolation``; then resvg's suite tests of those features against resvg's reference PNGs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _suite import assert_suite_test_passes

import svgshade
from svgshade.svg import SvgUnsupportedWarning

NS = 'xmlns="http://www.w3.org/2000/svg"'


def load(body: str) -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(f'<svg {NS} viewBox="0 0 200 100">{body}</svg>')


def spans(s: svgshade.Scene) -> list[tuple]:
    return [(la.start, la.stop, round(float(la.opacity), 6), la.blend, la.isolate, la.mask is not None)
            for la in s.layers]


def test_group_opacity_folds_one_fill_and_layers_more() -> None:
    s = load('<g opacity="0.5"><rect width="10" height="10" fill="red"/></g>')
    assert s.layers == [] and float(s.paths[0].fill[3]) == 0.5
    s = load('<g opacity="0.5"><rect width="10" height="10"/><rect x="5" width="10" height="10"/></g>'
             '<rect opacity="0.25" width="10" height="10" stroke="red"/>')
    assert spans(s) == [(0, 2, 0.5, "normal", False, False), (2, 3, 0.25, "normal", False, False)]
    assert [float(p.fill[3]) for p in s.paths] == [1.0, 1.0, 1.0]
    s = load('<g opacity="0.5"><g opacity="0.5"><rect width="1" height="1"/><rect width="1" height="1"/>'
             '</g></g>')
    assert spans(s) == [(0, 2, 0.25, "normal", False, False)]  # nested opacities: one layer
    assert load('<g opacity="0.5"></g><rect width="1" height="1"/>').layers == []


def test_blend_and_isolation() -> None:
    s = load('<rect width="10" height="10"/><g style="isolation:isolate">'
             '<rect width="10" height="10" style="mix-blend-mode:color-burn"/></g>')
    assert spans(s) == [(1, 2, 1.0, "normal", True, False), (1, 2, 1.0, "color-burn", False, False)]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        s = svgshade.load_svg(f'<svg {NS}><rect width="10" height="10" style="mix-blend-mode:xor"/></svg>')
    assert s.layers == [] and any("xor" in str(w.message) for w in rec)


def test_mask_units_region_and_transform() -> None:
    s = load('<mask id="m"><rect width="200" height="100" fill="white"/></mask>'
             '<rect x="10" y="20" width="50" height="20" mask="url(#m)" transform="translate(5 0)"/>')
    (la,) = s.layers
    m = la.mask
    assert m.kind == "luminance" and len(m.paths) == 1
    assert m.region == pytest.approx((10 - 5, 20 - 2, 60, 24))  # objectBoundingBox, -10 % / 120 %
    assert m.transform == pytest.approx((1, 0, 0, 1, 5, 0))
    assert m.paths[0].points.numpy().min(0).tolist() == pytest.approx([5, 0])  # content: user space
    s = load('<mask id="m" maskUnits="userSpaceOnUse" x="10%" y="1" width="50" height="50%" '
             'maskContentUnits="objectBoundingBox"><rect width="0.5" height="1"/></mask>'
             '<rect x="10" y="20" width="50" height="20" mask="url(#m)"/>')
    m = s.layers[0].mask
    assert m.region == pytest.approx((20, 1, 50, 50))  # percentages of the viewport
    pts = m.paths[0].points.numpy()
    assert pts.min(0).tolist() == pytest.approx([10, 20]) and pts.max(0).tolist() == pytest.approx([35, 40])


def test_mask_type_and_mask_on_mask() -> None:
    s = load('<mask id="a" mask-type="alpha"><rect width="5" height="5"/></mask>'
             '<mask id="b" style="mask-type: alpha" mask="url(#a)"><rect width="9" height="9"/></mask>'
             '<mask id="c" mask-type="alpha" style="mask-type: luminance"/>'
             '<rect width="10" height="10" mask="url(#b)"/><rect width="10" height="10" mask="url(#c)"/>')
    b, c = s.layers[0].mask, s.layers[1].mask
    assert b.kind == "alpha" and b.mask is not None and b.mask.kind == "alpha" and b.mask.mask is None
    assert c.kind == "luminance"  # the style wins over the attribute


def test_mask_on_a_child_inside_a_mask() -> None:
    s = load('<mask id="a"><rect width="5" height="5" fill="white"/></mask>'
             '<mask id="b"><rect width="9" height="9" fill="white" mask="url(#a)"/></mask>'
             '<rect width="10" height="10" mask="url(#b)"/>')
    (la,) = s.layers
    assert len(la.mask.paths) == 1 and len(la.mask.layers) == 1 and la.mask.layers[0].mask is not None


def test_masks_that_hide_or_are_ignored() -> None:
    s = load('<mask id="m"><rect width="200" height="100" fill="white"/></mask>'
             '<line x1="0" y1="5" x2="100" y2="5" stroke="black" mask="url(#m)"/>'  # no bbox height
             '<rect id="kept" width="10" height="10" mask="url(#missing)"/>'
             '<rect id="self" width="10" height="10" mask="url(#kept)"/>')
    assert [p.id for p in s.paths] == ["kept", "self"] and s.layers == []
    assert any("does not reference a <mask>" in w for w in s.warnings)
    s = load('<mask id="r" mask="url(#r)"><rect width="9" height="9"/></mask>'
             '<rect width="10" height="10" mask="url(#r)"/>')
    assert s.paths == [] and any("recursive" in w for w in s.warnings)


def test_layered_render_differs_from_the_folded_one_where_children_overlap() -> None:
    s = load('<g opacity="0.5"><rect width="100" height="100" fill="red"/>'
             '<rect x="50" width="100" height="100" fill="blue"/></g>')
    img = svgshade.render(s, 200, 100, background="white", backend="reference").numpy()
    assert img[50, 75].tolist() == pytest.approx([0.5, 0.5, 1.0, 1.0], abs=1e-6)  # blue over red, faded
    flat = svgshade.render(s.flatten_layers(), 200, 100, background="white", backend="reference").numpy()
    assert np.abs(flat[50, 75] - img[50, 75]).max() > 0.1


SUITE_TESTS = [
    "masking/mask/simple-case", "masking/mask/mask-on-child", "masking/mask/mask-on-self",
    "masking/mask/mask-on-self-with-mixed-mask-type", "masking/mask/mask-type-in-style",
    "masking/mask/maskUnits=userSpaceOnUse-with-rect", "masking/mask/nested-objectBoundingBox",
    "masking/mask/on-a-horizontal-line", "masking/mask/on-a-small-object",
    "masking/mask/transform-on-shape", "masking/mask/with-clip-path", "masking/mask/with-opacity-1",
    "masking/mask/invalid-FuncIRI", "painting/mix-blend-mode/hue", "painting/mix-blend-mode/saturation",
    "painting/mix-blend-mode/color-dodge", "painting/mix-blend-mode/opacity-on-element",
    "painting/mix-blend-mode/xor", "painting/opacity/group-opacity", "painting/opacity/mixed-group-opacity",
]


@pytest.mark.parametrize("name", SUITE_TESTS)
def test_against_resvg_reference(name: str) -> None:
    assert_suite_test_passes(name)
