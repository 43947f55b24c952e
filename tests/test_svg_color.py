"""Colour parsing against known values and against Pillow's independent CSS colour parser."""

from __future__ import annotations

import pytest
from PIL import ImageColor

from svgshade.svg.color import parse_color, to_hex


@pytest.mark.parametrize(
    ("text", "rgba"),
    [
        ("red", (1.0, 0.0, 0.0, 1.0)),
        ("RED", (1.0, 0.0, 0.0, 1.0)),
        ("#f00", (1.0, 0.0, 0.0, 1.0)),
        ("#00ff00", (0.0, 1.0, 0.0, 1.0)),
        ("#0000ff80", (0.0, 0.0, 1.0, 128 / 255)),
        ("#0f08", (0.0, 1.0, 0.0, 136 / 255)),
        ("rgb(255, 128, 0)", (1.0, 128 / 255, 0.0, 1.0)),
        ("rgb(100%,50%,0%)", (1.0, 0.5, 0.0, 1.0)),
        ("rgba(0,0,255,0.25)", (0.0, 0.0, 1.0, 0.25)),
        ("rgb(0 0 255 / 50%)", (0.0, 0.0, 1.0, 0.5)),
        ("rgb(300, -5, 0)", (1.0, 0.0, 0.0, 1.0)),  # clamped like CSS
        ("hsl(120, 100%, 50%)", (0.0, 1.0, 0.0, 1.0)),
        ("hsl(0, 100%, 25%)", (0.5, 0.0, 0.0, 1.0)),
        ("hsl(240deg 100% 50%)", (0.0, 0.0, 1.0, 1.0)),
        ("hsla(60, 100%, 50%, 0.3)", (1.0, 1.0, 0.0, 0.3)),
        ("hsl(0, 0%, 100%)", (1.0, 1.0, 1.0, 1.0)),
        ("transparent", (0.0, 0.0, 0.0, 0.0)),
        ("rebeccapurple", (0x66 / 255, 0x33 / 255, 0x99 / 255, 1.0)),
        ("  navy ", (0.0, 0.0, 128 / 255, 1.0)),
    ],
)
def test_known_colors(text: str, rgba: tuple[float, ...]) -> None:
    got = parse_color(text)
    assert got is not None
    assert got == pytest.approx(rgba, abs=1e-9)


def test_current_color() -> None:
    assert parse_color("currentColor", (0.1, 0.2, 0.3, 1.0)) == (0.1, 0.2, 0.3, 1.0)
    assert parse_color("currentcolor") == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize(
    "text", ["", "#12", "#12345", "#ggg", "rgb(1,2)", "notacolor", "rgb(a,b,c)", "url(#x)"]
)
def test_invalid_colors(text: str) -> None:
    assert parse_color(text) is None


@pytest.mark.parametrize("name", sorted(ImageColor.colormap)[::7])
def test_named_colors_match_pillow(name: str) -> None:
    r, g, b = ImageColor.getrgb(name)[:3]
    assert parse_color(name) == pytest.approx((r / 255, g / 255, b / 255, 1.0))


@pytest.mark.parametrize("h", [0, 30, 75, 150, 200, 290, 359])
@pytest.mark.parametrize("s,l", [(100, 50), (40, 30), (80, 70)])
def test_hsl_matches_pillow(h: int, s: int, l: int) -> None:
    text = f"hsl({h}, {s}%, {l}%)"
    ref = ImageColor.getrgb(text)
    got = parse_color(text)
    assert got is not None
    # Pillow rounds to 8 bits.
    assert [c * 255 for c in got[:3]] == pytest.approx(list(ref[:3]), abs=0.51)


def test_to_hex() -> None:
    assert to_hex((1.0, 0.5, 0.0, 0.3)) == "#ff8000"


def test_named_colours_survive_pillows_cache(monkeypatch) -> None:
    """Pillow's getrgb() writes parsed tuples back into ImageColor.colormap; a table copied after
    that held tuples, and parse_color("red") raised TypeError (seen with the tests in one order)."""
    from svgshade.svg import color

    monkeypatch.setitem(ImageColor.colormap, "red", (255, 0, 0))
    monkeypatch.setitem(ImageColor.colormap, "teal", "#008080")
    table = color._named_table()
    assert table["red"] == "#ff0000" and table["teal"] == "#008080"
    monkeypatch.setattr(color, "_NAMED", table)
    assert color.parse_color("red") == (1.0, 0.0, 0.0, 1.0)


def test_icc_color_is_invalid_and_legacy_syntax_does_not_mix_units() -> None:
    # SVG 2 / CSS have no icc-color: Chromium (headless screenshot) and resvg draw such a fill
    # with the initial black, a gradient fallback too (fill/valid-FuncIRI-with-a-fallback-ICC-color)
    assert parse_color("green icc-color(acmecmyk, 0.11, 0.48, 0.83, 0.00)") is None
    assert parse_color("rgba(0, 50%, 0, 0.5)") is None  # CSS Color 4: all numbers or all percentages
    assert parse_color("rgba(0, 127, 0, 50%)") == pytest.approx((0, 127 / 255, 0, 0.5))
    assert parse_color("rgb(0 50% 0 / 0.5)") == pytest.approx((0, 0.5, 0, 0.5))  # modern syntax may mix


def test_named_table_equals_pillows() -> None:
    """svgshade writes the CSS colour names out (importing Pillow for them cost ~20 ms of a
    one-file ``svgshade render``); they must stay Pillow's table, name for name."""
    from svgshade.svg import color

    assert color._NAMED == color._named_table()
    assert len(color._NAMED) == 148 and color._NAMED["rebeccapurple"] == "#663399"
