"""The style cascade: presentation attributes, ``<style>`` sheets, ``style=``, inheritance.

Order of precedence (lowest first), as in SVG 1.1/CSS 2: presentation attributes, style sheet
rules by specificity then source order, the ``style`` attribute, then ``!important`` rules.
Supported selectors: ``*``, type, ``.class``, ``#id``, compounds of them (``path.a.b``), comma
lists and the descendant (space) and child (``>``) combinators. Other selectors are skipped with
a warning, because a rule that silently failed to match would mis-draw.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass

# Properties svgshade reads. Inherited ones propagate to children when not set.
INHERITED = {
    "fill", "fill-opacity", "fill-rule", "stroke", "stroke-width", "stroke-opacity",
    "stroke-linecap", "stroke-linejoin", "stroke-miterlimit", "stroke-dasharray",
    "stroke-dashoffset", "visibility", "color", "paint-order", "marker-start", "marker-mid",
    "marker-end", "clip-rule", "font-size", "image-rendering", "shape-rendering",
}
NOT_INHERITED = {
    "opacity", "display", "clip-path", "mask", "filter", "stop-color", "stop-opacity",
    "overflow", "mix-blend-mode", "isolation", "mask-type",
}
# Read from the cascade but not computed for every element (the loader reads them from the
# specified values where they apply): the CSS ``transform`` property, ``transform-origin`` and
# the root's ``background-color``.
SPECIFIED_ONLY = {"transform", "transform-origin", "background-color"}
PROPERTIES = INHERITED | NOT_INHERITED | SPECIFIED_ONLY | {"marker"}
_OWN_TRANSFORM_ATTR = ("linearGradient", "radialGradient", "pattern")  # gradientTransform instead

INITIAL: dict[str, str] = {
    "fill": "black", "fill-opacity": "1", "fill-rule": "nonzero", "stroke": "none",
    "stroke-width": "1", "stroke-opacity": "1", "stroke-linecap": "butt",
    "stroke-linejoin": "miter", "stroke-miterlimit": "4", "stroke-dasharray": "none",
    "stroke-dashoffset": "0", "visibility": "visible", "color": "black", "paint-order": "normal",
    "marker-start": "none", "marker-mid": "none", "marker-end": "none", "clip-rule": "nonzero",
    "font-size": "16", "image-rendering": "auto", "shape-rendering": "auto",
    "opacity": "1", "display": "inline", "clip-path": "none", "mask": "none", "filter": "none",
    "stop-color": "black", "stop-opacity": "1", "overflow": "visible", "mix-blend-mode": "normal",
    "isolation": "auto", "mask-type": "luminance",
}

_UNITS = {"": 1.0, "px": 1.0, "pt": 96.0 / 72.0, "pc": 16.0, "mm": 96.0 / 25.4, "cm": 96.0 / 2.54,
          "in": 96.0, "q": 96.0 / 101.6}
# Font-relative units as multiples of the element's (or, ``r…``, the root's) font size. Without
# font metrics: ex = ch = 0.5 em, cap = 0.7 em, ic = 1 em, lh = line-height "normal" = 1.2 em.
_FONT_UNITS = {"em": 1.0, "ex": 0.5, "ch": 0.5, "cap": 0.7, "ic": 1.0, "lh": 1.2}
_VIEWPORT_UNITS = ("vw", "vh", "vi", "vb", "vmin", "vmax")
_ALL_UNITS = sorted([*_UNITS, *_FONT_UNITS, *("r" + u for u in _FONT_UNITS), *_VIEWPORT_UNITS, "%"],
                    key=len, reverse=True)
_LEN_RE = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*("
                     + "|".join(re.escape(u) for u in _ALL_UNITS if u) + r")?\s*$", re.IGNORECASE)
FONT_SIZE_KEYWORDS = {"xx-small": 9.0, "x-small": 10.0, "small": 13.0, "medium": 16.0, "large": 18.0,
                      "x-large": 24.0, "xx-large": 32.0, "xxx-large": 48.0}


@dataclass(frozen=True)
class LengthContext:
    """What relative CSS units refer to: font sizes (em, rem, ...) and the root viewport (vw, ...).

    ``viewport`` is the root ``<svg>``'s size in CSS px (its width/height, else its viewBox size),
    the viewport a standalone SVG document's vw/vh refer to; inline direction is horizontal
    (vi = vw, vb = vh).
    """

    font_size: float = 16.0
    root_font_size: float = 16.0
    viewport: tuple[float, float] = (100.0, 100.0)


def parse_length(value: str | None, ref: float = 100.0, font_size: float = 16.0,
                 ctx: LengthContext | None = None) -> float | None:
    """A length in user units; percentages are of ``ref``. None when ``value`` is not a length."""
    if value is None:
        return None
    m = _LEN_RE.match(value)
    if not m:
        return None
    if ctx is None:
        ctx = LengthContext(font_size=font_size, root_font_size=font_size)
    v = float(m.group(1))
    unit = (m.group(2) or "").lower()
    vw, vh = ctx.viewport
    if unit == "%":
        out = v * ref / 100.0
    elif unit in _FONT_UNITS:
        out = v * ctx.font_size * _FONT_UNITS[unit]
    elif unit[:1] == "r" and unit[1:] in _FONT_UNITS:
        out = v * ctx.root_font_size * _FONT_UNITS[unit[1:]]
    elif unit in _VIEWPORT_UNITS:
        size = {"vw": vw, "vi": vw, "vh": vh, "vb": vh, "vmin": min(vw, vh), "vmax": max(vw, vh)}[unit]
        out = v * size / 100.0
    else:
        out = v * _UNITS[unit]
    return out if math.isfinite(out) else None


def resolve_font_size(value: str, parent: float, ctx: LengthContext | None = None) -> float:
    """A computed ``font-size`` in px: keywords, lengths, % and em of the parent's size."""
    v = value.strip().lower()
    if v in FONT_SIZE_KEYWORDS:
        return FONT_SIZE_KEYWORDS[v]
    if v == "larger":
        return parent * 1.2
    if v == "smaller":
        return parent / 1.2
    base = ctx or LengthContext()
    out = parse_length(v, parent, ctx=LengthContext(parent, base.root_font_size, base.viewport))
    return parent if out is None or out < 0 else out


def parse_number(value: str | None, percent_ok: bool = False) -> float | None:
    """A plain number (``0.5``), or with ``percent_ok`` a percentage (``50%`` → 0.5)."""
    if value is None:
        return None
    s = value.strip()
    try:
        if percent_ok and s.endswith("%"):
            out = float(s[:-1]) / 100.0
        else:
            out = float(s)
    except ValueError:
        return None
    return out if math.isfinite(out) else None


def _strip_comments(text: str) -> str:
    return re.sub(r"/\*.*?\*/", " ", text, flags=re.S)


def parse_declarations(text: str) -> list[tuple[str, str, bool]]:
    """``a: b; c: d !important`` → [(prop, value, important)]; unknown properties are kept too."""
    out: list[tuple[str, str, bool]] = []
    for part in _strip_comments(text).split(";"):
        if ":" not in part:
            continue
        name, _, value = part.partition(":")
        name = name.strip().lower()
        value = value.strip()
        important = False
        if value.lower().endswith("!important"):
            value = value[: -len("!important")].strip()
            important = True
        if name and value:
            out.append((name, value, important))
    return out


@dataclass
class _Compound:
    tag: str | None  # None = any
    ids: tuple[str, ...]
    classes: tuple[str, ...]

    def matches(self, tag: str, attrs: dict[str, str]) -> bool:
        if self.tag is not None and self.tag != tag:
            return False
        if self.ids and attrs.get("id") not in self.ids:
            return False
        if self.classes:
            have = set(attrs.get("class", "").split())
            if not all(c in have for c in self.classes):
                return False
        return True


_COMPOUND_RE = re.compile(r"^(\*|[A-Za-z][\w-]*)?((?:[.#][A-Za-z_-][\w-]*)*)$")


def _parse_compound(tok: str) -> _Compound | None:
    m = _COMPOUND_RE.match(tok)
    if not m or not tok:
        return None
    tag = m.group(1)
    parts = re.findall(r"([.#])([\w-]+)", m.group(2))
    return _Compound(
        None if tag in (None, "*") else tag,
        tuple(n for k, n in parts if k == "#"),
        tuple(n for k, n in parts if k == "."),
    )


@dataclass
class _Rule:
    chain: list[tuple[str, _Compound]]  # (combinator to the previous, compound), rightmost last
    specificity: tuple[int, int, int]
    order: int
    decls: list[tuple[str, str, bool]]


class StyleSheet:
    """The rules of every ``<style>`` element of a document, in source order."""

    def __init__(self, warn: Callable[[str, str], None]) -> None:
        self.rules: list[_Rule] = []
        self._warn = warn

    def add(self, css: str) -> None:
        css = _strip_comments(css)
        # Drop @-rules (@media, @font-face, @import: never fetched) with their blocks.
        css = re.sub(r"@[\w-]+[^{;]*(\{[^{}]*(\{[^{}]*\}[^{}]*)*\}|;)", " ", css)
        for m in re.finditer(r"([^{}]+)\{([^{}]*)\}", css):
            decls = parse_declarations(m.group(2))
            for sel in m.group(1).split(","):
                rule = self._parse_selector(sel.strip(), decls)
                if rule is None:
                    self._warn("css-selector", f"unsupported CSS selector {sel.strip()[:40]!r} ignored")
                else:
                    self.rules.append(rule)

    def _parse_selector(self, sel: str, decls: list[tuple[str, str, bool]]) -> _Rule | None:
        if not sel:
            return None
        toks = re.sub(r"\s*>\s*", " > ", sel).split()
        chain: list[tuple[str, _Compound]] = []
        comb = " "
        for tok in toks:
            if tok == ">":
                comb = ">"
                continue
            c = _parse_compound(tok)
            if c is None:
                return None
            chain.append((comb, c))
            comb = " "
        if not chain:
            return None
        spec = (
            sum(len(c.ids) for _, c in chain),
            sum(len(c.classes) for _, c in chain),
            sum(c.tag is not None for _, c in chain),
        )
        return _Rule(chain, spec, len(self.rules), decls)

    @staticmethod
    def _chain_matches(chain: list[tuple[str, _Compound]], path: list[tuple[str, dict[str, str]]]) -> bool:
        """``path`` is root..element as (tag, attrs)."""
        if not chain[-1][1].matches(*path[-1]):
            return False
        ci, pi = len(chain) - 2, len(path) - 2
        comb = chain[-1][0]
        while ci >= 0:
            if pi < 0:
                return False
            if comb == ">":
                if not chain[ci][1].matches(*path[pi]):
                    return False
            else:
                while pi >= 0 and not chain[ci][1].matches(*path[pi]):
                    pi -= 1
                if pi < 0:
                    return False
            comb = chain[ci][0]
            ci -= 1
            pi -= 1
        return True

    def matching(self, path: list[tuple[str, dict[str, str]]]) -> list[_Rule]:
        rules = [r for r in self.rules if self._chain_matches(r.chain, path)]
        rules.sort(key=lambda r: (r.specificity, r.order))
        return rules


def specified(tag: str, attrs: dict[str, str], rules: list[_Rule]) -> dict[str, str]:
    """The declared value of every property for one element, after the cascade."""
    out: dict[str, str] = {}
    important: dict[str, str] = {}
    for k, v in attrs.items():
        if k in PROPERTIES and k != "marker" and not (k == "transform" and tag in _OWN_TRANSFORM_ATTR):
            out[k] = v.strip()
    for r in rules:
        for name, value, imp in r.decls:
            (important if imp else out)[name] = value
    if "style" in attrs:
        for name, value, imp in parse_declarations(attrs["style"]):
            (important if imp else out)[name] = value
    out.update(important)
    if "marker" in out:  # the CSS shorthand (not a presentation attribute: ignored there)
        for k in ("marker-start", "marker-mid", "marker-end"):
            out.setdefault(k, out["marker"])
    return out


def compute(spec: dict[str, str], parent: dict[str, str] | None) -> dict[str, str]:
    """Computed values: inherited properties from ``parent`` unless set, ``inherit`` resolved."""
    out: dict[str, str] = {k: spec[k] for k in SPECIFIED_ONLY if k in spec}
    for name in INHERITED | NOT_INHERITED:
        v = spec.get(name)
        if v is None or v == "inherit":
            if parent is not None and (name in INHERITED or v == "inherit"):
                out[name] = parent[name]
            else:
                out[name] = INITIAL[name]
        else:
            out[name] = v
    return out
