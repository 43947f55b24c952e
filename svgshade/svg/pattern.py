"""``<pattern>`` paint servers resolved for one painted element: the tile rectangle, the content
transform, and the scale at which the tile is rendered.

resvg draws a pattern paint as a raster: the tile's content is rendered once into a pixmap
sized by the tile under the full transform's scale, and that pixmap repeats (tiny-skia's
``Pattern`` shader, ``SpreadMode::Repeat``). The loader (parse.py) walks the content into a
``PatternTile`` in tile space (tile units scaled by :func:`tile_scale`, so the drawer only
multiplies by the view's uniform scale) and paints the shape's exact coverage as the mask of
a layer around the repeated tile (svgshade/raster/image_layer.py draws it). Content is always
clipped to its tile, as resvg does (``overflow`` on a pattern is undefined behaviour in SVG 1.1).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import transform as tf
from .style import parse_length, parse_number

_ATTRS = ("x", "y", "width", "height", "patternUnits", "patternContentUnits", "patternTransform",
          "viewBox", "preserveAspectRatio", "transform-origin")


@dataclass
class Tiling:
    content_el: Any  # the pattern element whose children are drawn (first in the href chain with any)
    rect: tuple[float, float, float, float]  # tile x, y, w, h in pattern space
    to_user: np.ndarray  # pattern space → the painted element's user space (patternTransform)
    content: np.ndarray  # content coordinates → pattern space, for the tile at (x, y)
    content_vp: tuple[float, float]  # what percentages in the content refer to


def chain(el: Any, lookup: Callable[[str], Any | None], local: Callable[[Any], str]) -> list[Any]:
    """The pattern and the patterns its href leads to, nearest first, without cycles."""
    out, seen = [el], {id(el)}
    cur = el
    while True:
        href = cur.get("href")
        if href is None:
            href = cur.get("{http://www.w3.org/1999/xlink}href")
        if not href or not href.strip().startswith("#"):
            return out
        nxt = lookup(href.strip()[1:])
        if nxt is None or id(nxt) in seen or local(nxt) != "pattern":
            return out
        out.append(nxt)
        seen.add(id(nxt))
        cur = nxt


def resolve(el: Any, *, lookup: Callable[[str], Any | None], local: Callable[[Any], str],
            has_children: Callable[[Any], bool], bbox: tuple[float, float, float, float] | None,
            viewport: tuple[float, float], parse_viewbox: Callable[[str | None], Any],
            viewport_transform: Callable[..., np.ndarray]) -> Tiling | None:
    """The tiling of pattern ``el`` for an element with geometry ``bbox`` (its user space);
    None when the pattern paints nothing (no children, an empty tile, no bounding box)."""
    links = chain(el, lookup, local)

    def attr(name: str) -> str | None:
        for p in links:
            v = p.get(name)
            if v is not None:
                return v
        return None

    content_el = next((p for p in links if has_children(p)), None)
    if content_el is None:
        return None
    units_obb = (attr("patternUnits") or "objectBoundingBox").strip() != "userSpaceOnUse"
    content_obb = (attr("patternContentUnits") or "userSpaceOnUse").strip() == "objectBoundingBox"
    if (units_obb or content_obb) and (bbox is None or bbox[2] - bbox[0] <= 0 or bbox[3] - bbox[1] <= 0):
        return None
    vw, vh = viewport

    def num(name: str, ref: float, along: int) -> float:
        v = attr(name) or "0"
        if units_obb:
            out = parse_number(v, percent_ok=True)
            out = 0.0 if out is None else out
            assert bbox is not None
            size = bbox[2 + along] - bbox[along]
            return (bbox[along] + out * size) if name in ("x", "y") else out * size
        out = parse_length(v, ref)
        return 0.0 if out is None else out

    x, y = num("x", vw, 0), num("y", vh, 1)
    w, h = num("width", vw, 0), num("height", vh, 1)
    if not (w > 0 and h > 0 and math.isfinite(w * h)):
        return None
    try:
        pt = tf.parse_transform(attr("patternTransform"))
    except tf.TransformSyntaxError:
        pt = tf.identity()
    origin = attr("transform-origin")
    if origin is not None and not np.allclose(pt, np.eye(3)):
        o = tf.parse_origin(origin, viewport, lambda v, ref: parse_length(v, ref))
        if o is not None:
            pt = tf.translate(*o) @ pt @ tf.translate(-o[0], -o[1])
    try:
        vb = parse_viewbox(attr("viewBox"))
    except Exception:  # noqa: BLE001 - a bad viewBox on a pattern is as if not given
        vb = None
    if vb is not None:
        content = viewport_transform(vb, w, h, attr("preserveAspectRatio"))
        cvp = (vb[2], vb[3])
    elif content_obb:
        assert bbox is not None
        content = tf.scale(bbox[2] - bbox[0], bbox[3] - bbox[1])
        cvp = (1.0, 1.0)
    else:
        content = tf.identity()
        cvp = viewport
    return Tiling(content_el, (x, y, w, h), pt, content, cvp)


def tile_scale(to_root: np.ndarray) -> tuple[float, float] | None:
    """The per-axis scale of pattern space → root user space as tiny-skia's ``get_scale`` reads
    it (the norms of the matrix rows, ``sqrt(a² + c²)`` and ``sqrt(b² + d²)``); None when the
    map is singular or not finite (the pattern then paints nothing)."""
    lin = to_root[:2, :2]
    det = float(np.linalg.det(lin))
    ux, uy = float(math.hypot(lin[0, 0], lin[0, 1])), float(math.hypot(lin[1, 0], lin[1, 1]))
    if not (math.isfinite(det) and abs(det) > 1e-12 and math.isfinite(ux * uy) and ux > 0 and uy > 0):
        return None
    return ux, uy


_URL = re.compile(r"\s*url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)")
CUT_BUDGET = 200_000  # element visits the search below may make (a pathological file stops early)


def recursive_cuts(patterns: list[Any], paint_of: Callable[[Any, str], str | None],
                   lookup: Callable[[str], Any | None]) -> set[tuple[int, str]]:
    """(id(element), 'fill' | 'stroke') of the pattern content whose paint usvg turns into
    ``none`` before anything is drawn (its ``fix_recursive_patterns``): inside each pattern
    (document order), an element painting with that pattern, or painting with a server whose
    own content paints with that pattern, has that paint cut -- repeated until none is left.

    Why emulate it and not only cut a cycle where it closes: the cut is made once, in the
    document, so a pattern drawn on its own and the same pattern drawn inside another look
    alike (resvg's ``recursive-on-child``)."""
    cuts: set[tuple[int, str]] = set()
    steps = 0

    def link(el: Any, aid: str) -> str | None:
        if (id(el), aid) in cuts:
            return None
        v = paint_of(el, aid)
        m = _URL.match(v) if v else None
        return m.group(1) if m else None

    def find(aid: str) -> Any | None:
        nonlocal steps
        for pat in patterns:
            pid = pat.get("id")
            if not pid:
                continue
            for node in pat.iter():
                steps += 1
                if steps > CUT_BUDGET:
                    return None
                target = link(node, aid)
                if target is None:
                    continue
                if target == pid:
                    return node
                linked = lookup(target)
                if linked is None:
                    continue
                for n2 in linked.iter():
                    steps += 1
                    if steps > CUT_BUDGET:
                        return None
                    if link(n2, aid) == pid:
                        return n2
        return None

    for aid in ("fill", "stroke"):
        while (node := find(aid)) is not None:
            cuts.add((id(node), aid))
    return cuts
