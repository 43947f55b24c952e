"""SVG transform lists as 3×3 affine matrices (float64, column vectors: p' = M @ [x, y, 1])."""

from __future__ import annotations

import math
import re
from collections.abc import Callable

import numpy as np

from ..errors import SvgParseError

Affine = np.ndarray  # [3, 3] float64


class TransformSyntaxError(SvgParseError):
    """A transform list that is not valid syntax (SVG 2: the attribute is then ignored)."""

_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_ITEM_RE = re.compile(r"\s*(matrix|translate|scale|rotate|skewX|skewY)\s*\(([^()]*)\)\s*,?", re.ASCII)
_NUM_RE = re.compile(_NUM)
_ARGS = {"matrix": (6,), "translate": (1, 2), "scale": (1, 2), "rotate": (1, 3), "skewX": (1,), "skewY": (1,)}


def identity() -> Affine:
    return np.eye(3)


def from_abcdef(a: float, b: float, c: float, d: float, e: float, f: float) -> Affine:
    """The SVG matrix(a b c d e f)."""
    return np.array([[a, c, e], [b, d, f], [0.0, 0.0, 1.0]])


def to_abcdef(m: Affine) -> tuple[float, float, float, float, float, float]:
    return (float(m[0, 0]), float(m[1, 0]), float(m[0, 1]), float(m[1, 1]), float(m[0, 2]), float(m[1, 2]))


def translate(tx: float, ty: float = 0.0) -> Affine:
    return from_abcdef(1.0, 0.0, 0.0, 1.0, tx, ty)


def scale(sx: float, sy: float | None = None) -> Affine:
    return from_abcdef(sx, 0.0, 0.0, sx if sy is None else sy, 0.0, 0.0)


def rotate(deg: float, cx: float = 0.0, cy: float = 0.0) -> Affine:
    r = math.radians(deg)
    c, s = math.cos(r), math.sin(r)
    rot = from_abcdef(c, s, -s, c, 0.0, 0.0)
    return translate(cx, cy) @ rot @ translate(-cx, -cy)


def parse_transform(text: str | None) -> Affine:
    """Parse a transform list; raises SvgParseError on anything that is not valid syntax."""
    m = identity()
    if text is None:
        return m
    s = text.strip()
    if not s or s == "none":
        return m
    pos = 0
    while pos < len(s):
        mt = _ITEM_RE.match(s, pos)
        if mt is None:
            raise TransformSyntaxError(f"bad transform {text.strip()[:60]!r}")
        name, body = mt.group(1), mt.group(2)
        rest = _NUM_RE.sub(" ", body).replace(",", " ").strip()
        vals = [float(v) for v in _NUM_RE.findall(body)]
        if rest or len(vals) not in _ARGS[name] or not all(math.isfinite(v) for v in vals):
            raise TransformSyntaxError(f"bad transform {text.strip()[:60]!r}")
        if name == "matrix":
            t = from_abcdef(*vals)
        elif name == "translate":
            t = translate(*vals)
        elif name == "scale":
            t = scale(*vals)
        elif name == "rotate":
            t = rotate(*vals)
        elif name == "skewX":
            t = from_abcdef(1.0, 0.0, math.tan(math.radians(vals[0])), 1.0, 0.0, 0.0)
        else:
            t = from_abcdef(1.0, math.tan(math.radians(vals[0])), 0.0, 1.0, 0.0, 0.0)
        with np.errstate(over="ignore", invalid="ignore"):
            m = m @ t
        pos = mt.end()
    if not np.isfinite(m).all():
        raise SvgParseError(f"transform {text.strip()[:60]!r} overflows")
    return m


_CSS_UNIT_RE = re.compile(r"(" + _NUM + r")(px|deg|grad|rad|turn)?(?![\w.])", re.ASCII)
_ANGLE = {"deg": 1.0, "grad": 0.9, "rad": 180.0 / math.pi, "turn": 360.0}


def parse_css_transform(text: str) -> Affine:
    """The CSS ``transform`` property (2D): SVG's list syntax plus ``px`` and angle units
    (``translate(10px, 5px) rotate(0.25turn)``); raises SvgParseError on anything else."""

    def plain(m: re.Match[str]) -> str:
        unit = m.group(2)
        if unit in _ANGLE:
            return repr(float(m.group(1)) * _ANGLE[unit])
        return m.group(1)

    s = text.strip()
    s = re.sub(r"\b(translate|scale|skew)([XY])\s*\(([^()]*)\)",
               lambda m: _axis_item(m.group(1), m.group(2), m.group(3)), s)
    return parse_transform(_CSS_UNIT_RE.sub(plain, s))


def _axis_item(name: str, axis: str, body: str) -> str:
    if name == "skew":
        return f"skew{axis}({body})"
    neutral = "1" if name == "scale" else "0"
    return f"{name}({body}, {neutral})" if axis == "X" else f"{name}({neutral}, {body})"


_ORIGIN_X = {"left": "0%", "center": "50%", "right": "100%"}
_ORIGIN_Y = {"top": "0%", "center": "50%", "bottom": "100%"}


def parse_origin(text: str, box: tuple[float, float], length: Callable[[str, float], float | None]
                 ) -> tuple[float, float] | None:
    """``transform-origin`` as a point, keywords and percentages of ``box`` (the reference box
    of SVG's default ``transform-box: view-box``); None when it is not valid CSS."""
    toks = text.replace(",", " ").split()
    if not 1 <= len(toks) <= 3:
        return None
    toks = toks[:2]  # a third value is the z offset
    if len(toks) == 1:
        t = toks[0]
        toks = ["center", t] if t in ("top", "bottom") else [t, "center"]
    a, b = toks
    # Keywords may come in either order ("top left"); a y keyword first means swapped.
    if a in ("top", "bottom") or b in ("left", "right"):
        a, b = b, a
    xs, ys = _ORIGIN_X.get(a, a), _ORIGIN_Y.get(b, b)
    if xs in ("top", "bottom") or ys in ("left", "right"):
        return None
    x, y = length(xs, box[0]), length(ys, box[1])
    if x is None or y is None:
        return None
    return (x, y)


def apply(m: Affine, pts: np.ndarray) -> np.ndarray:
    """Map [K, 2] points through the affine."""
    if pts.size == 0:
        return pts.reshape(0, 2)
    return pts @ m[:2, :2].T + m[:2, 2]


def scale_factor(m: Affine) -> float:
    """sqrt(|det|): the factor a stroke width scales by (exact for similarity transforms)."""
    return math.sqrt(abs(float(np.linalg.det(m[:2, :2]))))


def is_similarity(m: Affine, tol: float = 1e-6) -> bool:
    """True when the linear part is a rotation/reflection times a uniform scale."""
    a = m[:2, :2]
    g = a.T @ a
    s = max(abs(g[0, 0]), abs(g[1, 1]), 1e-300)
    return abs(g[0, 0] - g[1, 1]) <= tol * s and abs(g[0, 1]) <= tol * s
