"""``load_svg``: a safe XML parse, then one walk over the tree that bakes everything into a Scene.

Safety: defusedxml with entity declarations and external references forbidden (a DTD without
entities, as old Inkscape files have, is allowed); no file or network is ever read through
``href`` (only ``#id`` references inside the document are followed, anything else is an error);
``<use>`` expansion is cycle-checked and capped in size.

Group ``opacity`` is folded into the alpha of the one fill or stroke it fades where that is
exact; a group that draws more (children that may overlap, a fill and its stroke, markers) and
every ``mask``, ``mix-blend-mode`` and ``isolation: isolate`` becomes a ``scene.layers`` entry
that the compositor draws as a unit (``_Loader.in_layer``; masks: ``svg/mask.py``).
"""

from __future__ import annotations

import contextvars
import dataclasses
import math
import os
import re
import warnings
from collections.abc import Iterator
from pathlib import Path as FsPath
from typing import Any
from xml.etree.ElementTree import Element, ParseError

import defusedxml
import defusedxml.ElementTree as SafeET
import numpy as np

from ..errors import SvgParseError
from ..raster.contract import ALIASED_RENDERING, STROKE_TRANSFORM_ATTR
from ..scene import BLEND_MODES, Canvas, FillRule, ImageLayer, Layer, Mask, Path, PatternTile, Scene, Stroke
from . import clip as clipping
from . import entities
from . import gradient as grad
from . import image as images
from . import mask as masking
from . import pattern as patterns
from . import transform as tf
from .color import RGBA, parse_color
from .shapes import Subpath, cubic_bbox, dash_subpaths, element_subpaths, marker_vertices, rect_subpath
from .style import (
    LengthContext,
    StyleSheet,
    compute,
    parse_declarations,
    parse_length,
    parse_number,
    resolve_font_size,
    specified,
)

SVG_NS = "http://www.w3.org/2000/svg"
XLINK_NS = "http://www.w3.org/1999/xlink"

SHAPES = ("path", "rect", "circle", "ellipse", "line", "polyline", "polygon")
CONTAINERS = ("g", "a", "svg", "switch")
# Elements that never render by themselves (their use is handled where they are referenced).
NON_RENDERING = (
    "defs", "title", "desc", "metadata", "style", "script", "linearGradient", "radialGradient",
    "clipPath", "mask", "pattern", "marker", "symbol", "filter", "stop", "font", "font-face",
    "color-profile", "cursor", "view",
)
# Elements that would draw something svgshade cannot: skipped with one warning per kind.
UNSUPPORTED = ("text", "foreignObject", "video", "audio", "canvas", "iframe",
               "animate", "animateMotion", "animateTransform", "set", "textPath", "tref")

MAX_ELEMENTS = 100_000  # cap on element instances after <use> expansion (a bomb errs, not hangs)
MAX_BYTES = 64 << 20
# Markers inside marker content multiply (every vertex of every level): past this many such
# instances in a document the rest are skipped with a warning, so a few markers that reference
# each other cannot make the load exponential.
MAX_NESTED_MARKERS = 2000


class SvgUnsupportedWarning(UserWarning):
    """An SVG feature svgshade does not draw (masks, filters, text, ...) was skipped."""


def _local(el: Any) -> str:
    tag = el.tag
    if not isinstance(tag, str):
        return ""
    return tag.rsplit("}", 1)[-1]


def _ns(el: Any) -> str:
    tag = el.tag
    if isinstance(tag, str) and tag.startswith("{"):
        return tag[1:].split("}", 1)[0]
    return ""


def _plain_attrs(el: Element) -> dict[str, str]:
    """Attributes with namespaces written as prefixes where known (xlink:href, xml:space)."""
    out: dict[str, str] = {}
    for k, v in el.attrib.items():
        if k.startswith("{"):
            ns, _, name = k[1:].partition("}")
            if ns == XLINK_NS:
                k = "xlink:" + name
            elif ns == "http://www.w3.org/XML/1998/namespace":
                k = "xml:" + name
        out[k] = v
    return out


def _shape_rendering(attrs: dict[str, str], comp: dict[str, str]) -> None:
    """The computed (inherited) ``shape-rendering`` goes into the path's attrs, where the
    renderer reads it (crispEdges / optimizeSpeed draw without anti-aliasing, as resvg)."""
    sr = comp["shape-rendering"].strip()
    if sr in ALIASED_RENDERING or attrs.get("shape-rendering", "").strip() in ALIASED_RENDERING:
        attrs["shape-rendering"] = sr


def _box_union(boxes: list[Any]) -> tuple[float, float, float, float] | None:
    """The box around ``(x0, y0, x1, y1)`` boxes, or None for none."""
    if not boxes:
        return None
    a = np.array(boxes, np.float64)
    return (float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 2].max()), float(a[:, 3].max()))


def _href(el: Element) -> str | None:
    """SVG 2's ``href``, else ``xlink:href`` (the plain one wins when both are given)."""
    plain = el.get("href")
    return plain if plain is not None else el.get(f"{{{XLINK_NS}}}href")


def _read_source(src: str | os.PathLike[str] | bytes) -> bytes:
    if isinstance(src, bytes):
        data = src
    elif isinstance(src, str) and src.lstrip("\ufeff \t\r\n").startswith("<"):
        data = src.encode("utf-8")
    else:
        try:
            with open(src, "rb") as fh:
                data = fh.read(MAX_BYTES + 1)
        except OSError as exc:
            raise SvgParseError(f"cannot read SVG {os.fspath(src)!r}: {exc.strerror or exc}") from None
    if data[:2] == b"\x1f\x8b":  # .svgz
        import gzip

        try:
            with gzip.GzipFile(fileobj=__import__("io").BytesIO(data)) as gz:
                data = gz.read(MAX_BYTES + 1)
        except (OSError, EOFError) as exc:
            raise SvgParseError(f"bad gzip data: {exc}") from None
    if len(data) > MAX_BYTES:
        raise SvgParseError(f"SVG larger than {MAX_BYTES >> 20} MiB")
    return data


def _parse_xml(data: bytes) -> Element:
    data = entities.expand(data)  # internal entities within a budget; the parser refuses the rest
    try:
        return SafeET.fromstring(data, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except defusedxml.EntitiesForbidden:
        raise SvgParseError("SVG declares XML entities (refused: entity expansion is unsafe)") from None
    except defusedxml.ExternalReferenceForbidden:
        raise SvgParseError("SVG references an external XML entity or DTD (refused)") from None
    except defusedxml.DTDForbidden:
        raise SvgParseError("SVG has a DTD (refused)") from None
    except defusedxml.DefusedXmlException as exc:
        raise SvgParseError(f"unsafe XML refused: {exc}") from None
    except ParseError as exc:
        raise SvgParseError(f"malformed XML: {exc}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise SvgParseError(f"malformed XML: {exc}") from None


def _viewport_transform(
    vb: tuple[float, float, float, float], w: float, h: float, par: str | None
) -> np.ndarray:
    """viewBox → viewport (w × h at the origin) with preserveAspectRatio."""
    x, y, vw, vh = vb
    toks = (par or "xMidYMid meet").split()
    if toks and toks[0] == "defer":
        toks = toks[1:]
    align = toks[0] if toks else "xMidYMid"
    slice_ = len(toks) > 1 and toks[1] == "slice"
    sx, sy = w / vw, h / vh
    if align == "none":
        return tf.from_abcdef(sx, 0.0, 0.0, sy, -x * sx, -y * sy)
    s = max(sx, sy) if slice_ else min(sx, sy)
    tx, ty = -x * s, -y * s
    ax = align[1:4] if len(align) >= 8 else "Mid"
    ay = align[5:8] if len(align) >= 8 else "Mid"
    if ax == "Mid":
        tx += (w - vw * s) / 2.0
    elif ax == "Max":
        tx += w - vw * s
    if ay == "Mid":
        ty += (h - vh * s) / 2.0
    elif ay == "Max":
        ty += h - vh * s
    return tf.from_abcdef(s, 0.0, 0.0, s, tx, ty)


def _parse_viewbox(v: str | None) -> tuple[float, float, float, float] | None:
    if v is None or not v.strip():
        return None
    try:
        vals = [float(t) for t in re.split(r"[\s,]+", v.strip())]
    except ValueError:
        raise SvgParseError(f"bad viewBox {v.strip()[:40]!r}") from None
    if len(vals) != 4 or not all(math.isfinite(t) for t in vals) or vals[2] <= 0 or vals[3] <= 0:
        raise SvgParseError(f"bad viewBox {v.strip()[:40]!r}")
    return (vals[0], vals[1], vals[2], vals[3])


def _is_paint(v: str) -> bool:
    """SVG 2's ``<paint>``: none, a colour, context-fill/-stroke, or url() with an optional
    fallback that is none or a colour (anything else makes the declaration invalid)."""
    s = v.strip()
    if s in ("none", "context-fill", "context-stroke"):
        return True
    if s.startswith("url("):
        m = re.match(r"url\([^)]*\)\s*(.*)$", s, re.DOTALL)
        rest = m.group(1).strip() if m else ""
        return m is not None and (rest in ("", "none") or parse_color(rest) is not None)
    return parse_color(s) is not None


def paint_order(value: str) -> list[str]:
    """``paint-order`` as the full order of fill, stroke and markers (CSS: the named ones first,
    the rest in their normal order; a repeated or unknown keyword makes it ``normal``)."""
    normal = ["fill", "stroke", "markers"]
    toks = value.split()
    if not toks or toks == ["normal"] or len(set(toks)) != len(toks) or not set(toks) <= set(normal):
        return normal
    return toks + [t for t in normal if t not in toks]


_ANGLE_UNITS = {"": 1.0, "deg": 1.0, "grad": 0.9, "rad": 180.0 / math.pi, "turn": 360.0}


def _parse_angle(v: str) -> float | None:
    m = re.fullmatch(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(deg|grad|rad|turn)?\s*", v)
    if not m:
        return None
    out = float(m.group(1)) * _ANGLE_UNITS[m.group(2) or ""]
    return out if math.isfinite(out) else None


class _Loader:
    def __init__(self, root: Element, resources: FsPath | None = None, base: FsPath | None = None,
                 depth: int = 0, images_open: tuple[str, ...] = ()) -> None:
        self.root = root
        self.resources, self.base, self.depth, self.images_open = resources, base, depth, images_open
        self.images: list[ImageLayer] = []
        self.svg_ns = _ns(root)
        self.ids: dict[str, Element] = {}
        self.parent: dict[int, Element] = {}
        self.warned: set[str] = set()
        self.messages: list[str] = []
        self.paths: list[Path] = []
        self.layers: list[Layer | None] = []  # None: a layer being walked (its slot keeps pre-order)
        self.active_masks: set[int] = set()
        self.visits = 0
        self.clip: Any = None  # current clip region (pathops.Path, root user space) or None
        self.root_font_size = 16.0
        self._recursive: dict[int, bool] = {}
        # The context element's paints (SVG 2 context-fill / context-stroke): the referencing
        # shape inside a marker, the <use> inside used content. Entries: (value, comp, ctm, bbox).
        self.context: dict[str, tuple[str, dict[str, str], np.ndarray, Any] | None] = {"fill": None,
                                                                                       "stroke": None}
        self.marker_stack: tuple[int, ...] = ()  # markers being instantiated (a re-entry is skipped)
        self.nested_markers = 0  # marker instances drawn inside marker content so far
        self.active_patterns: set[int] = set()
        self.active_clips: set[int] = set()
        self._last_pattern_ctx: Any = None
        self.viewport_px = (100.0, 100.0)  # the root viewport in CSS px (what vw/vh refer to)
        self.sheet = StyleSheet(self.warn)
        for el in root.iter():
            for kid in el:
                self.parent[id(kid)] = el
            i = el.get("id")
            if i is not None and i not in self.ids:
                self.ids[i] = el
            if _local(el) == "style" and self._is_svg(el):
                if el.get("type", "text/css").strip() in ("", "text/css"):
                    self.sheet.add("".join(el.itertext()))
            self._check_href(el)
        pats = [el for el in root.iter() if _local(el) == "pattern"]
        self.pattern_cuts = (patterns.recursive_cuts(pats, self._specified_paint, self.ids.get)
                             if pats else set())

    # -- helpers ---------------------------------------------------------------------------
    def warn(self, kind: str, msg: str) -> None:
        if kind in self.warned:
            return
        self.warned.add(kind)
        self.messages.append(msg)
        warnings.warn(msg, SvgUnsupportedWarning, stacklevel=4)

    def _is_svg(self, el: Any) -> bool:
        return isinstance(el.tag, str) and _ns(el) in (SVG_NS, self.svg_ns)

    def _check_href(self, el: Element) -> None:
        href = _href(el)
        if href is None or _local(el) == "a":
            return
        h = href.strip()
        if not h or h.startswith("#"):  # an empty href references nothing
            return
        if _local(el) in ("image", "feImage"):
            return  # read lazily and safely (image.read): data: URIs, files inside resources only
        raise SvgParseError(f"<{_local(el)}> references {h[:60]!r}: only '#id' references are allowed")

    def css_path(self, el: Element) -> list[tuple[str, dict[str, str]]]:
        chain = [el]
        while id(chain[-1]) in self.parent:
            chain.append(self.parent[id(chain[-1])])
        return [(_local(e), dict(e.attrib)) for e in reversed(chain)]

    def style(self, el: Element, path: list[tuple[str, dict[str, str]]], parent: dict[str, str] | None
              ) -> dict[str, str]:
        spec = specified(_local(el), dict(el.attrib), self.sheet.matching(path) if self.sheet.rules else [])
        comp = compute(spec, parent)
        pfs = float(parent["font-size"]) if parent is not None else 16.0
        if "font-size" in spec:  # computed as px, so that children inherit a number
            ctx = LengthContext(pfs, self.root_font_size, self.viewport_px)
            comp["font-size"] = repr(resolve_font_size(comp["font-size"], pfs, ctx))
        for k in ("fill", "stroke"):  # an invalid paint is an ignored declaration (CSS)
            if not _is_paint(comp[k]):
                comp[k] = parent[k] if parent is not None else ("black" if k == "fill" else "none")
            if (id(el), k) in self.pattern_cuts:  # a recursive pattern reference (svg/pattern.py)
                comp[k] = "none"
        return comp

    def ctx(self, comp: dict[str, str]) -> LengthContext:
        """What relative units mean for an element with computed style ``comp``."""
        return LengthContext(float(comp["font-size"]), self.root_font_size, self.viewport_px)

    def length(self, value: str | None, ref: float, comp: dict[str, str]) -> float | None:
        return parse_length(value, ref, ctx=self.ctx(comp))

    def bad_length(self, msg: str) -> None:
        self.warn("bad-length", f"{msg}: read as unspecified")

    def bad_data(self, msg: str) -> None:
        """SVG 2: path data (or ``points``) in error is drawn up to the error."""
        self.warn("bad-path-data", f"{msg}: drawn up to the error")

    def local_transform(self, el: Element, comp: dict[str, str], vp: tuple[float, float]) -> np.ndarray:
        """The element's ``transform`` (the CSS property wins over the attribute) about its
        ``transform-origin`` (SVG 2 / CSS Transforms; the reference box is the viewport)."""
        text = el.get("transform")
        css = comp.get("transform")
        if css is not None and css != text:
            try:
                return self._about_origin(tf.parse_css_transform(css), comp, vp)
            except tf.TransformSyntaxError:
                self.warn("css-transform", f"CSS transform {css[:40]!r} not understood: ignored")
        try:
            m = tf.parse_transform(text)
        except tf.TransformSyntaxError as exc:  # an invalid attribute is as if not given (SVG 2)
            self.warn("bad-transform", f"{exc}: ignored")
            return tf.identity()
        return self._about_origin(m, comp, vp)

    def _about_origin(self, m: np.ndarray, comp: dict[str, str], vp: tuple[float, float]) -> np.ndarray:
        origin = comp.get("transform-origin")
        if origin is None or np.allclose(m, np.eye(3)):
            return m
        o = tf.parse_origin(origin, vp, lambda v, ref: self.length(v, ref, comp))
        if o is None:
            self.warn("transform-origin", f"transform-origin {origin[:40]!r} not understood: ignored")
            return m
        return tf.translate(*o) @ m @ tf.translate(-o[0], -o[1])

    def color_of(self, comp: dict[str, str]) -> RGBA:
        c = parse_color(comp.get("color", "black"), None)
        return c if c is not None else (0.0, 0.0, 0.0, 1.0)

    # -- the walk --------------------------------------------------------------------------
    def run(self) -> Scene:
        vb, comp = self.setup()
        if comp["display"] == "none" or self.empty:
            return Scene(self.canvas, [], self.messages)
        self._background(comp)
        self.walk(self.root_stretch @ self.local_transform(self.root, comp, (vb[2], vb[3])), 1.0, vb, comp)
        return Scene(self.canvas, self.paths, self.messages, self.images, self.done_layers())

    def done_layers(self) -> list[Layer]:
        assert all(la is not None for la in self.layers)
        return list(self.layers)  # type: ignore[arg-type]

    def walk(self, ctm: np.ndarray, op: float, vb: tuple[float, float, float, float],
             comp: dict[str, str]) -> None:
        ref = comp["clip-path"].strip()
        if ref not in ("none", ""):  # clip-path on the root <svg>
            region = self._clip_region(ref, ctm, (vb[2], vb[3]),
                                       bbox=lambda: self._object_bbox_of_children(comp, vb))
            if region is not None:
                self.clip = region if self.clip is None else clipping.intersect(self.clip, region)
        own = self._opacity(comp, 1.0)
        self.in_layer(lambda o: self.children(self.root, comp, ctm, o,
                                              [(_local(self.root), dict(self.root.attrib))],
                                              (vb[2], vb[3]), ()),
                      op, own, "normal", False, None, self.root.get("id"))

    def setup(self) -> tuple[tuple[float, float, float, float], dict[str, str]]:
        """The canvas (size, effective viewBox) and the root's computed style."""
        root = self.root
        if _local(root) != "svg" or _ns(root) not in (SVG_NS, ""):
            raise SvgParseError(f"root element is <{_local(root) or root.tag}>, not <svg>")
        vb = _parse_viewbox(root.get("viewBox"))
        w = parse_length(root.get("width"), 100.0)
        h = parse_length(root.get("height"), 100.0)
        if root.get("width", "").strip().endswith("%") or w is None:
            w = vb[2] if vb else 100.0
        if root.get("height", "").strip().endswith("%") or h is None:
            h = vb[3] if vb else 100.0
        self.empty = w <= 0 or h <= 0
        if self.empty:  # SVG: a zero width or height disables rendering (resvg draws nothing)
            self.warn("zero-size", f"SVG has an empty size {w} x {h}: nothing is drawn")
            w, h = (vb[2], vb[3]) if vb else (100.0, 100.0)
        if vb is None:
            vb = (0.0, 0.0, w, h)
        self.viewport_px = (float(w), float(h))
        par = root.get("preserveAspectRatio")
        view_box = self._effective_viewbox(vb, w, h, par)
        self.root_stretch = tf.identity()
        if (par or "").split()[:1] == ["none"] and view_box == vb and vb[2] > 0 and vb[3] > 0:
            # ``none`` stretches: the Scene maps its view_box uniformly, so the stretch goes into
            # the points (as any transform) and the view_box is the stretched one
            sx, sy = w / vb[2], h / vb[3]
            if abs(sx - sy) > 1e-12 * max(sx, sy):
                self.root_stretch = np.diag([sx, sy, 1.0])
                view_box = (vb[0] * sx, vb[1] * sy, float(w), float(h))
        self.canvas = Canvas(float(w), float(h), view_box)
        comp = self.style(root, self.css_path(root), None)
        self.root_font_size = float(comp["font-size"])
        return vb, comp

    def _background(self, comp: dict[str, str]) -> None:
        """The root's CSS ``background-color`` as a first path over the whole canvas."""
        v = comp.get("background-color")
        c = parse_color(v, self.color_of(comp)) if v else None
        if c is None or c[3] <= 0.0:
            return
        x, y, w, h = self.canvas.view_box
        self._emit([rect_subpath(x, y, w, h, 0.0, 0.0)], tf.identity(), c, None, "nonzero", None, None,
                   {"data-svgshade-role": "background"})

    @staticmethod
    def _effective_viewbox(vb: tuple[float, float, float, float], w: float, h: float, par: str | None
                           ) -> tuple[float, float, float, float]:
        """The viewBox the canvas shows once preserveAspectRatio is applied.

        The Scene maps its view_box onto the canvas; when the aspect ratios differ and the SVG
        asks for meet/slice, the equivalent viewBox is widened (meet) or narrowed (slice) so that
        the plain mapping draws what SVG draws. With ``none`` the stretch stays.
        """
        if (par or "").split()[:1] == ["none"] or abs(vb[2] / vb[3] - w / h) < 1e-12 * (w / h):
            return vb
        m = _viewport_transform(vb, w, h, par)
        s = m[0, 0]
        return (float(-m[0, 2] / s), float(-m[1, 2] / s), float(w / s), float(h / s))

    @staticmethod
    def _opacity(comp: dict[str, str], parent: float) -> float:
        op = parse_number(comp["opacity"], percent_ok=True)
        return parent * (1.0 if op is None else min(max(op, 0.0), 1.0))

    def children(self, el: Element, comp: dict[str, str], ctm: np.ndarray, op: float,
                 path: list[tuple[str, dict[str, str]]], vp: tuple[float, float],
                 uses: tuple[int, ...]) -> None:
        kids = [k for k in el if self._is_svg(k)]
        if _local(el) == "switch":
            kids = [k for k in kids if self._passes_conditions(k)][:1]
        for kid in kids:
            self.element(kid, comp, ctm, op, path + [(_local(kid), dict(kid.attrib))], vp, uses)

    @staticmethod
    def _passes_conditions(el: Element) -> bool:
        ext = el.get("requiredExtensions")
        if ext is not None:
            return False  # svgshade implements no extensions (an empty list is false too)
        lang = el.get("systemLanguage")
        if lang is not None:
            langs = [t.strip().lower() for t in lang.split(",")]
            return any(t == "en" or t.startswith("en-") for t in langs)
        return True

    def element(self, el: Element, parent: dict[str, str], ctm: np.ndarray, op: float,
                path: list[tuple[str, dict[str, str]]], vp: tuple[float, float],
                uses: tuple[int, ...], use_el: Element | None = None) -> None:
        tag = _local(el)
        if tag in NON_RENDERING:
            return
        self.visits += 1
        if self.visits > MAX_ELEMENTS:
            raise SvgParseError(f"SVG expands to more than {MAX_ELEMENTS} elements (refused)")
        if tag in UNSUPPORTED:
            self.warn(tag, f"<{tag}> is not supported: skipped")
            return
        if tag not in SHAPES and tag not in CONTAINERS and tag not in ("use", "image"):
            self.warn("element:" + tag, f"unknown element <{tag}> skipped")
            return
        if not self._passes_conditions(el):
            return  # conditional processing attributes apply to every element (SVG 2 5.7)
        comp = self.style(el, path, parent)
        if comp["display"] == "none":
            return
        if comp["filter"].strip() not in ("none", ""):
            self.warn("filter", "filter is not supported: drawn without it")
        own = self._opacity(comp, 1.0)
        blend = comp["mix-blend-mode"].strip()
        if blend not in BLEND_MODES:
            self.warn("mix-blend-mode", f"mix-blend-mode {blend[:20]!r} is not a blend mode: drawn normal")
            blend = "normal"
        isolate = comp["isolation"].strip() == "isolate"
        ctm = ctm @ self.local_transform(el, comp, vp)
        outer_clip = self.clip
        if comp["clip-path"].strip() not in ("none", ""):
            region = self._clip_region(comp["clip-path"].strip(), ctm, vp,
                                       bbox=lambda: self._object_bbox(el, comp, tf.identity(), vp, 0))
            if region is not None:
                self.clip = region if outer_clip is None else clipping.intersect(outer_clip, region)
        try:
            mask = None
            if comp["mask"].strip() not in ("none", ""):
                mask = masking.resolve(self, comp["mask"], ctm, vp,
                                       lambda: self._object_bbox(el, comp, tf.identity(), vp, 0))
                if mask is masking.INVISIBLE:
                    return
            if own == 1.0 and blend == "normal" and not isolate and mask is None:
                self._dispatch(el, tag, comp, ctm, self._opacity(comp, op), path, vp, uses, use_el)
            else:
                self.in_layer(lambda o: self._dispatch(el, tag, comp, ctm, o, path, vp, uses, use_el),
                              op, own, blend, isolate, mask, el.get("id"))
        finally:
            self.clip = outer_clip

    def in_layer(self, draw: Any, op: float, own: float, blend: str, isolate: bool, mask: Any,
                 lid: str | None) -> None:
        """Run ``draw(opacity)`` (it emits paths) inside a Layer where folding is not exact.

        One walk, as the loader always made: ``op`` (the ancestors' opacity, still folded) times
        ``own`` is passed down, so a group whose content is one fill or one stroke (or one
        image) comes out folded exactly as before, bit for bit. Content that is more than that
        becomes a layer: ``own`` is divided back out of its alphas (so the ancestors' factor
        stays folded until they decide) and goes to ``Layer.opacity``. Masks, blend modes and
        isolation always make a layer (with ``own`` as its opacity, content drawn with ``op``).
        """
        only_opacity = blend == "normal" and not isolate and mask is None
        if only_opacity and own == 1.0:
            draw(op)
            return
        p0, i0, slot = len(self.paths), len(self.images), len(self.layers)
        self.layers.append(None)  # the slot keeps the list outer-before-inner
        draw(op * own if only_opacity else op)
        p1, i1 = len(self.paths), len(self.images)
        nested = len(self.layers) > slot + 1
        if p1 == p0 and i1 == i0:
            del self.layers[slot:]
            return
        if only_opacity:
            one = self.paths[p0] if p1 > p0 else None
            single = p1 - p0 + i1 - i0 == 1 and not nested and (one is None or one.fill is None
                                                                or one.stroke is None)
            if single or own < 1e-6:  # folded exactly (or invisible either way)
                del self.layers[slot]
                return
            self._unfold(p0, p1, i0, i1, own)
            inner = self.layers[slot + 1] if nested else None
            if (inner is not None and inner.blend == "normal"
                    and (inner.start, inner.stop, inner.image_start, inner.image_stop) == (p0, p1, i0, i1)):
                inner.opacity = inner.opacity * own  # an isolated group of one normal layer: one layer
                del self.layers[slot]
                return
        self.layers[slot] = Layer(p0, p1, i0, i1, own, blend, isolate, mask, lid)  # type: ignore[arg-type]

    def _unfold(self, p0: int, p1: int, i0: int, i1: int, k: float) -> None:
        """Divide the opacity ``k`` out of the alphas of paths[p0:p1] and images[i0:i1]."""
        seen: set[int] = set()

        def div(c: Any) -> Any:
            a = np.array(c.tolist() if hasattr(c, "tolist") else c, np.float64)
            a[3] = a[3] / k
            return _f32(a)

        for p in self.paths[p0:p1]:
            if p.fill is not None:  # a new tensor: a fill shared by two paths is divided for each
                p.fill = div(p.fill)
            st = p.stroke  # changed in place: once per Stroke object
            if st is not None and id(st) not in seen:
                st.color = div(st.color)
                seen.add(id(st))
        for im in self.images[i0:i1]:
            im.opacity = im.opacity / k

    def walk_apart(self, draw: Any) -> tuple[list[Path], list[Layer], list[ImageLayer]]:
        """What ``draw()`` emits, collected apart from the scene's lists (a mask's content),
        without the element's clip."""
        saved = (self.paths, self.images, self.layers, self.clip)
        self.paths, self.images, self.layers, self.clip = [], [], [], None
        try:
            draw()
            return self.paths, self.done_layers(), self.images
        finally:
            self.paths, self.images, self.layers, self.clip = saved

    def _dispatch(self, el: Element, tag: str, comp: dict[str, str], ctm: np.ndarray, op: float,
                  path: list[tuple[str, dict[str, str]]], vp: tuple[float, float],
                  uses: tuple[int, ...], use_el: Element | None) -> None:
        if tag == "use":
            self.use(el, comp, ctm, op, vp, uses)
        elif tag == "image":
            self.image(el, comp, ctm, op, vp)
        elif tag == "svg":
            x = self.length(el.get("x"), vp[0], comp) or 0.0
            y = self.length(el.get("y"), vp[1], comp) or 0.0
            w = self.length(el.get("width", "100%"), vp[0], comp)
            h = self.length(el.get("height", "100%"), vp[1], comp)
            if w is None or h is None or w <= 0 or h <= 0:
                return
            vb = _parse_viewbox(el.get("viewBox"))
            # Nested viewports clip to their rectangle unless overflow says otherwise (the UA sheet
            # has overflow: hidden for them).
            overflow = el.get("overflow") or ""
            for name, value, _imp in parse_declarations(el.get("style", "")):
                if name == "overflow":
                    overflow = value
            if overflow.strip() not in ("visible", "auto"):
                if clipping.available():
                    rect = [(tf.apply(ctm, rect_subpath(x, y, w, h, 0.0, 0.0)[0]), True)]
                    region = clipping.to_skia(rect, False)
                    self.clip = region if self.clip is None else clipping.intersect(self.clip, region)
                else:
                    self.warn("nested-svg-clip", "clipping of nested <svg> viewports needs skia-pathops")
            ctm = ctm @ tf.translate(x, y)
            if vb is not None:
                ctm = ctm @ _viewport_transform(vb, w, h, el.get("preserveAspectRatio"))
                vp = (vb[2], vb[3])
            else:
                vp = (w, h)
            self.children(el, comp, ctm, op, path, vp, uses)
        elif tag in CONTAINERS:
            self.children(el, comp, ctm, op, path, vp, uses)
        else:
            self.shape(el, tag, comp, ctm, op, vp, use_el)

    def _object_bbox_of_children(self, comp: dict[str, str], vb: tuple[float, float, float, float]
                                 ) -> tuple[float, float, float, float] | None:
        boxes = []
        for kid in self.root:
            if not self._is_svg(kid) or _local(kid) in NON_RENDERING:
                continue
            kcomp = self.style(kid, self.css_path(kid), comp)
            if kcomp["display"] != "none":
                b = self._object_bbox(kid, kcomp, self.local_transform(kid, kcomp, (vb[2], vb[3])),
                                      (vb[2], vb[3]), 1)
                if b is not None:
                    boxes.append(b)
        return _box_union(boxes)

    def _object_bbox(self, el: Element, comp: dict[str, str], m: np.ndarray, vp: tuple[float, float],
                     depth: int) -> tuple[float, float, float, float] | None:
        """The object bounding box of ``el`` (its geometry, no stroke) in the space ``m`` maps
        its user space to; hidden and transparent children count, display:none ones do not."""
        tag = _local(el)
        if depth > 32:
            return None
        if tag in SHAPES:
            subs = element_subpaths(tag, dict(el.attrib), vp[0], vp[1], ctx=self.ctx(comp),
                                    on_bad=self.bad_length, on_error=self.bad_data)
            return cubic_bbox([(tf.apply(m, p), c) for p, c in subs]) if subs else None
        boxes: list[tuple[float, float, float, float]] = []
        for kid, km, kcomp in self._box_children(el, comp, vp):
            b = self._object_bbox(kid, kcomp, m @ km @ self.local_transform(kid, kcomp, vp), vp, depth + 1)
            if b is not None:
                boxes.append(b)
        return _box_union(boxes)

    def _box_children(self, el: Element, comp: dict[str, str], vp: tuple[float, float]
                      ) -> Iterator[tuple[Element, np.ndarray, dict[str, str]]]:
        """(child, offset transform, computed style) of each rendered child a container's box is
        made of: a ``<use>``'s target under its x/y, the children of ``g``/``a``/``switch``."""
        tag = _local(el)
        if tag == "use":
            target = self.ids.get((_href(el) or "").strip()[1:])
            if target is None or self._contains_recursive_use(target, el) or target is el:
                return
            x = self.length(el.get("x"), vp[0], comp) or 0.0
            y = self.length(el.get("y"), vp[1], comp) or 0.0
            kids = [(target, tf.translate(x, y))]
        elif tag in ("g", "a", "switch"):
            kids = [(k, tf.identity()) for k in el if self._is_svg(k)]
        else:
            return
        for kid, km in kids:
            if _local(kid) in NON_RENDERING or not self._passes_conditions(kid):
                continue
            kcomp = self.style(kid, self.css_path(kid), comp)
            if kcomp["display"] != "none":
                yield kid, km, kcomp

    def _group_bbox(self, el: Element, comp: dict[str, str], vp: tuple[float, float], depth: int
                    ) -> tuple[float, float, float, float] | None:
        """The bounding box of ``el`` as usvg keeps it for a group (a ``<use>`` context element's
        box, what its objectBoundingBox paint servers use): each child's box in the child's own
        coordinates, its corners mapped by the child's transform, so under rotations it is
        looser than the geometry's (resvg's ``with-pattern-objectBoundingBox-in-use``)."""
        tag = _local(el)
        if depth > 32:
            return None
        if tag in SHAPES:
            return self._object_bbox(el, comp, tf.identity(), vp, depth)
        corners = []
        for kid, km, kcomp in self._box_children(el, comp, vp):
            b = self._group_bbox(kid, kcomp, vp, depth + 1)
            if b is not None:
                box = np.array([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]], np.float64)
                corners.append(tf.apply(km @ self.local_transform(kid, kcomp, vp), box))
        return _box_union([(*c.min(axis=0), *c.max(axis=0)) for c in corners])

    def _clip_region(self, ref: str, ctm: np.ndarray, vp: tuple[float, float], depth: int = 0,
                     bbox: Any = None) -> Any:
        """The clip region of ``clip-path: url(#id)`` in root user space, or None (warned)."""
        m = re.match(r"url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)$", ref)
        target = self.ids.get(m.group(1)) if m else None
        if target is None or _local(target) != "clipPath":
            self.warn("clip-path-ref", f"clip-path {ref[:40]!r} does not reference a <clipPath>: ignored")
            return None
        if not clipping.available():
            self.warn("clip-path", "clip-path is not supported without skia-pathops: drawn without it")
            return None
        try:
            m2 = ctm @ tf.parse_transform(target.get("transform"))
        except tf.TransformSyntaxError:
            m2 = ctm  # an invalid transform is as if not given
        if target.get("clipPathUnits", "userSpaceOnUse").strip() == "objectBoundingBox":
            box = bbox() if bbox is not None else None
            if box is None or box[2] - box[0] <= 0 or box[3] - box[1] <= 0:
                return clipping.to_skia([], False)  # no bounding box: everything is clipped away
            m2 = m2 @ tf.from_abcdef(box[2] - box[0], 0.0, 0.0, box[3] - box[1], box[0], box[1])
        if id(target) in self.active_clips or depth >= 8:
            # resvg: the recursive reference is ignored (the recursion is cut where it closes)
            self.warn("clip-path-recursive", "recursive clip-path reference ignored")
            return None
        comp = self._ancestral_style(target)  # clip-rule and the rest inherit from where it is defined
        shapes: list[Any] = []
        self.active_clips.add(id(target))
        try:
            for kid in target:
                if self._is_svg(kid):
                    self._clip_shape(kid, comp, m2, vp, shapes, ())
        finally:
            self.active_clips.discard(id(target))
        region = clipping.union(shapes)
        inner = comp["clip-path"].strip()
        if inner not in ("none", "") and depth < 8:
            nested = self._clip_region(inner, ctm, vp, depth + 1, bbox)
            if nested is not None:
                region = clipping.intersect(region, nested)
        return region

    def _clip_shape(self, el: Element, parent: dict[str, str], ctm: np.ndarray, vp: tuple[float, float],
                    out: list[Any], uses: tuple[int, ...]) -> None:
        tag = _local(el)
        comp = self.style(el, self.css_path(el), parent)
        if comp["display"] == "none":
            return
        m = ctm @ self.local_transform(el, comp, vp)
        if tag == "use":
            target = self.ids.get((_href(el) or "").strip()[1:])
            if target is None or id(target) in uses or len(uses) > 32:
                return
            x = parse_length(el.get("x"), vp[0]) or 0.0
            y = parse_length(el.get("y"), vp[1]) or 0.0
            self._clip_shape(target, comp, m @ tf.translate(x, y), vp, out, uses + (id(target),))
        elif tag in SHAPES:
            if comp["visibility"] in ("hidden", "collapse"):
                return
            subs = element_subpaths(tag, dict(el.attrib), vp[0], vp[1], ctx=self.ctx(comp),
                                    on_bad=self.bad_length, on_error=self.bad_data)
            if subs:
                root = [(tf.apply(m, p), c) for p, c in subs]
                shape = clipping.to_skia(root, comp["clip-rule"].strip() == "evenodd")
                own = comp["clip-path"].strip()
                if own not in ("none", ""):  # a clip-path on a clipPath child clips that child
                    sub_box = cubic_bbox(subs)
                    nested = self._clip_region(own, m, vp, 1, bbox=lambda: sub_box)
                    if nested is not None:
                        shape = clipping.intersect(shape, nested)
                out.append(shape)
        elif tag in UNSUPPORTED:
            self.warn(tag, f"<{tag}> is not supported: skipped")

    def _contains_recursive_use(self, target: Element, use_el: Element) -> bool:
        """Whether ``use_el`` can be reached again from ``target`` (its subtree and the
        elements ``<use>`` references lead to): then ``use_el`` takes part in a cycle."""
        key = id(use_el)
        if key in self._recursive:
            return self._recursive[key]
        seen: set[int] = set()
        stack = [target]
        found = False
        budget = MAX_ELEMENTS
        while stack and not found and budget > 0:
            node = stack.pop()
            for sub in node.iter():
                budget -= 1
                if sub is use_el:
                    found = True
                    break
                if _local(sub) == "use":
                    ref = self.ids.get((_href(sub) or "").strip()[1:])
                    if ref is not None and id(ref) not in seen:
                        seen.add(id(ref))
                        stack.append(ref)
        self._recursive[key] = found or budget <= 0
        return self._recursive[key]

    def use(self, el: Element, comp: dict[str, str], ctm: np.ndarray, op: float,
            vp: tuple[float, float], uses: tuple[int, ...]) -> None:
        href = _href(el)
        if not href:
            return
        target = self.ids.get(href.strip()[1:])
        if target is None:
            self.warn("missing-reference", f"<use> of a missing element {href.strip()[:40]!r} skipped")
            return
        if id(target) in uses or len(uses) > 32 or target is el or self._contains_recursive_use(target, el):
            # resvg and browsers skip the recursive reference and draw the rest of the file.
            self.warn("use-cycle", f"recursive <use> of {href.strip()[:40]!r} skipped")
            return
        saved = self.context
        box = None
        if "url(" in comp["fill"] + comp["stroke"]:  # a paint server in context needs the use's box
            box = self._group_bbox(el, comp, vp, 0)
        self.context = {k: self._context_entry(k, comp, ctm, box) for k in ("fill", "stroke")}
        try:
            self._use(el, target, comp, ctm, op, vp, uses)
        finally:
            self.context = saved

    def _context_entry(self, key: str, comp: dict[str, str], ctm: np.ndarray, bbox: Any
                       ) -> tuple[str, dict[str, str], np.ndarray, Any] | None:
        v = comp[key].strip()
        if v in ("context-fill", "context-stroke"):
            return self.context[v[8:]]
        return (v, comp, ctm, bbox)

    def _use(self, el: Element, target: Element, comp: dict[str, str], ctm: np.ndarray, op: float,
             vp: tuple[float, float], uses: tuple[int, ...]) -> None:
        x = self.length(el.get("x"), vp[0], comp) or 0.0
        y = self.length(el.get("y"), vp[1], comp) or 0.0
        ctm = ctm @ tf.translate(x, y)
        uses = uses + (id(target),)
        tpath = self.css_path(target)
        if _local(target) == "symbol":
            tcomp = self.style(target, tpath, comp)
            if tcomp["display"] == "none":
                return
            own = self._opacity(tcomp, 1.0)
            w = self.length(el.get("width", "100%"), vp[0], comp)
            h = self.length(el.get("height", "100%"), vp[1], comp)
            vb = _parse_viewbox(target.get("viewBox"))
            if w is None or h is None or w <= 0 or h <= 0:
                return
            ctm = ctm @ tf.parse_transform(target.get("transform"))
            outer_clip = self.clip
            self._clip_to_viewport(target, ctm, w, h)  # the UA sheet: symbol { overflow: hidden }
            try:
                if vb is not None:
                    ctm = ctm @ _viewport_transform(vb, w, h, target.get("preserveAspectRatio"))
                    vp = (vb[2], vb[3])
                self.in_layer(lambda o: self.children(target, tcomp, ctm, o, tpath, vp, uses), op, own,
                              "normal", False, None, target.get("id"))
            finally:
                self.clip = outer_clip
            return
        if not self._is_svg(target):
            return
        self.element(target, comp, ctm, op, tpath, vp, uses, use_el=el)

    # -- shapes ----------------------------------------------------------------------------
    def _paint(self, value: str, comp: dict[str, str], opacity: float, bbox: tuple[float, float, float, float]
               | None, ctm: np.ndarray, vp: tuple[float, float]) -> tuple[RGBA | None, Any]:
        """(straight RGBA with opacity folded in, gradient or None)."""
        v = value.strip()
        if v == "none":
            return None, None
        if v in ("context-fill", "context-stroke"):
            entry = self.context[v[8:]]
            if entry is None:
                return None, None  # no context element: none
            cval, ccomp, cctm, cbbox = entry
            if cbbox is None:  # a <use> context: its own bounding box is not known, the shape's is used
                cbbox, cctm = bbox, ctm
            return self._paint(cval, ccomp, opacity, cbbox, cctm, vp)
        if v.startswith("url("):
            m = re.match(r"url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)\s*(.*)$", v)
            fallback = m.group(2).strip() if m else ""
            target = self.ids.get(m.group(1)) if m else None
            if target is not None and _local(target) in grad.GRADIENT_TAGS:
                res = grad.resolve(
                    target, lookup=self.ids.get, local=_local, stop_color=self._stop_color, bbox=bbox,
                    ctm=ctm, viewport=vp,
                )
                if res is None:
                    if fallback and fallback != "none" and bbox is not None and (
                            bbox[2] - bbox[0] <= 0.0 or bbox[3] - bbox[1] <= 0.0):
                        # an objectBoundingBox paint on a shape without area: its fallback (resvg,
                        # Chromium)
                        c = parse_color(fallback, self.color_of(comp))
                        if c is not None:
                            return (c[0], c[1], c[2], c[3] * opacity), None
                    return None, None
                if res[0] == "solid":
                    c = res[1]
                    return (c[0], c[1], c[2], c[3] * opacity), None
                g = res[1]
                avg = grad.average_color(g.stops)
                # Convention shared with the rasterizer: with a paint, ``fill``/``color`` alpha
                # is the opacity multiplier and RGB the ramp's average colour.
                return (avg[0], avg[1], avg[2], opacity), g
            if target is not None:
                kind = _local(target)
                self.warn("paint:" + kind, f"<{kind}> paint is not supported: its fallback is used")
            else:
                self.warn("missing-reference", f"paint {v[:40]!r} references a missing element")
            if fallback and fallback != "none":
                c = parse_color(fallback, self.color_of(comp))
                if c is not None:
                    return (c[0], c[1], c[2], c[3] * opacity), None
            return None, None
        c = parse_color(v, self.color_of(comp))
        if c is None:
            return None, None
        return (c[0], c[1], c[2], c[3] * opacity), None

    def _stop_color(self, stop: Element) -> RGBA:
        comp = self._ancestral_style(stop)  # a stop inherits (color, ...) from its gradient
        c = parse_color(comp["stop-color"], self.color_of(comp)) or (0.0, 0.0, 0.0, 1.0)
        so = parse_number(comp["stop-opacity"], percent_ok=True)
        so = 1.0 if so is None else min(max(so, 0.0), 1.0)
        return (c[0], c[1], c[2], c[3] * so)

    def shape(self, el: Element, tag: str, comp: dict[str, str], ctm: np.ndarray, op: float,
              vp: tuple[float, float], use_el: Element | None) -> None:
        if comp["visibility"] in ("hidden", "collapse"):
            return
        subpaths = element_subpaths(tag, dict(el.attrib), vp[0], vp[1], ctx=self.ctx(comp),
                                    on_bad=self.bad_length, on_error=self.bad_data)
        if not subpaths:
            return
        paints = comp["fill"] + comp["stroke"]
        bbox = cubic_bbox(subpaths) if "url(" in paints or "context-" in paints else None

        def opacity(name: str) -> float:
            v = parse_number(comp[name], percent_ok=True)
            return op * (1.0 if v is None else min(max(v, 0.0), 1.0))

        fill_pat, fill_v = self._pattern_of(comp["fill"], comp)
        fill_pctx = self._last_pattern_ctx
        stroke_pat, stroke_v = self._pattern_of(comp["stroke"], comp)
        stroke_pctx = self._last_pattern_ctx
        if fill_pat is not None or stroke_pat is not None:
            geo = cubic_bbox(subpaths)
            flat = geo is None or geo[2] - geo[0] <= 0.0 or geo[3] - geo[1] <= 0.0
            if flat and fill_pat is not None and self._pattern_uses_bbox(fill_pat):
                fill_pat, fill_v = None, self._fallback(comp["fill"])
            if flat and stroke_pat is not None and self._pattern_uses_bbox(stroke_pat):
                stroke_pat, stroke_v = None, self._fallback(comp["stroke"])
        fill, fill_paint = self._paint(fill_v, comp, opacity("fill-opacity"), bbox, ctm, vp)
        stroke_c, stroke_paint = self._paint(stroke_v, comp, opacity("stroke-opacity"), bbox, ctm, vp)
        stroke, dashed = self._shape_stroke(comp, subpaths, ctm, vp, stroke_c, stroke_paint)
        has_markers = any(  # SVG 2: every shape takes markers
            comp[k].strip() not in ("none", "") for k in ("marker-start", "marker-mid", "marker-end"))
        if fill is None and stroke is None and not has_markers:
            return
        attrs = _plain_attrs(el)
        _shape_rendering(attrs, comp)
        pid = attrs.get("id")
        if use_el is not None:
            uid = use_el.get("id")
            if uid is not None:
                pid = uid
                attrs["id"] = uid
        rule: FillRule = "evenodd" if comp["fill-rule"].strip() == "evenodd" else "nonzero"
        full = paint_order(comp["paint-order"])
        order = [t for t in full if t != "markers"]
        stroke_first = order[0] == "stroke"

        def markers() -> None:
            if has_markers:
                self._markers(comp, subpaths, ctm, op, vp, bbox)

        if fill_pat is not None or stroke_pat is not None:
            sid = None if pid is None or fill is None else f"{pid}-stroke"
            sattrs = dict(attrs) if sid is None else {**attrs, "id": sid}
            for slot in full:
                if slot == "markers":
                    markers()
                elif slot == "fill" and fill is not None:
                    if fill_pat is not None:
                        self._pattern_paint(fill_pat, subpaths, ctm, rule, None, opacity("fill-opacity"),
                                            vp, None, fill_pctx, attrs)
                    else:
                        self._paint_items(subpaths, None, ctm, fill, fill_paint, rule, None, False, pid,
                                          attrs)
                elif slot == "stroke" and stroke is not None:
                    geom = subpaths if dashed is None else dashed
                    if stroke_pat is not None:
                        self._pattern_paint(stroke_pat, geom, ctm, rule, stroke,
                                            opacity("stroke-opacity"), vp, subpaths, stroke_pctx, sattrs)
                    else:
                        self._paint_items(subpaths, dashed, ctm, None, None, rule, stroke, False, sid, sattrs)
            return
        at = full.index("markers")
        if at == 0:
            markers()
        if at == 1 and fill is not None and stroke is not None:
            # fill / markers / stroke (or stroke / markers / fill): two paths around the markers
            first_fill = not stroke_first
            sid = None if pid is None else f"{pid}-stroke"
            sattrs = dict(attrs) if sid is None else {**attrs, "id": sid}
            if first_fill:
                self._paint_items(subpaths, None, ctm, fill, fill_paint, rule, None, False, pid, attrs)
                markers()
                self._paint_items(subpaths, dashed, ctm, None, None, rule, stroke, False, sid, sattrs)
            else:
                self._paint_items(subpaths, dashed, ctm, None, None, rule, stroke, False, sid, sattrs)
                markers()
                self._paint_items(subpaths, None, ctm, fill, fill_paint, rule, None, False, pid, attrs)
            return
        if fill is not None or stroke is not None:
            self._paint_items(subpaths, dashed, ctm, fill, fill_paint, rule, stroke, stroke_first, pid, attrs)
        if at >= 1:
            markers()

    def _shape_stroke(self, comp: dict[str, str], subpaths: list[Subpath], ctm: np.ndarray,
                      vp: tuple[float, float], stroke_c: Any, stroke_paint: Any,
                      ) -> tuple[Stroke | None, list[Subpath] | None]:
        """A shape's Stroke (width, caps, joins, dashes) and, under a clip, its pre-dashed geometry."""
        stroke: Stroke | None = None
        dashed: list[Subpath] | None = None
        if stroke_c is None:
            return stroke, dashed
        diag = math.sqrt((vp[0] ** 2 + vp[1] ** 2) / 2.0)
        sw = self.length(comp["stroke-width"], diag, comp)
        sw = 1.0 if sw is None else sw
        width = sw * tf.scale_factor(ctm)
        if not math.isfinite(width) or width > 3e38:
            raise SvgParseError("stroke width overflows after transforms")
        if width > 0.0:
            if not tf.is_similarity(ctm) and self.clip is not None:  # else exact: _emit
                self.warn("stroke-transform", "stroke under a non-uniform transform and a clip is "
                          "drawn with width scaled by sqrt(|det|) (approximation)")
            cap = comp["stroke-linecap"].strip()
            join = comp["stroke-linejoin"].strip()
            ml = parse_number(comp["stroke-miterlimit"]) or 4.0
            stroke = Stroke(
                color=_f32(stroke_c),
                width=_f32(float(width)),
                linecap=cap if cap in ("butt", "round", "square") else "butt",  # type: ignore[arg-type]
                linejoin={"round": "round", "bevel": "bevel", "miter-clip": "miter-clip",  # type: ignore[arg-type]
                          "arcs": "arcs"}.get(join, "miter"),
                miterlimit=max(1.0, ml),
                paint=stroke_paint,
            )
            if self.clip is None:  # the renderer's stroker dashes (svgshade/raster/stroke_expand.py)
                pattern = self._dash_values(comp, diag)
                if pattern is not None:
                    k = tf.scale_factor(ctm)
                    stroke.dasharray = tuple(v * k for v in pattern[0])
                    stroke.dashoffset = pattern[1] * k
            else:
                dashed = self._dashes(comp, subpaths, diag)
        return stroke, dashed

    def _markers(self, comp: dict[str, str], subpaths: list[Subpath], ctm: np.ndarray, op: float,
                 vp: tuple[float, float], bbox: Any) -> None:
        """Instantiate marker-start / -mid / -end on the vertices of a shape, as paths.

        Shapes inside marker content take markers too, except a marker that is already being
        drawn further up (a cycle): Chromium's rule and resvg's, so one level of a self-referencing
        marker is drawn, not none and not forever."""
        verts = marker_vertices(subpaths)
        if not verts:
            return
        refs = {}
        for k in ("marker-start", "marker-mid", "marker-end"):
            v = comp[k].strip()
            m = re.match(r"url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)$", v)
            target = self.ids.get(m.group(1)) if m else None
            if target is not None and _local(target) == "marker":
                if id(target) in self.marker_stack:
                    self.warn("marker-recursive", "a marker used inside its own content is not drawn there")
                else:
                    refs[k] = target
            elif v not in ("none", ""):
                self.warn("marker-ref", f"{k} {v[:40]!r} does not reference a <marker>: ignored")
        if not refs:
            return
        diag = math.sqrt((vp[0] ** 2 + vp[1] ** 2) / 2.0)
        sw = self.length(comp["stroke-width"], diag, comp)
        sw = 1.0 if sw is None else sw
        if bbox is None:
            bbox = cubic_bbox(subpaths)
        context = {k: self._context_entry(k, comp, ctm, bbox) for k in ("fill", "stroke")}
        last = len(verts) - 1
        saved = (self.context, self.marker_stack)
        self.context = context
        try:
            for i, (x, y, angle) in enumerate(verts):
                kind = "marker-start" if i == 0 else "marker-end" if i == last else "marker-mid"
                kinds = [kind] if last > 0 else ["marker-start", "marker-end"]
                for k in kinds:
                    if k in refs:
                        if saved[1]:
                            self.nested_markers += 1
                            if self.nested_markers > MAX_NESTED_MARKERS:
                                self.warn("marker-budget", f"more than {MAX_NESTED_MARKERS} markers "
                                          "inside marker content: the rest are not drawn")
                                return
                        self.marker_stack = saved[1] + (id(refs[k]),)
                        self._draw_marker(refs[k], x, y, angle, k == "marker-start", sw, ctm, op)
        finally:
            self.context, self.marker_stack = saved

    def _draw_marker(self, marker: Element, x: float, y: float, angle: float, is_start: bool, sw: float,
                     ctm: np.ndarray, op: float) -> None:
        mcomp = self._ancestral_style(marker)
        vp0 = self.canvas.view_box[2:]
        mw = self.length(marker.get("markerWidth", "3"), vp0[0], mcomp)
        mh = self.length(marker.get("markerHeight", "3"), vp0[1], mcomp)
        if mw is None or mh is None or mw <= 0 or mh <= 0:
            return
        units = marker.get("markerUnits", "strokeWidth").strip()
        scale = 1.0 if units == "userSpaceOnUse" else sw
        orient = marker.get("orient", "0").strip()
        if orient == "auto":
            a = angle
        elif orient == "auto-start-reverse":
            a = angle + 180.0 if is_start else angle
        else:
            a = _parse_angle(orient) or 0.0
        try:
            vb = _parse_viewbox(marker.get("viewBox"))
        except SvgParseError:
            vb = None
        if vb is not None:
            m_vb = _viewport_transform(vb, mw, mh, marker.get("preserveAspectRatio"))
            mvp = (vb[2], vb[3])
        else:
            m_vb, mvp = tf.identity(), (mw, mh)
        rx = self.length(marker.get("refX", "0"), mvp[0], mcomp) or 0.0
        ry = self.length(marker.get("refY", "0"), mvp[1], mcomp) or 0.0
        ref = tf.apply(m_vb, np.array([[rx, ry]]))[0]
        base = ctm @ tf.translate(x, y) @ tf.rotate(a) @ tf.scale(scale) @ tf.translate(-ref[0], -ref[1])
        outer_clip = self.clip
        try:
            self._clip_to_viewport(marker, base, mw, mh)  # the UA sheet clips markers
            self.children(marker, mcomp, base @ m_vb, op, self.css_path(marker), mvp, (id(marker),))
        finally:
            self.clip = outer_clip

    def _specified_paint(self, el: Element, prop: str) -> str | None:
        """The paint ``prop`` that ``el`` itself declares (attribute, CSS, style), if any."""
        if not isinstance(el.tag, str):
            return None
        rules = self.sheet.matching(self.css_path(el)) if self.sheet.rules else []
        return specified(_local(el), dict(el.attrib), rules).get(prop)

    def _pattern_of(self, value: str, comp: dict[str, str]) -> tuple[Element | None, str]:
        target, v, ctx = self._pattern_ctx(value, comp)
        self._last_pattern_ctx = ctx
        return target, v

    def _pattern_ctx(self, value: str, comp: dict[str, str]) -> tuple[Element | None, str, Any]:
        """(the <pattern> a paint references, the value to resolve as a plain paint): a pattern
        paints through its tile, and the plain paint stands in for it (black, so that fill
        and stroke are made); a pattern that is being drawn paints nothing where it recurs."""
        v = value.strip()
        ctx = None
        if v.startswith("context-"):
            entry = self.context[v[8:]]
            if entry is None:
                return None, v, None
            v, ctx = entry[0], entry  # the context element's paint, in its space and box
        m = re.match(r"url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)", v)
        target = self.ids.get(m.group(1)) if m else None
        if target is None or _local(target) != "pattern":
            return None, value, None
        if id(target) in self.active_patterns:
            return None, "none", None
        return target, "black", ctx

    def _pattern_uses_bbox(self, target: Element) -> bool:
        links = patterns.chain(target, self.ids.get, _local)
        units = next((p.get("patternUnits") for p in links if p.get("patternUnits") is not None), None)
        content = next((p.get("patternContentUnits") for p in links if p.get("patternContentUnits")
                        is not None), None)
        vb = next((p.get("viewBox") for p in links if p.get("viewBox") is not None), None)
        return (units or "objectBoundingBox").strip() != "userSpaceOnUse" or (
            vb is None and (content or "").strip() == "objectBoundingBox")

    @staticmethod
    def _fallback(value: str) -> str:
        """The fallback of ``url(#x) fallback`` (an objectBoundingBox paint on a shape without
        area uses it, as resvg and Chromium do), else none."""
        m = re.match(r"url\([^)]*\)\s*(.*)$", value.strip())
        fb = m.group(1).strip() if m else ""
        return fb if fb and parse_color(fb) is not None else "none"

    def _pattern_paint(self, target: Element, geom: list[Subpath], ctm: np.ndarray, rule: FillRule,
                       stroke: Stroke | None, opacity: float, vp: tuple[float, float],
                       fill_geom: list[Subpath] | None = None, pctx: Any = None,
                       attrs: dict[str, str] | None = None) -> None:
        """Paint pattern ``target`` over the fill region of ``geom`` (or its stroke) as resvg does:
        the tile's content walked once into a ``PatternTile``, repeated as an image layer seen
        through the painted shape itself (exact coverage, the element's clip included).
        ``pctx`` is the context element (context-fill / context-stroke) whose space and box the
        pattern uses."""
        bbox = cubic_bbox(fill_geom if fill_geom is not None else geom)
        space = ctm
        if pctx is not None and pctx[3] is not None:
            space, bbox = pctx[2], pctx[3]
        t = patterns.resolve(
            target, lookup=self.ids.get, local=_local, bbox=bbox, viewport=vp,
            has_children=lambda p: any(self._is_svg(k) for k in p), parse_viewbox=_parse_viewbox,
            viewport_transform=_viewport_transform)
        if t is None or not geom:
            return
        to_root = space @ t.to_user
        scale = patterns.tile_scale(to_root)
        if scale is None:
            return
        ux, uy = scale
        white = (1.0, 1.0, 1.0, 1.0)
        mattrs = dict(attrs or {})
        if stroke is None:
            shape = self._collect(lambda: self._paint_items(geom, None, ctm, white, None, rule, None, False,
                                                            mattrs.get("id"), mattrs))
        else:
            wstroke = dataclasses.replace(stroke, color=_f32(white), paint=None)
            shape = self._collect(lambda: self._paint_items(geom, None, ctm, None, None, rule, wstroke, False,
                                                            mattrs.get("id"), mattrs))
        bounds = _paths_bounds(shape)
        if bounds is None:
            return
        pcomp = self._ancestral_style(t.content_el)
        self.active_patterns.add(id(target))
        saved_context = self.context
        self.context = {"fill": None, "stroke": None}
        try:
            paths, layers, imgs = self.walk_apart(
                lambda: self.children(t.content_el, pcomp, tf.scale(ux, uy) @ t.content, 1.0,
                                      self.css_path(t.content_el), t.content_vp, (id(target),)))
        finally:
            self.context = saved_context
            self.active_patterns.discard(id(target))
        if not paths and not imgs:
            return
        x, y, w, h = t.rect
        tile = PatternTile(paths, layers, imgs, (w * ux, h * uy), bounds, shape)
        to_user = to_root @ tf.translate(x, y) @ tf.scale(1.0 / ux, 1.0 / uy)
        self.images.append(ImageLayer(None, tf.to_abcdef(to_user), opacity, len(self.paths), mattrs.get("id"),
                                      tile=tile))

    def _collect(self, draw: Any) -> list[Path]:
        """The paths ``draw()`` emits (under the current clip), apart from the scene's lists."""
        saved = (self.paths, self.images, self.layers)
        self.paths, self.images, self.layers = [], [], []
        try:
            draw()
            return self.paths
        finally:
            self.paths, self.images, self.layers = saved

    def image(self, el: Element, comp: dict[str, str], ctm: np.ndarray, op: float,
              vp: tuple[float, float]) -> None:
        """``<image>``: SVG content is drawn as nested vector content; raster content goes to
        ``scene.images`` (drawn by svgshade/raster/image_layer.py)."""
        if comp["visibility"] in ("hidden", "collapse"):
            return
        href = _href(el)
        if not href or not href.strip():
            return
        try:
            src = images.read(href, base=self.base, resources=self.resources)
        except images.ImageSourceError as exc:
            self.warn("image-source", f"<image> skipped: {exc}")
            return
        x = self.length(el.get("x"), vp[0], comp) or 0.0
        y = self.length(el.get("y"), vp[1], comp) or 0.0
        w = self.length(el.get("width"), vp[0], comp)
        h = self.length(el.get("height"), vp[1], comp)
        par = el.get("preserveAspectRatio")
        if src.is_svg:
            key = str(src.path) if src.path is not None else ""
            if self.depth >= 4 or (key and key in self.images_open):
                self.warn("image-recursive",
                          "<image> of an SVG that includes itself (or nested too deep) skipped")
                return
            try:
                root = _parse_xml(_read_source(src.data))
                sub = _Loader(root, self.resources, src.path.parent if src.path is not None else self.base,
                              self.depth + 1, self.images_open + ((key,) if key else ()))
                vb, scomp = sub.setup()
            except SvgParseError as exc:
                self.warn("image-svg", f"<image> of a bad SVG skipped: {exc}")
                return
            iw, ih = sub.canvas.width, sub.canvas.height
        else:
            try:
                pixels = images.decode_raster(src.data)
            except images.ImageSourceError as exc:
                self.warn("image-source", f"<image> skipped: {exc}")
                return
            ih, iw = float(pixels.shape[0]), float(pixels.shape[1])
        if w is None and h is None:
            w, h = iw, ih
        elif w is None:
            w = h * iw / ih  # type: ignore[operator]
        elif h is None:
            h = w * ih / iw
        assert w is not None and h is not None
        if w <= 0 or h <= 0:
            return
        at = ctm @ tf.translate(x, y)
        if src.is_svg:
            sub.warn = self.warn  # type: ignore[method-assign]
            sub.clip = self.clip
            # the UA sheet: image { overflow: hidden } -- clip to the image's viewport
            saved = self.clip
            self._clip_to_viewport(el, at, w, h)
            sub.clip, self.clip = self.clip, saved
            if scomp["display"] == "none":
                return
            m = at @ _viewport_transform(sub.canvas.view_box, w, h, par)
            start, istart = len(self.paths), len(self.images)
            sub.walk(m @ sub.local_transform(root, scomp, (vb[2], vb[3])), op, vb, scomp)
            self.paths.extend(sub.paths)
            for layer in sub.images:
                layer.index += start
            self.images.extend(sub.images)
            for la in sub.done_layers():
                la.start, la.stop = la.start + start, la.stop + start
                la.image_start, la.image_stop = la.image_start + istart, la.image_stop + istart
                self.layers.append(la)
            return
        v = _viewport_transform((0.0, 0.0, iw, ih), w, h, par)
        vp_px = (-v[0, 2] / v[0, 0], -v[1, 2] / v[1, 1], w / v[0, 0], h / v[1, 1])  # viewport, image px
        n, k = len(self.paths), len(self.images)
        if self.clip is not None:  # under a clip-path: seen through the clip region, an alpha mask
            subs, evenodd = clipping.from_skia(self.clip)
            if not subs:
                return
            rule: FillRule = "evenodd" if evenodd else "nonzero"
            region, _, _ = self.walk_apart(lambda: self._emit(subs, tf.identity(), (1.0, 1.0, 1.0, 1.0),
                                                              None, rule, None, None, {}))
            self.layers.append(Layer(n, n, k, k + 1, mask=Mask(paths=region, kind="alpha")))
        self.images.append(ImageLayer(pixels, tf.to_abcdef(at @ v), op, n, el.get("id"),
                                      comp.get("image-rendering", "auto"), vp_px))

    def _clip_to_viewport(self, el: Element, ctm: np.ndarray, w: float, h: float) -> None:
        """Intersect the current clip with the viewport rectangle (0, 0, w, h) under ``ctm``,
        unless ``overflow`` (attribute or style; default hidden for viewports) is visible/auto."""
        overflow = el.get("overflow") or ""
        for name, value, _imp in parse_declarations(el.get("style", "")):
            if name == "overflow":
                overflow = value
        if overflow.strip() == "inherit":
            parent = self.parent.get(id(el))
            overflow = self._ancestral_style(parent)["overflow"] if parent is not None else "visible"
        if overflow.strip() in ("visible", "auto"):
            return
        if not clipping.available():
            self.warn("viewport-clip", "clipping to <symbol>/<marker> viewports needs skia-pathops")
            return
        rect = [(tf.apply(ctm, rect_subpath(0.0, 0.0, w, h, 0.0, 0.0)[0]), True)]
        region = clipping.to_skia(rect, False)
        self.clip = region if self.clip is None else clipping.intersect(self.clip, region)

    def _ancestral_style(self, el: Element) -> dict[str, str]:
        """The computed style of ``el`` with its document ancestors (markers inherit from where
        they are defined, not from the shape that references them)."""
        chain = [el]
        while id(chain[-1]) in self.parent:
            chain.append(self.parent[id(chain[-1])])
        comp: dict[str, str] | None = None
        for e in reversed(chain):
            comp = self.style(e, self.css_path(e), comp)
        assert comp is not None
        return comp

    def _paint_items(self, subpaths: list[Subpath], dashed: list[Subpath] | None, ctm: np.ndarray,
                     fill: RGBA | None, fill_paint: Any, rule: FillRule, stroke: Stroke | None,
                     stroke_first: bool, pid: str | None, attrs: dict[str, str]) -> None:
        """Emit an element's fill and stroke (one path, or two where one cannot hold them)."""
        if self.clip is not None:
            try:
                self._emit_clipped(subpaths, dashed, ctm, fill, fill_paint, rule, stroke, stroke_first, pid,
                                   attrs)
                return
            except clipping.ClipError:
                self.warn("clip-path-failed", "a clip-path intersection failed: drawn unclipped")
        if fill is not None and stroke is not None and (dashed is not None or stroke_first):
            # Two paths: the fill with the element's id, and a stroke-only path (dash pieces when
            # dashed) drawn after it, or before it for paint-order="stroke".
            stroke_id = None if pid is None else f"{pid}-stroke"
            stroke_attrs = dict(attrs)
            if stroke_id is not None:
                stroke_attrs["id"] = stroke_id
            geom = subpaths if dashed is None else dashed
            if stroke_first and geom:
                self._emit(geom, ctm, None, None, rule, stroke, stroke_id, stroke_attrs)
            self._emit(subpaths, ctm, fill, fill_paint, rule, None, pid, attrs)
            if not stroke_first and geom:
                self._emit(geom, ctm, None, None, rule, stroke, stroke_id, stroke_attrs)
            return
        if dashed is not None and stroke is not None:
            if dashed:
                self._emit(dashed, ctm, None, None, rule, stroke, pid, attrs)
            return
        self._emit(subpaths, ctm, fill, fill_paint, rule, stroke, pid, attrs)

    def _emit_clipped(self, subpaths: list[Subpath], dashed: list[Subpath] | None, ctm: np.ndarray,
                      fill: RGBA | None, fill_paint: Any, rule: FillRule, stroke: Stroke | None,
                      stroke_first: bool, pid: str | None, attrs: dict[str, str]) -> None:
        """Emit the visible part of a clipped element: fill ∩ clip and stroke outline ∩ clip."""
        eye = tf.identity()
        jobs: list[tuple[str, Any]] = []
        if fill is not None:
            region = clipping.to_skia([(tf.apply(ctm, p), c) for p, c in subpaths], rule == "evenodd")
            jobs.append(("fill", clipping.intersect(region, self.clip)))
        if stroke is not None:
            geom = subpaths if dashed is None else dashed
            if geom:
                root = [(tf.apply(ctm, p), c) for p, c in geom]
                outline = clipping.stroke_outline(root, float(stroke.width), stroke.linecap, stroke.linejoin,
                                                  stroke.miterlimit)
                jobs.append(("stroke", clipping.intersect(outline, self.clip)))
        done = [(kind, *clipping.from_skia(region)) for kind, region in jobs]
        done = [d for d in done if d[1]]
        has_fill = any(kind == "fill" for kind, _, _ in done)
        if stroke_first:
            done.reverse()
        for kind, subs, evenodd in done:
            r: FillRule = "evenodd" if evenodd else "nonzero"
            if kind == "fill":
                self._emit(subs, eye, fill, fill_paint, r, None, pid, attrs)
            else:
                assert stroke is not None
                sid = f"{pid}-stroke" if has_fill and pid is not None else pid
                sattrs = dict(attrs)
                if sid is not None:
                    sattrs["id"] = sid
                color = tuple(float(v) for v in stroke.color)
                self._emit(subs, eye, color, stroke.paint, r, None, sid, sattrs)  # type: ignore[arg-type]

    def _emit(self, subpaths: list[Subpath], ctm: np.ndarray, fill: RGBA | None, fill_paint: Any,
              rule: FillRule, stroke: Stroke | None, pid: str | None, attrs: dict[str, str]) -> None:
        pts = np.concatenate([tf.apply(ctm, p) for p, _ in subpaths], axis=0)
        with np.errstate(over="ignore"):
            finite = np.isfinite(pts.astype(np.float32)).all()
        if not finite:
            raise SvgParseError("coordinates overflow (beyond float32) after transforms")
        if stroke is not None and not tf.is_similarity(ctm):
            lin = ctm[:2, :2] / tf.scale_factor(ctm)  # the stroker draws widths under it (contract)
            attrs = {**attrs, STROKE_TRANSFORM_ATTR: " ".join(repr(float(v)) for v in
                                                            (lin[0, 0], lin[1, 0], lin[0, 1], lin[1, 1]))}
        self.paths.append(Path(
            points=_f32(pts),
            segments=[(p.shape[0] - (0 if c else 1)) // 3 for p, c in subpaths],
            closed=[c for _, c in subpaths],
            fill=None if fill is None else _f32(fill),
            fill_rule=rule,
            fill_paint=fill_paint if fill is not None else None,
            stroke=stroke,
            id=pid,
            attrs=attrs,
        ))

    def _dash_values(self, comp: dict[str, str], diag: float) -> tuple[list[float], float] | None:
        """``stroke-dasharray`` lengths and ``stroke-dashoffset``, or None for a solid stroke."""
        text = comp["stroke-dasharray"].strip()
        if text in ("none", ""):
            return None
        vals = [self.length(t, diag, comp) for t in re.split(r"[\s,]+", text) if t]
        if not vals or any(v is None or v < 0 for v in vals) or sum(v or 0.0 for v in vals) <= 0.0:
            return None  # invalid or all-zero lists draw solid (SVG)
        offset = self.length(comp["stroke-dashoffset"], diag, comp) or 0.0
        return [float(v or 0.0) for v in vals], float(offset)

    def _dashes(self, comp: dict[str, str], subpaths: list[Subpath], diag: float) -> list[Subpath] | None:
        """The dash pieces for ``stroke-dasharray``, or None for a solid stroke."""
        pattern = self._dash_values(comp, diag)
        if pattern is None:
            return None
        out = dash_subpaths(subpaths, pattern[0], pattern[1])
        if out is None:
            self.warn("dash-count", "stroke-dasharray makes too many dashes: drawn solid")
        return out


def _paths_bounds(paths: list[Path]) -> tuple[float, float, float, float] | None:
    """Root-space bounds (x0, y0, x1, y1) of what ``paths`` can cover: control points, grown
    by a stroke's reach (half its width times the miter limit, doubled for safety)."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for p in paths:
        pts = np.asarray(p.points.tolist() if hasattr(p.points, "tolist") else p.points, np.float64)
        if pts.size == 0:
            continue
        grow = 0.0
        if p.stroke is not None:
            grow = float(p.stroke.width) * max(float(p.stroke.miterlimit), 2.0)
        lo = np.minimum(lo, pts.min(0) - grow)
        hi = np.maximum(hi, pts.max(0) + grow)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (hi <= lo).any():
        return None
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


_NUMPY_ARRAYS: contextvars.ContextVar[bool] = contextvars.ContextVar("svgshade_numpy_arrays", default=False)


def _f32(values: Any) -> Any:
    """A float32 torch tensor (the differentiable Scene), or a numpy array for a render-only load
    (``load_svg(..., tensors=False)``), so that ``svgshade render`` never imports torch."""
    if _NUMPY_ARRAYS.get():
        return np.asarray(values, dtype=np.float32)
    import torch

    return torch.tensor(values, dtype=torch.float32)


def load_svg(src: str | os.PathLike[str] | bytes, *,
             resources: str | os.PathLike[str] | None = None, tensors: bool = True) -> Scene:
    """Load an SVG (a path, SVG text starting with '<', or bytes) into a Scene.

    Unsupported features are skipped with one :class:`SvgUnsupportedWarning` per kind, also
    listed in ``scene.warnings``. Malformed or unsafe input raises SvgParseError. ``<image>``
    files are read only inside the folder ``resources`` (relative hrefs resolved against the
    SVG file's folder); without it only ``data:`` URIs are used. ``tensors=False`` gives a
    render-only Scene of numpy float32 arrays (for ``svgshade.raster.forward``; no torch import).
    """
    if isinstance(src, FsPath):
        src = os.fspath(src)
    base = None
    if isinstance(src, str) and not src.lstrip("\ufeff \t\r\n").startswith("<"):
        base = FsPath(os.path.abspath(src)).parent
    root = _parse_xml(_read_source(src))
    res = FsPath(resources) if resources is not None else None
    if res is not None and not res.is_dir():
        raise SvgParseError(f"resources folder {os.fspath(res)!r} does not exist")
    token = _NUMPY_ARRAYS.set(not tensors)
    try:
        with np.errstate(all="ignore"):  # absurd numbers end in a finiteness check, not a numpy warning
            return _Loader(root, res, base).run()
    finally:
        _NUMPY_ARRAYS.reset(token)
