"""Pattern paint as the loader builds it: one tile of vector content (``PatternTile``) repeated
under the painted shape's alpha mask (rendering: tests/test_pattern_raster.py).

Known geometry (the tile, its transform and scale, the mask), then resvg's suite against its
reference PNGs with the criterion of tools/resvg_suite.py where present.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _suite import assert_suite_test_passes

import svgshade
from svgshade.svg import SvgUnsupportedWarning

pytest.importorskip("pathops")
NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'


def load(body: str) -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(f'<svg {NS} viewBox="0 0 200 200">{body}</svg>')


def boxes(paths: list) -> list[list[float]]:
    return sorted(np.concatenate([p.points.numpy().min(0), p.points.numpy().max(0)]).round(3).tolist()
                  for p in paths)


def test_user_space_tile_repeats_seen_through_the_shape() -> None:
    s = load('<pattern id="p" patternUnits="userSpaceOnUse" width="20" height="20">'
             '<rect width="10" height="10" fill="green"/></pattern>'
             '<rect x="5" y="0" width="40" height="20" fill="url(#p)"/>')
    # no paths of its own and no layer: one repeated tile seen through the rect (white, exact)
    assert s.paths == [] and s.layers == [] and len(s.images) == 1
    im = s.images[0]
    assert im.tile is not None and im.tile.size == pytest.approx((20, 20))
    assert boxes(im.tile.shape) == [[5, 0, 45, 20]] and im.tile.bounds == pytest.approx((5, 0, 45, 20))
    assert im.tile.shape[0].fill.tolist() == [1, 1, 1, 1]
    assert im.transform == pytest.approx((1, 0, 0, 1, 0, 0))
    assert boxes(im.tile.paths) == [[0, 0, 10, 10]]
    assert im.tile.paths[0].fill.tolist() == pytest.approx([0, 128 / 255, 0, 1])


def test_object_bounding_box_units_transform_and_href() -> None:
    s = load('<pattern id="base" width="0.5" height="1" patternContentUnits="objectBoundingBox">'
             '<rect width="0.25" height="0.5" fill="green"/></pattern>'
             '<pattern id="p" href="#base" patternTransform="translate(5 0)"/>'
             '<rect x="100" y="100" width="40" height="20" fill="url(#p)" fill-opacity="0.5"/>')
    # tile 20 × 20 at (105, 100) (the box's corner, then patternTransform), content 10 × 10
    im = s.images[0]
    assert im.tile is not None and im.tile.size == pytest.approx((20, 20))
    assert im.transform == pytest.approx((1, 0, 0, 1, 105, 100))
    assert boxes(im.tile.paths) == [[0, 0, 10, 10]]
    assert im.opacity == pytest.approx(0.5)


def test_tile_scale_follows_the_pattern_transform() -> None:
    s = load('<pattern id="p" patternUnits="userSpaceOnUse" width="10" height="4" '
             'patternTransform="scale(3 2)"><rect width="5" height="2" fill="green"/></pattern>'
             '<rect width="100" height="100" fill="url(#p)"/>')
    # tile units are root-user-sized along each axis (tiny-skia's get_scale): 30 × 8, content 15 × 4
    im = s.images[0]
    assert im.tile is not None and im.tile.size == pytest.approx((30, 8))
    assert boxes(im.tile.paths) == [[0, 0, 15, 4]]
    assert im.transform == pytest.approx((1, 0, 0, 1, 0, 0))


def test_recursive_pattern_paints_nothing_where_it_recurs() -> None:
    s = load('<pattern id="p" patternUnits="userSpaceOnUse" width="50" height="50">'
             '<rect width="50" height="50" fill="url(#p)" stroke="green"/></pattern>'
             '<rect width="100" height="50" fill="url(#p)"/>')
    # the content's own fill is the pattern itself: none; its stroke stays
    tile = s.images[0].tile
    assert tile is not None and not tile.images
    assert [p.fill for p in tile.paths] == [None]
    assert tile.paths[0].stroke is not None
    assert tile.paths[0].stroke.color.tolist() == pytest.approx([0, 128 / 255, 0, 1])


SUITE_TESTS = [
    "paint-servers/pattern/simple-case", "paint-servers/pattern/with-patternTransform",
    "paint-servers/pattern/viewBox-via-xlink-href", "paint-servers/pattern/overflow=visible",
    "paint-servers/pattern/nested-objectBoundingBox", "paint-servers/pattern/display=none-on-child",
    "structure/transform-origin/on-pattern-object-bounding-box",
    "paint-servers/pattern/patternContentUnits=objectBoundingBox", "paint-servers/pattern/self-recursive",
    "paint-servers/pattern/recursive-on-child", "paint-servers/pattern/pattern-on-child",
    "painting/context/with-pattern-objectBoundingBox-in-use",
]


@pytest.mark.parametrize("name", SUITE_TESTS)
def test_against_resvg_reference(name: str) -> None:
    assert_suite_test_passes(name)


def test_bounding_box_paints_on_a_line_use_their_fallback() -> None:
    s = load('<pattern id="p"><rect width="50" height="50" fill="red"/></pattern>'
             '<linearGradient id="g"><stop stop-color="red"/><stop offset="1" stop-color="blue"/>'
             '</linearGradient>'
             '<line x2="100" stroke="url(#p) green"/><line x2="100" stroke="url(#g) #0000ff"/>'
             '<line x2="100" stroke="url(#p)"/>')
    assert [p.stroke.color.tolist() for p in s.paths if p.stroke is not None] == [
        pytest.approx([0, 128 / 255, 0, 1]), pytest.approx([0, 0, 1, 1])]


def test_stop_color_inherits_color_from_its_gradient() -> None:
    s = load('<linearGradient id="g" color="#00ff00"><stop stop-color="yellow"/>'
             '<stop offset="1" stop-color="currentColor"/></linearGradient>'
             '<rect width="10" height="10" fill="url(#g)"/>')
    g = s.paths[0].fill_paint
    assert g is not None and g.stops[1].color == pytest.approx((0, 1, 0, 1))
