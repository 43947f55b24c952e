"""Style primitives: lengths and units, declarations, selectors and the cascade order."""

from __future__ import annotations

import warnings

import pytest

import svgshade
from svgshade.svg import SvgUnsupportedWarning
from svgshade.svg.style import StyleSheet, compute, parse_declarations, parse_length, parse_number, specified


@pytest.mark.parametrize(
    ("text", "value"),
    [("12", 12.0), ("12px", 12.0), ("1in", 96.0), ("72pt", 96.0), ("25.4mm", 96.0), ("2.54cm", 96.0),
     ("1pc", 16.0), ("2em", 32.0), ("2ex", 16.0), ("50%", 50.0), ("-1.5e1", -15.0), (" 3 ", 3.0)],
)
def test_lengths(text: str, value: float) -> None:
    assert parse_length(text, ref=100.0) == pytest.approx(value)


@pytest.mark.parametrize("text", ["", "abc", "1 2", "1furlong", "nan", "1e999"])
def test_bad_lengths(text: str) -> None:
    assert parse_length(text) is None


def test_numbers() -> None:
    assert parse_number("0.25") == 0.25 and parse_number("25%", percent_ok=True) == 0.25
    assert parse_number("25%") is None and parse_number("inf") is None


def test_declarations() -> None:
    got = parse_declarations(" fill : red ; /* c; */ stroke:#000 !important;;opacity:.5 ; junk")
    assert got == [("fill", "red", False), ("stroke", "#000", True), ("opacity", ".5", False)]


def test_cascade_order_and_inheritance() -> None:
    warned: list[str] = []
    sheet = StyleSheet(lambda kind, msg: warned.append(kind))
    sheet.add("@media print { path { fill: red } } path { fill: blue; stroke: green } "
              ".x { fill: yellow } path:hover { fill: pink }")
    assert warned == ["css-selector"]  # :hover is not supported and says so
    path = [("svg", {}), ("path", {"class": "x", "fill": "black", "style": "stroke: white"})]
    spec = specified("path", path[-1][1], sheet.matching(path))
    assert spec["fill"] == "yellow" and spec["stroke"] == "white"  # @media rule dropped
    parent = compute({"fill": "red", "opacity": "0.5", "stroke-width": "3"}, None)
    child = compute({"stroke-width": "inherit", "opacity": "inherit", "fill-rule": "evenodd"}, parent)
    assert child["fill"] == "red" and child["stroke-width"] == "3" and child["opacity"] == "0.5"
    assert compute({}, parent)["opacity"] == "1"  # opacity does not inherit


def test_unsupported_selector_warns_once() -> None:
    text = ('<svg xmlns="http://www.w3.org/2000/svg"><style>rect[x] { fill: red } a:b { fill: red }</style>'
            '<rect width="1" height="1"/></svg>')
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        s = svgshade.load_svg(text)
    assert len([w for w in rec if issubclass(w.category, SvgUnsupportedWarning)]) == 1
    assert s.paths[0].fill is not None and s.paths[0].fill.tolist() == [0, 0, 0, 1]
