"""Linear and radial gradients resolved to :class:`svgshade.scene.Gradient` in root user space.

Handles ``href`` inheritance between gradients (attributes and stops), ``gradientUnits``
(objectBoundingBox by default), ``gradientTransform``, ``spreadMethod`` and stop offsets,
colours and opacities. Degenerate gradients resolve as SVG says: no stops → no paint, one stop
or a zero-length vector/radius → a solid colour.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import SvgParseError
from ..scene import Gradient, GradientStop
from . import transform as tf
from .color import RGBA
from .style import parse_length, parse_number

GRADIENT_TAGS = ("linearGradient", "radialGradient")
_LINEAR = ("x1", "y1", "x2", "y2")
_RADIAL = ("cx", "cy", "r", "fx", "fy", "fr")
_COMMON = ("gradientUnits", "gradientTransform", "spreadMethod", "transform-origin")


def _chain(el: Any, lookup: Callable[[str], Any | None], local: Callable[[Any], str]) -> list[Any]:
    """The gradient and the gradients it references through href, nearest first, no cycles."""
    out = [el]
    seen = {id(el)}
    cur = el
    while True:
        href = cur.get("href")  # SVG 2's href wins over xlink:href
        if href is None:
            href = cur.get("{http://www.w3.org/1999/xlink}href")
        if not href or not href.strip().startswith("#"):
            break
        nxt = lookup(href.strip()[1:])
        if nxt is None or id(nxt) in seen or local(nxt) not in GRADIENT_TAGS:
            break
        out.append(nxt)
        seen.add(id(nxt))
        cur = nxt
    return out


def average_color(stops: list[GradientStop]) -> RGBA:
    """Mean straight RGBA over t in [0, 1] of the piecewise-linear ramp (padded at both ends)."""
    offs = [s.offset for s in stops]
    cols = np.array([s.color for s in stops], dtype=np.float64)
    acc = cols[0] * offs[0] + cols[-1] * (1.0 - offs[-1])
    for i in range(len(stops) - 1):
        acc = acc + 0.5 * (cols[i] + cols[i + 1]) * (offs[i + 1] - offs[i])
    return (float(acc[0]), float(acc[1]), float(acc[2]), float(acc[3]))


def _stops(
    chain: list[Any], local: Callable[[Any], str], stop_color: Callable[[Any], RGBA]
) -> list[GradientStop]:
    """The stops of the first element in the href chain that has any, offsets clamped monotone."""
    stops_el: list[Any] = []
    for g in chain:
        kids = [k for k in g if local(k) == "stop"]
        if kids:
            stops_el = kids
            break
    stops: list[GradientStop] = []
    last = 0.0
    for s in stops_el:
        off = parse_number(s.get("offset", "0"), percent_ok=True)
        off = 0.0 if off is None else min(max(off, 0.0), 1.0)
        off = max(off, last)
        last = off
        stops.append(GradientStop(off, stop_color(s)))
    return stops


def _gradient_matrix(
    attr: Callable[[str], str | None],
    ctm: np.ndarray,
    bbox: tuple[float, float, float, float] | None,
    obb: bool,
    viewport: tuple[float, float],
) -> np.ndarray | None:
    """Gradient space to root user space (bbox map, gradientTransform about its origin); None: no paint."""
    m = ctm.copy()
    bmap = tf.identity()
    if obb:
        if bbox is None:
            return None
        x0, y0, x1, y1 = bbox
        if x1 - x0 <= 0.0 or y1 - y0 <= 0.0:
            return None  # objectBoundingBox of a zero-width or zero-height shape: no paint
        bmap = tf.from_abcdef(x1 - x0, 0.0, 0.0, y1 - y0, x0, y0)
        m = m @ bmap
    try:
        g = tf.parse_transform(attr("gradientTransform"))
    except tf.TransformSyntaxError:
        g = tf.identity()  # an invalid attribute is as if not given (SVG 2)
    if abs(float(np.linalg.det(g[:2, :2]))) < 1e-12:
        g = tf.identity()  # a singular gradientTransform is ignored, as resvg and Chromium do
    origin = attr("transform-origin")
    if origin is not None and not np.allclose(g, np.eye(3)):
        o = tf.parse_origin(origin, viewport, lambda v, ref: parse_length(v, ref))
        if o is not None:  # the origin is a point of user space, the gradient's is m's space
            about = np.linalg.inv(bmap) @ tf.translate(*o) @ bmap
            g = about @ g @ np.linalg.inv(about)
    return m @ g


def resolve(
    el: Any,
    *,
    lookup: Callable[[str], Any | None],
    local: Callable[[Any], str],
    stop_color: Callable[[Any], RGBA],
    bbox: tuple[float, float, float, float] | None,
    ctm: np.ndarray,
    viewport: tuple[float, float],
) -> tuple[str, Any] | None:
    """Resolve a gradient element for one painted element.

    Returns ("gradient", Gradient), ("solid", rgba) or None (paint nothing). ``stop_color``
    gives a <stop>'s colour with stop-opacity folded in; ``bbox`` is the element's geometry
    bbox in its own user space; ``ctm`` maps that space to root user space.
    """
    chain = _chain(el, lookup, local)
    kind = "linear" if local(el) == "linearGradient" else "radial"

    def attr(name: str) -> str | None:
        for g in chain:
            if name in _COMMON or local(g) == local(el):
                v = g.get(name)
                if v is not None:
                    return v
        return None

    stops = _stops(chain, local, stop_color)
    if not stops:
        return None
    if len(stops) == 1:
        return ("solid", stops[0].color)

    units = (attr("gradientUnits") or "objectBoundingBox").strip()
    obb = units != "userSpaceOnUse"
    vw, vh = viewport
    diag = math.sqrt((vw * vw + vh * vh) / 2.0)

    def coord(name: str, default: str, ref: float) -> float:
        v = attr(name)
        if v is None:
            v = default
        if obb:
            out = parse_number(v, percent_ok=True)
        else:
            out = parse_length(v, ref)
        if out is None:
            out = parse_number(default, percent_ok=True) if obb else parse_length(default, ref)
        return float(out or 0.0)

    if kind == "linear":
        coords: tuple[float, ...] = (
            coord("x1", "0%", vw), coord("y1", "0%", vh), coord("x2", "100%", vw), coord("y2", "0%", vh)
        )
        degenerate = coords[0] == coords[2] and coords[1] == coords[3]
    else:
        cx, cy, r = coord("cx", "50%", vw), coord("cy", "50%", vh), coord("r", "50%", diag)
        fx = coord("fx", attr("cx") or "50%", vw) if attr("fx") is not None else cx
        fy = coord("fy", attr("cy") or "50%", vh) if attr("fy") is not None else cy
        fr = max(coord("fr", "0%", diag), 0.0)  # SVG 2's focal radius (negative: an error, 0)
        coords = (cx, cy, r, fx, fy, fr) if fr > 0.0 else (cx, cy, r, fx, fy)
        degenerate = r <= 0.0
    if degenerate:
        return ("solid", stops[-1].color)

    m = _gradient_matrix(attr, ctm, bbox, obb, viewport)
    if m is None:
        return None
    if not (np.isfinite(m).all() and np.abs(m).max() < 3e38 and all(abs(c) < 3e38 for c in coords)):
        raise SvgParseError("gradient coordinates overflow after transforms")
    spread = (attr("spreadMethod") or "pad").strip()
    if spread not in ("pad", "reflect", "repeat"):
        spread = "pad"
    return ("gradient", Gradient(kind, coords, stops, spread, tf.to_abcdef(m), el.get("id")))  # type: ignore[arg-type]
