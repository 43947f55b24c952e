"""``<pattern>`` paint servers resolved for one painted element: the tile rectangle, the content
transform and the tiles that cover the element.

The Scene has no pattern paint, so the loader draws a pattern forward the way it draws clips:
every tile that meets the painted region gets a copy of the pattern's content, clipped to the
tile (``overflow: hidden``, the default) and to the region. This module does the geometry; the
loader (parse.py) instantiates the content.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import transform as tf
from .style import parse_length, parse_number

MAX_TILES = 4096  # more tiles than this: the pattern is drawn with its fallback instead
_ATTRS = ("x", "y", "width", "height", "patternUnits", "patternContentUnits", "patternTransform",
          "viewBox", "preserveAspectRatio", "transform-origin")


@dataclass
class Tiling:
    content_el: Any  # the pattern element whose children are drawn (first in the href chain with any)
    rect: tuple[float, float, float, float]  # tile x, y, w, h in pattern space
    to_user: np.ndarray  # pattern space → the painted element's user space (patternTransform)
    content: np.ndarray  # content coordinates → pattern space, for the tile at (x, y)
    content_vp: tuple[float, float]  # what percentages in the content refer to
    clip_tiles: bool  # overflow is hidden (the UA default)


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
    overflow = (content_el.get("overflow") or "hidden").strip()
    return Tiling(content_el, (x, y, w, h), pt, content, cvp, overflow not in ("visible", "auto"))


def tiles(t: Tiling, to_root: np.ndarray, bounds: tuple[float, float, float, float]
          ) -> list[tuple[float, float]] | None:
    """Origins (pattern space) of the tiles that meet a region with bounds ``bounds`` in root
    space, ``to_root`` mapping pattern space there; None when there are more than MAX_TILES
    (or the mapping is singular)."""
    det = float(np.linalg.det(to_root[:2, :2]))
    if not math.isfinite(det) or abs(det) < 1e-12:
        return None
    inv = np.linalg.inv(to_root)
    x0, y0, x1, y1 = bounds
    corners = tf.apply(inv, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64))
    lo, hi = corners.min(0), corners.max(0)
    x, y, w, h = t.rect
    i0, i1 = math.floor((lo[0] - x) / w), math.ceil((hi[0] - x) / w)
    j0, j1 = math.floor((lo[1] - y) / h), math.ceil((hi[1] - y) / h)
    if not t.clip_tiles:  # content may spill out of its tile: one more ring of tiles
        i0, j0, i1, j1 = i0 - 1, j0 - 1, i1 + 1, j1 + 1
    if (i1 - i0) * (j1 - j0) > MAX_TILES:
        return None
    return [(x + i * w, y + j * h) for j in range(j0, j1) for i in range(i0, i1)]
