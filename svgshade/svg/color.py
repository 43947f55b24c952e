"""CSS colours as SVG uses them: names, #hex, rgb()/rgba(), hsl()/hsla(), transparent.

Colours come out as straight RGBA floats in [0, 1]. ``None`` means "not a colour" so that the
style cascade can ignore an invalid declaration, as CSS does.
"""

from __future__ import annotations

import re

RGBA = tuple[float, float, float, float]


def _named_table() -> dict[str, str]:
    """Pillow's CSS Color Module Level 4 named-colour table as #hex strings (the test that
    :data:`_NAMED` equals it reads it). ``ImageColor.getrgb`` caches the tuples it parses into
    that same dict, so names looked up before hold tuples there."""
    from PIL import ImageColor

    return {k: v if isinstance(v, str) else "#" + "".join(f"{int(c):02x}" for c in v[:3])
            for k, v in ImageColor.colormap.items()}


# The 147 SVG colour names + rebeccapurple (CSS Color 4), as Pillow's ImageColor has them
# (``tests/test_svg_color.py`` checks they are equal). Written out because importing Pillow for
# it cost ~20 ms (more under load) of a 0.5 s ``svgshade render`` of one file: every file needs
# it, fill's initial value is ``black``.
_NAMED: dict[str, str] = {
    "aliceblue": "#f0f8ff", "antiquewhite": "#faebd7", "aqua": "#00ffff", "aquamarine": "#7fffd4",
    "azure": "#f0ffff", "beige": "#f5f5dc", "bisque": "#ffe4c4", "black": "#000000",
    "blanchedalmond": "#ffebcd", "blue": "#0000ff", "blueviolet": "#8a2be2", "brown": "#a52a2a",
    "burlywood": "#deb887", "cadetblue": "#5f9ea0", "chartreuse": "#7fff00", "chocolate": "#d2691e",
    "coral": "#ff7f50", "cornflowerblue": "#6495ed", "cornsilk": "#fff8dc", "crimson": "#dc143c",
    "cyan": "#00ffff", "darkblue": "#00008b", "darkcyan": "#008b8b", "darkgoldenrod": "#b8860b",
    "darkgray": "#a9a9a9", "darkgreen": "#006400", "darkgrey": "#a9a9a9", "darkkhaki": "#bdb76b",
    "darkmagenta": "#8b008b", "darkolivegreen": "#556b2f", "darkorange": "#ff8c00", "darkorchid": "#9932cc",
    "darkred": "#8b0000", "darksalmon": "#e9967a", "darkseagreen": "#8fbc8f", "darkslateblue": "#483d8b",
    "darkslategray": "#2f4f4f", "darkslategrey": "#2f4f4f", "darkturquoise": "#00ced1",
    "darkviolet": "#9400d3", "deeppink": "#ff1493", "deepskyblue": "#00bfff", "dimgray": "#696969",
    "dimgrey": "#696969", "dodgerblue": "#1e90ff", "firebrick": "#b22222", "floralwhite": "#fffaf0",
    "forestgreen": "#228b22", "fuchsia": "#ff00ff", "gainsboro": "#dcdcdc", "ghostwhite": "#f8f8ff",
    "gold": "#ffd700", "goldenrod": "#daa520", "gray": "#808080", "green": "#008000",
    "greenyellow": "#adff2f", "grey": "#808080", "honeydew": "#f0fff0", "hotpink": "#ff69b4",
    "indianred": "#cd5c5c", "indigo": "#4b0082", "ivory": "#fffff0", "khaki": "#f0e68c",
    "lavender": "#e6e6fa", "lavenderblush": "#fff0f5", "lawngreen": "#7cfc00", "lemonchiffon": "#fffacd",
    "lightblue": "#add8e6", "lightcoral": "#f08080", "lightcyan": "#e0ffff",
    "lightgoldenrodyellow": "#fafad2", "lightgray": "#d3d3d3", "lightgreen": "#90ee90",
    "lightgrey": "#d3d3d3", "lightpink": "#ffb6c1", "lightsalmon": "#ffa07a", "lightseagreen": "#20b2aa",
    "lightskyblue": "#87cefa", "lightslategray": "#778899", "lightslategrey": "#778899",
    "lightsteelblue": "#b0c4de", "lightyellow": "#ffffe0", "lime": "#00ff00", "limegreen": "#32cd32",
    "linen": "#faf0e6", "magenta": "#ff00ff", "maroon": "#800000", "mediumaquamarine": "#66cdaa",
    "mediumblue": "#0000cd", "mediumorchid": "#ba55d3", "mediumpurple": "#9370db",
    "mediumseagreen": "#3cb371", "mediumslateblue": "#7b68ee", "mediumspringgreen": "#00fa9a",
    "mediumturquoise": "#48d1cc", "mediumvioletred": "#c71585", "midnightblue": "#191970",
    "mintcream": "#f5fffa", "mistyrose": "#ffe4e1", "moccasin": "#ffe4b5", "navajowhite": "#ffdead",
    "navy": "#000080", "oldlace": "#fdf5e6", "olive": "#808000", "olivedrab": "#6b8e23",
    "orange": "#ffa500", "orangered": "#ff4500", "orchid": "#da70d6", "palegoldenrod": "#eee8aa",
    "palegreen": "#98fb98", "paleturquoise": "#afeeee", "palevioletred": "#db7093", "papayawhip": "#ffefd5",
    "peachpuff": "#ffdab9", "peru": "#cd853f", "pink": "#ffc0cb", "plum": "#dda0dd",
    "powderblue": "#b0e0e6", "purple": "#800080", "rebeccapurple": "#663399", "red": "#ff0000",
    "rosybrown": "#bc8f8f", "royalblue": "#4169e1", "saddlebrown": "#8b4513", "salmon": "#fa8072",
    "sandybrown": "#f4a460", "seagreen": "#2e8b57", "seashell": "#fff5ee", "sienna": "#a0522d",
    "silver": "#c0c0c0", "skyblue": "#87ceeb", "slateblue": "#6a5acd", "slategray": "#708090",
    "slategrey": "#708090", "snow": "#fffafa", "springgreen": "#00ff7f", "steelblue": "#4682b4",
    "tan": "#d2b48c", "teal": "#008080", "thistle": "#d8bfd8", "tomato": "#ff6347", "turquoise": "#40e0d0",
    "violet": "#ee82ee", "wheat": "#f5deb3", "white": "#ffffff", "whitesmoke": "#f5f5f5",
    "yellow": "#ffff00", "yellowgreen": "#9acd32",
}

_FUNC_RE = re.compile(r"^(rgba?|hsla?)\(\s*(.*?)\s*\)$", re.IGNORECASE)


def _clamp01(v: float) -> float:
    return 0.0 if v < 0.0 else 1.0 if v > 1.0 else v


def _channel(tok: str) -> float:
    """An rgb() channel: a number 0..255 or a percentage."""
    if tok.endswith("%"):
        return _clamp01(float(tok[:-1]) / 100.0)
    return _clamp01(float(tok) / 255.0)


def _alpha(tok: str) -> float:
    if tok.endswith("%"):
        return _clamp01(float(tok[:-1]) / 100.0)
    return _clamp01(float(tok))


def _hue(tok: str) -> float:
    t = tok.lower()
    for unit, scale in (("deg", 1.0), ("grad", 0.9), ("rad", 57.29577951308232), ("turn", 360.0)):
        if t.endswith(unit):
            return float(t[: -len(unit)]) * scale
    return float(t)


def _hsl_to_rgb(h: float, s: float, lum: float) -> tuple[float, float, float]:
    """CSS Color 4 hsl(): h in degrees, s and l in [0, 1]."""
    h = (h % 360.0) / 360.0

    def f(n: float) -> float:
        k = (n + h * 12.0) % 12.0
        a = s * min(lum, 1.0 - lum)
        return lum - a * max(-1.0, min(k - 3.0, 9.0 - k, 1.0))

    return f(0.0), f(8.0), f(4.0)


def _hex(s: str) -> RGBA | None:
    h = s[1:]
    if not re.fullmatch(r"[0-9a-fA-F]+", h) or len(h) not in (3, 4, 6, 8):
        return None
    if len(h) in (3, 4):
        h = "".join(c * 2 for c in h)
    vals = [int(h[i : i + 2], 16) / 255.0 for i in range(0, len(h), 2)]
    if len(vals) == 3:
        vals.append(1.0)
    return (vals[0], vals[1], vals[2], vals[3])


def parse_color(value: str, current_color: RGBA | None = None) -> RGBA | None:
    """Parse a CSS colour; ``currentColor`` resolves to ``current_color`` (black if unknown).

    Returns None when ``value`` is not a valid colour (the caller then ignores the declaration).
    """
    s = value.strip()
    # SVG 1.1's ``<color> icc-color(...)`` is gone from SVG 2 and CSS: Chromium and resvg read
    # the whole value as invalid (checked with headless Chromium: such a fill draws black, the
    # initial value, also as a gradient's fallback: resvg's fill/valid-FuncIRI-with-a-fallback-ICC-color).
    if not s:
        return None
    low = s.lower()
    if low == "currentcolor":
        return current_color if current_color is not None else (0.0, 0.0, 0.0, 1.0)
    if low == "transparent":
        return (0.0, 0.0, 0.0, 0.0)
    if s.startswith("#"):
        return _hex(s)
    if low in _NAMED:
        return _hex(_NAMED[low])
    m = _FUNC_RE.match(s)
    if not m:
        return None
    kind = m.group(1).lower()
    body = m.group(2)
    # Both the legacy comma syntax and the CSS4 space syntax ("r g b / a").
    if "/" in body:
        main, _, a_tok = body.partition("/")
        toks = main.replace(",", " ").split() + [a_tok.strip()]
    else:
        toks = body.replace(",", " ").split()
    if len(toks) not in (3, 4):
        return None
    try:
        alpha = _alpha(toks[3]) if len(toks) == 4 else 1.0
        if kind.startswith("rgb"):
            if "," in body and len({t.endswith("%") for t in toks[:3]}) > 1:
                return None  # the legacy comma syntax takes all numbers or all percentages
            r, g, b = (_channel(t) for t in toks[:3])
        else:
            hue = _hue(toks[0])
            sat = _clamp01(float(toks[1].rstrip("%")) / 100.0)
            lum = _clamp01(float(toks[2].rstrip("%")) / 100.0)
            r, g, b = _hsl_to_rgb(hue, sat, lum)
    except ValueError:
        return None
    return (r, g, b, alpha)


def to_hex(rgba: tuple[float, ...]) -> str:
    """#rrggbb of the RGB part (alpha is written separately as an opacity)."""
    return "#" + "".join(f"{int(round(_clamp01(float(c)) * 255.0)):02x}" for c in rgba[:3])
