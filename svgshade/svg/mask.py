"""``mask="url(#id)"`` resolved into a :class:`~svgshade.scene.Mask` (its content walked as paths).

SVG 1.1 / 2 masking as resvg draws it: ``maskUnits`` (default objectBoundingBox, region
−10 % −10 % 120 % 120 %) gives the mask region in the referencing element's user space;
``maskContentUnits`` (default userSpaceOnUse) the space of the content; ``mask-type``
(attribute or CSS) luminance or alpha; a ``mask`` on the ``<mask>`` element masks the mask.
The ``<mask>`` element's own ``transform`` has no effect. Where the object bounding box is
needed but empty, the element is not drawn; a reference to a missing element or to a
non-mask draws the element without a mask (resvg).
"""

from __future__ import annotations

import re
from typing import Any
from xml.etree.ElementTree import Element

import numpy as np

from ..scene import Mask
from . import transform as tf
from .style import parse_number

INVISIBLE = object()  # the element is not drawn (empty bounding box under objectBoundingBox units)
_URL = re.compile(r"url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)$")
MAX_DEPTH = 8


def _fraction(v: str | None, default: float) -> float:
    """An objectBoundingBox value: a number or a percentage, as a fraction of the box."""
    out = parse_number(v, percent_ok=True) if v is not None else None
    return default if out is None else out


def resolve(loader: Any, ref: str, ctm: np.ndarray, vp: tuple[float, float], bbox: Any,
            depth: int = 0) -> Mask | object | None:
    """The Mask of ``mask: <ref>`` for an element under ``ctm`` (its user space), INVISIBLE
    when the element must not be drawn, or None (warned) to draw it unmasked."""
    m = _URL.match(ref.strip())
    target = loader.ids.get(m.group(1)) if m else None
    if target is None or not isinstance(target.tag, str) or target.tag.rsplit("}", 1)[-1] != "mask":
        loader.warn("mask-ref", f"mask {ref[:40]!r} does not reference a <mask>: drawn without it")
        return None
    if id(target) in loader.active_masks or depth >= MAX_DEPTH:
        loader.warn("mask-recursive", "recursive mask reference: the element is not drawn")
        return INVISIBLE
    comp = loader._ancestral_style(target)
    units = target.get("maskUnits", "objectBoundingBox").strip()
    content_units = target.get("maskContentUnits", "userSpaceOnUse").strip()
    box = None
    if units != "userSpaceOnUse" or content_units == "objectBoundingBox":
        box = bbox() if bbox is not None else None
        if box is None or box[2] - box[0] <= 0 or box[3] - box[1] <= 0:
            return INVISIBLE
    region = _region(loader, target, comp, units, vp, box)
    if region is None:
        return INVISIBLE
    mctm = ctm
    if content_units == "objectBoundingBox":
        assert box is not None
        mctm = ctm @ tf.from_abcdef(box[2] - box[0], 0.0, 0.0, box[3] - box[1], box[0], box[1])
    kind = "alpha" if comp.get("mask-type", "luminance").strip() == "alpha" else "luminance"
    out = Mask(kind=kind, region=region, transform=tf.to_abcdef(ctm), id=target.get("id"))
    loader.active_masks.add(id(target))
    try:
        out.paths, out.layers, out.images = loader.walk_apart(
            lambda: loader.children(target, comp, mctm, 1.0, loader.css_path(target), vp, ()))
        inner = comp["mask"].strip()
        if inner not in ("none", ""):
            sub = resolve(loader, inner, ctm, vp, bbox, depth + 1)
            if sub is INVISIBLE:
                return INVISIBLE
            out.mask = sub  # type: ignore[assignment]
    finally:
        loader.active_masks.discard(id(target))
    return out


def _region(loader: Any, target: Element, comp: dict[str, str], units: str, vp: tuple[float, float],
            box: Any) -> tuple[float, float, float, float] | None:
    """The mask rectangle (x, y, w, h) in the referencing element's user space; None if empty."""
    if units == "userSpaceOnUse":
        x = loader.length(target.get("x", "-10%"), vp[0], comp)
        y = loader.length(target.get("y", "-10%"), vp[1], comp)
        w = loader.length(target.get("width", "120%"), vp[0], comp)
        h = loader.length(target.get("height", "120%"), vp[1], comp)
        x = -0.1 * vp[0] if x is None else x
        y = -0.1 * vp[1] if y is None else y
        w = 1.2 * vp[0] if w is None else w
        h = 1.2 * vp[1] if h is None else h
    else:
        bx, by, bw, bh = box[0], box[1], box[2] - box[0], box[3] - box[1]
        x = bx + _fraction(target.get("x"), -0.1) * bw
        y = by + _fraction(target.get("y"), -0.1) * bh
        w = _fraction(target.get("width"), 1.2) * bw
        h = _fraction(target.get("height"), 1.2) * bh
    if not (w > 0 and h > 0):
        return None
    return (float(x), float(y), float(w), float(h))
