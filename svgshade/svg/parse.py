"""``load_svg``: a safe XML parse, then one walk over the tree that bakes everything into a Scene.

Safety: defusedxml with entity declarations and external references forbidden (a DTD without
entities, as old Inkscape files have, is allowed); no file or network is ever read through
``href`` (only ``#id`` references inside the document are followed, anything else is an error);
``<use>`` expansion is cycle-checked and capped in size.

Group ``opacity`` is folded into the alpha of every child's fill and stroke. That is exact for a
group whose children do not overlap; where they overlap the result is darker than SVG's
"render the group to a layer, then fade the layer" (a documented approximation).
"""

from __future__ import annotations

import gzip
import math
import os
import re
import warnings
from pathlib import Path as FsPath
from typing import Any
from xml.etree.ElementTree import Element, ParseError

import defusedxml
import defusedxml.ElementTree as SafeET
import numpy as np
import torch

from ..errors import SvgParseError
from ..scene import Canvas, FillRule, Path, Scene, Stroke
from . import clip as clipping
from . import gradient as grad
from . import transform as tf
from .color import RGBA, parse_color
from .shapes import Subpath, cubic_bbox, dash_subpaths, element_subpaths, rect_subpath
from .style import StyleSheet, compute, parse_declarations, parse_length, parse_number, specified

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
UNSUPPORTED = ("text", "image", "foreignObject", "video", "audio", "canvas", "iframe",
               "animate", "animateMotion", "animateTransform", "set", "textPath", "tref")

MAX_ELEMENTS = 100_000  # cap on element instances after <use> expansion (a bomb errs, not hangs)
MAX_BYTES = 64 << 20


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


def _href(el: Element) -> str | None:
    return el.get(f"{{{XLINK_NS}}}href") or el.get("href")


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
        try:
            with gzip.GzipFile(fileobj=__import__("io").BytesIO(data)) as gz:
                data = gz.read(MAX_BYTES + 1)
        except (OSError, EOFError) as exc:
            raise SvgParseError(f"bad gzip data: {exc}") from None
    if len(data) > MAX_BYTES:
        raise SvgParseError(f"SVG larger than {MAX_BYTES >> 20} MiB")
    return data


def _parse_xml(data: bytes) -> Element:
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
    s = v.strip()
    return s == "none" or s.startswith("url(") or parse_color(s) is not None


class _Loader:
    def __init__(self, root: Element) -> None:
        self.root = root
        self.svg_ns = _ns(root)
        self.ids: dict[str, Element] = {}
        self.parent: dict[int, Element] = {}
        self.warned: set[str] = set()
        self.messages: list[str] = []
        self.paths: list[Path] = []
        self.visits = 0
        self.clip: Any = None  # current clip region (pathops.Path, root user space) or None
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
        if h.startswith("data:") and _local(el) in ("image", "feImage"):
            return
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
        for k in ("fill", "stroke"):  # an invalid paint is an ignored declaration (CSS)
            if not _is_paint(comp[k]):
                comp[k] = parent[k] if parent is not None else ("black" if k == "fill" else "none")
        return comp

    def color_of(self, comp: dict[str, str]) -> RGBA:
        c = parse_color(comp.get("color", "black"), None)
        return c if c is not None else (0.0, 0.0, 0.0, 1.0)

    # -- the walk --------------------------------------------------------------------------
    def run(self) -> Scene:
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
        if w <= 0 or h <= 0:
            raise SvgParseError(f"SVG has an empty size {w} x {h}")
        if vb is None:
            vb = (0.0, 0.0, w, h)
        view_box = self._effective_viewbox(vb, w, h, root.get("preserveAspectRatio"))
        self.canvas = Canvas(float(w), float(h), view_box)
        comp = self.style(root, self.css_path(root), None)
        if comp["display"] == "none":
            return Scene(self.canvas, [], self.messages)
        self.children(root, comp, tf.parse_transform(root.get("transform")), self._opacity(comp, 1.0),
                      [(_local(root), dict(root.attrib))], (vb[2], vb[3]), ())
        return Scene(self.canvas, self.paths, self.messages)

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
        if tag not in SHAPES and tag not in CONTAINERS and tag != "use":
            self.warn("element:" + tag, f"unknown element <{tag}> skipped")
            return
        comp = self.style(el, path, parent)
        if comp["display"] == "none":
            return
        for prop in ("mask", "filter"):
            if comp[prop].strip() not in ("none", ""):
                self.warn(prop, f"{prop} is not supported: drawn without it")
        if comp["mix-blend-mode"].strip() not in ("normal", ""):
            self.warn("mix-blend-mode", "mix-blend-mode is not supported: drawn with normal blending")
        op = self._opacity(comp, op)
        ctm = ctm @ tf.parse_transform(el.get("transform"))
        outer_clip = self.clip
        if comp["clip-path"].strip() not in ("none", ""):
            region = self._clip_region(comp["clip-path"].strip(), ctm, vp)
            if region is not None:
                self.clip = region if outer_clip is None else clipping.intersect(outer_clip, region)
        try:
            self._dispatch(el, tag, comp, ctm, op, path, vp, uses, use_el)
        finally:
            self.clip = outer_clip

    def _dispatch(self, el: Element, tag: str, comp: dict[str, str], ctm: np.ndarray, op: float,
                  path: list[tuple[str, dict[str, str]]], vp: tuple[float, float],
                  uses: tuple[int, ...], use_el: Element | None) -> None:
        if tag == "use":
            self.use(el, comp, ctm, op, vp, uses)
        elif tag == "svg":
            x = parse_length(el.get("x"), vp[0]) or 0.0
            y = parse_length(el.get("y"), vp[1]) or 0.0
            w = parse_length(el.get("width", "100%"), vp[0])
            h = parse_length(el.get("height", "100%"), vp[1])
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

    def _clip_region(self, ref: str, ctm: np.ndarray, vp: tuple[float, float], depth: int = 0) -> Any:
        """The clip region of ``clip-path: url(#id)`` in root user space, or None (warned)."""
        m = re.match(r"url\(\s*['\"]?#([^'\")]+)['\"]?\s*\)$", ref)
        target = self.ids.get(m.group(1)) if m else None
        if target is None or _local(target) != "clipPath":
            self.warn("clip-path-ref", f"clip-path {ref[:40]!r} does not reference a <clipPath>: ignored")
            return None
        if not clipping.available():
            self.warn("clip-path", "clip-path is not supported without skia-pathops: drawn without it")
            return None
        if target.get("clipPathUnits", "userSpaceOnUse").strip() == "objectBoundingBox":
            self.warn("clip-path-units", "clipPathUnits=objectBoundingBox is not supported: drawn unclipped")
            return None
        m2 = ctm @ tf.parse_transform(target.get("transform"))
        comp = self.style(target, self.css_path(target), None)
        shapes: list[Any] = []
        for kid in target:
            if self._is_svg(kid):
                self._clip_shape(kid, comp, m2, vp, shapes, ())
        region = clipping.union(shapes)
        inner = comp["clip-path"].strip()
        if inner not in ("none", "") and depth < 8:
            nested = self._clip_region(inner, ctm, vp, depth + 1)
            if nested is not None:
                region = clipping.intersect(region, nested)
        return region

    def _clip_shape(self, el: Element, parent: dict[str, str], ctm: np.ndarray, vp: tuple[float, float],
                    out: list[Any], uses: tuple[int, ...]) -> None:
        tag = _local(el)
        comp = self.style(el, self.css_path(el), parent)
        if comp["display"] == "none":
            return
        m = ctm @ tf.parse_transform(el.get("transform"))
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
            if comp["clip-path"].strip() not in ("none", ""):
                self.warn("clip-path-child", "clip-path on a clipPath child is not supported: ignored")
            subs = element_subpaths(tag, dict(el.attrib), vp[0], vp[1])
            if subs:
                root = [(tf.apply(m, p), c) for p, c in subs]
                out.append(clipping.to_skia(root, comp["clip-rule"].strip() == "evenodd"))
        elif tag in UNSUPPORTED:
            self.warn(tag, f"<{tag}> is not supported: skipped")

    def use(self, el: Element, comp: dict[str, str], ctm: np.ndarray, op: float,
            vp: tuple[float, float], uses: tuple[int, ...]) -> None:
        href = _href(el)
        if not href:
            return
        target = self.ids.get(href.strip()[1:])
        if target is None:
            self.warn("missing-reference", f"<use> of a missing element {href.strip()[:40]!r} skipped")
            return
        if id(target) in uses or len(uses) > 32 or target is el:
            raise SvgParseError(f"<use> cycle through {href.strip()[:40]!r}")
        x = parse_length(el.get("x"), vp[0]) or 0.0
        y = parse_length(el.get("y"), vp[1]) or 0.0
        ctm = ctm @ tf.translate(x, y)
        uses = uses + (id(target),)
        tpath = self.css_path(target)
        if _local(target) == "symbol":
            tcomp = self.style(target, tpath, comp)
            if tcomp["display"] == "none":
                return
            op = self._opacity(tcomp, op)
            w = parse_length(el.get("width", "100%"), vp[0])
            h = parse_length(el.get("height", "100%"), vp[1])
            vb = _parse_viewbox(target.get("viewBox"))
            if w is None or h is None or w <= 0 or h <= 0:
                return
            ctm = ctm @ tf.parse_transform(target.get("transform"))
            if vb is not None:
                ctm = ctm @ _viewport_transform(vb, w, h, target.get("preserveAspectRatio"))
                vp = (vb[2], vb[3])
            self.children(target, tcomp, ctm, op, tpath, vp, uses)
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
        comp = self.style(stop, self.css_path(stop), None)
        c = parse_color(comp["stop-color"], self.color_of(comp)) or (0.0, 0.0, 0.0, 1.0)
        so = parse_number(comp["stop-opacity"], percent_ok=True)
        so = 1.0 if so is None else min(max(so, 0.0), 1.0)
        return (c[0], c[1], c[2], c[3] * so)

    def shape(self, el: Element, tag: str, comp: dict[str, str], ctm: np.ndarray, op: float,
              vp: tuple[float, float], use_el: Element | None) -> None:
        if comp["visibility"] in ("hidden", "collapse"):
            return
        subpaths = element_subpaths(tag, dict(el.attrib), vp[0], vp[1])
        if not subpaths:
            return
        bbox = cubic_bbox(subpaths) if "url(" in comp["fill"] + comp["stroke"] else None

        def opacity(name: str) -> float:
            v = parse_number(comp[name], percent_ok=True)
            return op * (1.0 if v is None else min(max(v, 0.0), 1.0))

        fill, fill_paint = self._paint(comp["fill"], comp, opacity("fill-opacity"), bbox, ctm, vp)
        stroke_c, stroke_paint = self._paint(comp["stroke"], comp, opacity("stroke-opacity"), bbox, ctm, vp)
        stroke: Stroke | None = None
        dashed: list[Subpath] | None = None
        if stroke_c is not None:
            diag = math.sqrt((vp[0] ** 2 + vp[1] ** 2) / 2.0)
            sw = parse_length(comp["stroke-width"], diag)
            sw = 1.0 if sw is None else sw
            width = sw * tf.scale_factor(ctm)
            if not math.isfinite(width) or width > 3e38:
                raise SvgParseError("stroke width overflows after transforms")
            if width > 0.0:
                if not tf.is_similarity(ctm):
                    self.warn("stroke-transform", "stroke under a non-uniform transform is drawn with "
                              "width scaled by sqrt(|det|) (approximation)")
                cap = comp["stroke-linecap"].strip()
                join = comp["stroke-linejoin"].strip()
                ml = parse_number(comp["stroke-miterlimit"]) or 4.0
                stroke = Stroke(
                    color=torch.tensor(stroke_c, dtype=torch.float32),
                    width=torch.tensor(float(width), dtype=torch.float32),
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
                if tag in ("path", "line", "polyline", "polygon") and any(
                    comp[k].strip() not in ("none", "") for k in ("marker-start", "marker-mid", "marker-end")
                ):
                    self.warn("marker", "markers are not supported: skipped")
        if fill is None and stroke is None:
            return
        attrs = _plain_attrs(el)
        pid = attrs.get("id")
        if use_el is not None:
            uid = use_el.get("id")
            if uid is not None:
                pid = uid
                attrs["id"] = uid
        rule: FillRule = "evenodd" if comp["fill-rule"].strip() == "evenodd" else "nonzero"
        order = [t for t in comp["paint-order"].split() if t in ("fill", "stroke")]
        stroke_first = bool(order) and order[0] == "stroke"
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
        self.paths.append(Path(
            points=torch.tensor(pts, dtype=torch.float32),
            segments=[(p.shape[0] - (0 if c else 1)) // 3 for p, c in subpaths],
            closed=[c for _, c in subpaths],
            fill=None if fill is None else torch.tensor(fill, dtype=torch.float32),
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
        vals = [parse_length(t, diag) for t in re.split(r"[\s,]+", text) if t]
        if not vals or any(v is None or v < 0 for v in vals) or sum(v or 0.0 for v in vals) <= 0.0:
            return None  # invalid or all-zero lists draw solid (SVG)
        offset = parse_length(comp["stroke-dashoffset"], diag) or 0.0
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


def load_svg(src: str | os.PathLike[str] | bytes) -> Scene:
    """Load an SVG (a path, SVG text starting with '<', or bytes) into a Scene.

    Unsupported features are skipped with one :class:`SvgUnsupportedWarning` per kind, also
    listed in ``scene.warnings``. Malformed or unsafe input raises SvgParseError.
    """
    if isinstance(src, FsPath):
        src = os.fspath(src)
    root = _parse_xml(_read_source(src))
    with np.errstate(all="ignore"):  # absurd numbers end in a finiteness check, not a numpy warning
        return _Loader(root).run()
