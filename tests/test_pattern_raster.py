"""Pattern paint drawn as resvg draws it: the tile rendered once at device resolution and repeated
(svgshade/raster/image_layer.py) under the painted shape's exact coverage.

Against independent constructions: the same content drawn as a plain fill or stroke (a solid
tile must equal a solid paint exactly: no seams where repeats abut), checkerboards built in
numpy, a rotated and scaled checkerboard evaluated analytically at pixel centres, and a
save_svg round trip.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import svgshade
from svgshade.raster.forward import premult_array
from svgshade.svg import SvgUnsupportedWarning
from svgshade.svg.write import scene_to_svg_string

NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'
GREEN = 128 / 255


def load(body: str, size: int = 100) -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(f'<svg {NS} width="{size}" height="{size}" viewBox="0 0 {size} {size}">'
                                 f'{body}</svg>', tensors=False)


def draw(body: str, px: int = 100, size: int = 100) -> np.ndarray:
    """Premultiplied float64 [px, px, 4] of ``body`` on a ``size`` user-unit canvas."""
    return premult_array(load(body, size), px, px, "reference").astype(np.float64)


def checker(h: int, w: int, cell: int, ox: int = 0, oy: int = 0) -> np.ndarray:
    """Premultiplied opaque green where ((x - ox) // cell + (y - oy) // cell) is even, else clear."""
    yy, xx = np.mgrid[0:h, 0:w]
    on = (((xx - ox) // cell + (yy - oy) // cell) % 2) == 0
    out = np.zeros((h, w, 4))
    out[on] = (0.0, GREEN, 0.0, 1.0)
    return out


FULL = '<rect width="100" height="100" fill="url(#p)"/>'
CHECKER_TILE = ('<pattern id="p" patternUnits="userSpaceOnUse" x="{x}" y="{y}" width="20" height="20"{extra}>'
                '<rect width="10" height="10" fill="green"/><rect x="10" y="10" width="10" height="10" '
                'fill="green"/></pattern>')


def test_a_solid_tile_equals_a_solid_fill_exactly() -> None:
    # tile edges fall at fractional pixels (x = 0.3 user → 0.45 px at 1.5 px/unit), where copies
    # of vector content clipped per tile would leave seams; the repeated raster tile does not
    pat = ('<pattern id="p" patternUnits="userSpaceOnUse" x="0.3" y="0.7" width="10" height="10">'
           '<rect width="10" height="10" fill="green"/></pattern>')
    shape = 'x="3.3" y="4.1" width="50.7" height="40.2"'
    a = draw(pat + f'<rect {shape} fill="url(#p)"/>', px=150)
    b = draw(f'<rect {shape} fill="green"/>', px=150)
    assert b[..., 3].sum() > 1000
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def test_a_pattern_on_a_stroke_equals_the_solid_stroke() -> None:
    pat = ('<pattern id="p" patternUnits="userSpaceOnUse" x="0.3" width="10" height="10">'
           '<rect width="10" height="10" fill="green"/></pattern>')
    shape = 'cx="50" cy="50" r="30.3" fill="none" stroke-width="5.5" stroke-dasharray="17 5"'
    a = draw(pat + f'<circle {shape} stroke="url(#p)"/>', px=150)
    b = draw(f'<circle {shape} stroke="green"/>', px=150)
    assert b[..., 3].sum() > 1000
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def test_checkerboard_fill_equals_a_numpy_checkerboard() -> None:
    for x, y in ((0, 0), (5, 3), (-7, 12)):
        got = draw(CHECKER_TILE.format(x=x, y=y, extra="") + FULL)
        np.testing.assert_allclose(got, checker(100, 100, 10, x, y), rtol=0, atol=1e-6)


def test_checkerboard_on_a_stroke_is_the_checkerboard_inside_the_stroke_only() -> None:
    got = draw(CHECKER_TILE.format(x=0, y=0, extra="")
               + '<rect x="20" y="20" width="60" height="60" fill="none" stroke="url(#p)" '
               'stroke-width="10"/>')
    ring = np.zeros((100, 100), bool)
    ring[15:85, 15:85] = True
    ring[25:75, 25:75] = False
    want = checker(100, 100, 10) * ring[..., None]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)


def test_pattern_fill_opacity_scales_the_tile() -> None:
    got = draw(CHECKER_TILE.format(x=0, y=0, extra="")
               + '<rect width="100" height="100" fill="url(#p)" fill-opacity="0.25"/>')
    np.testing.assert_allclose(got, checker(100, 100, 10) * 0.25, rtol=0, atol=1e-6)


def test_pattern_transform_scale_equals_the_bigger_tile() -> None:
    small = ('<pattern id="p" patternUnits="userSpaceOnUse" width="10" height="10" '
             'patternTransform="scale(2)">'
             '<rect width="5" height="5" fill="green"/><rect x="5" y="5" width="5" height="5" fill="green"/>'
             '</pattern>')
    got = draw(small + '<rect width="100" height="100" fill="url(#p)"/>')
    np.testing.assert_allclose(got, checker(100, 100, 10), rtol=0, atol=1e-6)


@pytest.mark.parametrize("angle", [30.0, 90.0])
def test_rotated_scaled_checkerboard_matches_the_known_transform(angle: float) -> None:
    """Away from cell edges (the bicubic filter softens 1-2 px there), each pixel is the
    colour of the cell its centre maps to through the inverse patternTransform."""
    k = 1.5  # px per user unit
    extra = f' patternTransform="rotate({angle} 50 50) scale(1.5)"'
    got = draw(CHECKER_TILE.format(x=0, y=0, extra=extra) + '<rect width="100" height="100" fill="url(#p)"/>',
               px=150)
    yy, xx = np.mgrid[0:150, 0:150].astype(np.float64)
    ux, uy = (xx + 0.5) / k - 50, (yy + 0.5) / k - 50  # user space about the rotation centre
    t = math.radians(-angle)
    px = (math.cos(t) * ux - math.sin(t) * uy + 50) / 1.5  # pattern space
    py = (math.sin(t) * ux + math.cos(t) * uy + 50) / 1.5
    on = ((np.floor(px / 10) + np.floor(py / 10)) % 2) == 0
    edge = np.minimum(np.abs(px / 10 - np.round(px / 10)), np.abs(py / 10 - np.round(py / 10))) * 10
    inside = edge * 1.5 * k > 2.5  # more than 2.5 device pixels from a cell edge
    assert inside.sum() > 8000
    want = np.where(on[..., None], np.array([0.0, GREEN, 0.0, 1.0]), 0.0)
    np.testing.assert_allclose(got[inside], want[inside], rtol=0, atol=1.5 / 255)


def test_object_bounding_box_units_make_the_tile_from_the_box() -> None:
    pat = ('<pattern id="p" width="0.25" height="0.5" patternContentUnits="objectBoundingBox">'
           '<rect width="0.125" height="0.25" fill="green"/>'
           '<rect x="0.125" y="0.25" width="0.125" height="0.25" fill="green"/></pattern>')
    got = draw(pat + '<rect x="20" y="30" width="80" height="40" fill="url(#p)"/>')
    want = checker(100, 100, 10, 20, 30)
    want[:30] = 0
    want[70:] = 0
    want[:, :20] = 0
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)


def test_tile_period_is_whole_device_pixels_as_resvg() -> None:
    # a 25-unit tile at 1.5 px/unit is a 37.5 px pixmap in resvg: rounded to 38, so the period
    # is 38 px (paint-servers/pattern/self-recursive shows the drift); the content stays 37.5
    pat = ('<pattern id="p" patternUnits="userSpaceOnUse" width="25" height="25">'
           '<rect width="25" height="25" fill="green"/></pattern>')
    got = draw(pat + '<rect width="100" height="100" fill="url(#p)"/>', px=150)
    row = got[10, :, 3]
    # pixmap column 37 is half covered (37.5 px of content); it recurs every 38 px
    np.testing.assert_allclose(row[[37, 75, 113]], 0.5, atol=1 / 255)
    np.testing.assert_allclose(row[[36, 38, 74, 76, 112, 114]], 1.0, atol=1e-6)


def test_tile_under_a_clip_is_clipped_exactly() -> None:
    pytest.importorskip("pathops")
    pat = ('<pattern id="p" patternUnits="userSpaceOnUse" width="10" height="10">'
           '<rect width="10" height="10" fill="green"/></pattern><clipPath id="c"><circle cx="50" cy="50" '
           'r="33.3"/></clipPath>')
    a = draw(pat + '<rect width="100" height="100" fill="url(#p)" clip-path="url(#c)"/>')
    b = draw('<clipPath id="c"><circle cx="50" cy="50" r="33.3"/></clipPath>'
             '<rect width="100" height="100" fill="green" clip-path="url(#c)"/>')
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def test_save_svg_writes_the_shape_with_a_pattern_and_renders_the_same() -> None:
    body = (CHECKER_TILE.format(x=3, y=0, extra=' patternTransform="rotate(20)"')
            + '<rect id="r" x="10" y="10" width="70" height="60" fill="url(#p)" stroke="url(#p)" '
            'stroke-width="6"/>')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        scene = svgshade.load_svg(f'<svg {NS} width="100" height="100">{body}</svg>')
    text = scene_to_svg_string(scene)
    assert 'id="r" ' in text and 'fill="url(#svgshade-pattern-' in text and 'stroke="url(#' in text
    assert "<mask" not in text  # the shape itself carries the paint
    again = svgshade.load_svg(text, tensors=False)
    a = premult_array(scene, 100, 100, "reference")
    b = premult_array(again, 100, 100, "reference")
    assert a[..., 3].sum() > 1000
    np.testing.assert_allclose(a, b, rtol=0, atol=2e-6)


def test_flatten_layers_keeps_a_pattern_paint_inside_a_faded_group() -> None:
    # a pattern paint is one self-contained image (tile + shape): the flat list the pipeline
    # uses draws it where the layered scene does -- inside the circle, not over its bounding
    # box -- with the group's opacity folded in
    body = (CHECKER_TILE.format(x=0, y=0, extra="") + '<g opacity="0.5"><circle cx="35" cy="35" r="25" '
            'fill="url(#p)"/><circle cx="80" cy="80" r="12" fill="blue"/></g>')
    scene = load(body)
    assert scene.layers
    flat = scene.flatten_layers()
    assert not flat.layers
    got = premult_array(flat, 100, 100, "reference").astype(np.float64)
    yy, xx = np.mgrid[0:100, 0:100] + 0.5
    r = np.hypot(xx - 35, yy - 35)
    inside, outside = r < 24, (r > 26) & (np.hypot(xx - 80, yy - 80) > 13)
    want = checker(100, 100, 10) * 0.5
    np.testing.assert_allclose(got[inside], want[inside], rtol=0, atol=1e-6)
    np.testing.assert_allclose(got[outside], 0.0, rtol=0, atol=1e-6)


def test_recursive_patterns_are_cut_once_in_the_document() -> None:
    """usvg's fix: patt2's child paints with patt1, whose content paints with patt2, so that
    child's fill becomes none everywhere; patt1's child keeps its fill (resvg's
    paint-servers/pattern/recursive-on-child)."""
    defs = ('<pattern id="patt1" patternUnits="userSpaceOnUse" width="40" height="25">'
            '<rect width="40" height="25" fill="url(#patt2)" stroke="green"/></pattern>'
            '<pattern id="patt2" patternUnits="userSpaceOnUse" width="40" height="25">'
            '<rect width="40" height="25" fill="url(#patt1)" stroke="green"/></pattern>')
    one = load(defs + '<rect width="80" height="50" fill="url(#patt1)"/>')
    two = load(defs + '<rect width="80" height="50" fill="url(#patt2)"/>')
    t1, t2 = one.images[0].tile, two.images[0].tile
    assert t1 is not None and t2 is not None
    assert len(t1.images) == 1 and t1.images[0].tile is not None  # patt1's rect is filled with patt2
    inner = t1.images[0].tile
    assert not inner.images and all(p.fill is None for p in inner.paths)  # ... whose rect has no fill
    assert not t2.images and all(p.fill is None for p in t2.paths)  # patt2 alone: the same, stroke only
    assert all(p.stroke is not None for p in t2.paths)
