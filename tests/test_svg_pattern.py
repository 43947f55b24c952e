"""Pattern paint, drawn at load time as one clipped copy of the content per tile.

Known geometry (where the tiles land, how they are clipped), then resvg's suite against its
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


def boxes(s: svgshade.Scene) -> list[list[float]]:
    return sorted(np.concatenate([p.points.numpy().min(0), p.points.numpy().max(0)]).round(3).tolist()
                  for p in s.paths)


def test_user_space_tiles_clipped_to_the_shape() -> None:
    s = load('<pattern id="p" patternUnits="userSpaceOnUse" width="20" height="20">'
             '<rect width="10" height="10" fill="green"/></pattern>'
             '<rect x="5" y="0" width="40" height="20" fill="url(#p)"/>')
    # squares at x = 0, 20, 40 clipped to 5..45: [5, 10], [20, 30], [40, 45]
    assert boxes(s) == [[5, 0, 10, 10], [20, 0, 30, 10], [40, 0, 45, 10]]
    assert all(p.fill is not None and p.fill.tolist() == pytest.approx([0, 128 / 255, 0, 1]) for p in s.paths)


def test_object_bounding_box_units_transform_and_href() -> None:
    s = load('<pattern id="base" width="0.5" height="1" patternContentUnits="objectBoundingBox">'
             '<rect width="0.25" height="0.5" fill="green"/></pattern>'
             '<pattern id="p" href="#base" patternTransform="translate(5 0)"/>'
             '<rect x="100" y="100" width="40" height="20" fill="url(#p)" fill-opacity="0.5"/>')
    # tiles 20 × 20 at x = 105 + 20k, content 10 × 10; the first copy (x = 85) is clipped away
    assert boxes(s) == [[105, 100, 115, 110], [125, 100, 135, 110]]
    assert all(float(p.fill[3]) == pytest.approx(0.5) for p in s.paths)


def test_recursive_pattern_paints_nothing_where_it_recurs() -> None:
    s = load('<pattern id="p" patternUnits="userSpaceOnUse" width="50" height="50">'
             '<rect width="50" height="50" fill="url(#p)" stroke="green"/></pattern>'
             '<rect width="100" height="50" fill="url(#p)"/>')
    # per tile only the content's stroke (its outline clipped to the tile, as a filled path);
    # the content's own fill is the pattern being drawn: none
    assert boxes(s) == [[0, 0, 50, 50], [50, 0, 100, 50]]
    assert all(p.fill is not None and p.fill.tolist() == pytest.approx([0, 128 / 255, 0, 1]) for p in s.paths)


SUITE_TESTS = [
    "paint-servers/pattern/simple-case", "paint-servers/pattern/with-patternTransform",
    "paint-servers/pattern/viewBox-via-xlink-href", "paint-servers/pattern/overflow=visible",
    "paint-servers/pattern/nested-objectBoundingBox", "paint-servers/pattern/display=none-on-child",
    "structure/transform-origin/on-pattern-object-bounding-box",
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
