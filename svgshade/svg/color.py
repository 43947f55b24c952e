"""CSS colours as SVG uses them: names, #hex, rgb()/rgba(), hsl()/hsla(), transparent.

Colours come out as straight RGBA floats in [0, 1]. ``None`` means "not a colour" so that the
style cascade can ignore an invalid declaration, as CSS does.
"""

from __future__ import annotations

import re

RGBA = tuple[float, float, float, float]

def _named_table() -> dict[str, str]:
    """Pillow's CSS Color Module Level 4 named-colour table (the 147 SVG names + rebeccapurple) as
    #hex strings. ``ImageColor.getrgb`` caches the tuples it parses into that same dict, so names
    anything in the process looked up before this table is built hold tuples there."""
    from PIL import ImageColor

    return {k: v if isinstance(v, str) else "#" + "".join(f"{int(c):02x}" for c in v[:3])
            for k, v in ImageColor.colormap.items()}


# Filled on the first colour name: importing Pillow costs ~20 ms of a 0.5 s ``svgshade render``,
# and most files (Twemoji) write #hex only.
_NAMED: dict[str, str] | None = None


def _named() -> dict[str, str]:
    global _NAMED
    if _NAMED is None:
        _NAMED = _named_table()
    return _NAMED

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
    named = _named()
    if low in named:
        return _hex(named[low])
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
