"""Transform lists against hand-computed maps and svgpathtools' independent parser."""

from __future__ import annotations

import math

import numpy as np
import pytest
from svgpathtools.parser import parse_transform as spt_parse_transform

from svgshade.errors import SvgParseError
from svgshade.svg import transform as tf


def _map(text: str, x: float, y: float) -> tuple[float, float]:
    out = tf.apply(tf.parse_transform(text), np.array([[x, y]], dtype=np.float64))[0]
    return float(out[0]), float(out[1])


@pytest.mark.parametrize(
    ("text", "src", "dst"),
    [
        ("translate(10,20)", (1, 2), (11, 22)),
        ("translate(5)", (1, 2), (6, 2)),
        ("scale(2)", (1, 2), (2, 4)),
        ("scale(2,-1)", (1, 2), (2, -2)),
        ("rotate(90)", (1, 0), (0, 1)),
        ("rotate(90 10 10)", (20, 10), (10, 20)),
        ("rotate(-90,10,10)", (20, 10), (10, 0)),
        ("skewX(45)", (0, 1), (1, 1)),
        ("skewY(45)", (1, 0), (1, 1)),
        ("matrix(1 2 3 4 5 6)", (1, 1), (9, 12)),
        ("translate(10) scale(2)", (1, 1), (12, 2)),  # applied right to left
        ("scale(2),translate(10)", (1, 1), (22, 2)),
        ("", (3, 4), (3, 4)),
        ("  matrix(1,0,0,1,-1e1,.5)", (0, 0), (-10, 0.5)),
    ],
)
def test_known_maps(text: str, src: tuple[float, float], dst: tuple[float, float]) -> None:
    assert _map(text, *src) == pytest.approx(dst, abs=1e-12)


@pytest.mark.parametrize(
    "text",
    [
        "translate(3.5,-2) rotate(33) scale(1.5,0.7)",
        "matrix(0.98,0.1,-0.2,1.1,-12.8,-27.5) skewX(12)",
        "rotate(17 5 -3) translate(1 1) skewY(-20)",
    ],
)
def test_matches_svgpathtools(text: str) -> None:
    assert np.allclose(tf.parse_transform(text), spt_parse_transform(text), atol=1e-12)


@pytest.mark.parametrize("text", ["rotate(", "foo(1)", "scale(1,2,3)", "translate(nan)", "matrix(1 2 3)",
                                  "translate(1) garbage", "rotate(1e999)"])
def test_bad_transforms(text: str) -> None:
    with pytest.raises(SvgParseError):
        tf.parse_transform(text)


def test_scale_factor_and_similarity() -> None:
    m = tf.parse_transform("rotate(30) scale(3)")
    assert tf.scale_factor(m) == pytest.approx(3.0)
    assert tf.is_similarity(m)
    n = tf.parse_transform("scale(2,8)")
    assert tf.scale_factor(n) == pytest.approx(4.0)
    assert not tf.is_similarity(n)
    assert tf.to_abcdef(tf.from_abcdef(1, 2, 3, 4, 5, 6)) == (1, 2, 3, 4, 5, 6)
    assert math.isclose(tf.rotate(90)[1, 0], 1.0)
