"""``save_svg``: a Scene back to a clean, flat SVG (one ``<path>`` per Path, in layer order).

Everything is baked: no transforms, no style sheets; gradients go into ``<defs>`` in user
space. The only groups are the Scene's layers: ``<g opacity style="mix-blend-mode; isolation"
mask>`` around their paths, masks as ``<mask>`` in root user space. A pattern paint (a tile
image seen through the shape it paints) is written back as that shape with
``fill="url(#pattern)"`` (or ``stroke``), the tile's content in a ``<pattern>``; a raster image
as ``<image>`` with a PNG ``data:`` URI. Numbers are rounded to
about 1e-6 of the canvas size (so that ``load_svg`` gives the points back within 1e-5 of the
canvas) and trailing zeros are dropped. Colours are ``#rrggbb``
when they are exact 8-bit values and ``rgb(%)`` with enough digits otherwise.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

if TYPE_CHECKING:
    import torch

from ..errors import InputError
from ..fileio import atomic_write_text
from ..raster.composite import LayerNode, layer_tree
from ..scene import Gradient, ImageLayer, Layer, Mask, Path, PatternTile, Scene

_KEEP_PREFIXES = ("data-", "aria-")
_KEEP = ("class", "role")


def _fmt(v: float, decimals: int) -> str:
    if not math.isfinite(v):
        raise InputError(f"cannot write a non-finite number ({v}) to SVG")
    s = f"{v:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    if s in ("-0", ""):
        s = "0"
    return s


def _color(rgb: list[float]) -> str:
    vals = [min(max(float(c), 0.0), 1.0) for c in rgb[:3]]
    if all(abs(c * 255.0 - round(c * 255.0)) < 1e-4 for c in vals):
        return "#" + "".join(f"{int(round(c * 255.0)):02x}" for c in vals)
    return "rgb(" + ",".join(_fmt(c * 100.0, 5) + "%" for c in vals) + ")"


def _alpha(a: float) -> str | None:
    a = min(max(float(a), 0.0), 1.0)
    return None if a >= 1.0 - 1e-9 else _fmt(a, 7)


class _Writer:
    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        c = scene.canvas
        scale = max(abs(c.view_box[2]), abs(c.view_box[3]), 1e-9)
        self.dec = max(0, math.ceil(-math.log10(scale * 2e-6)))
        self.defs: list[str] = []
        self.grad_ids: dict[tuple, str] = {}
        self.used_ids = {p.id for p in scene.paths if p.id}

    def n(self, v: float) -> str:
        return _fmt(float(v), self.dec)

    def path_d(self, p: Path) -> str:
        import torch

        pts = p.points.detach().to(torch.float64).cpu().tolist()
        out: list[str] = []
        for off, nseg, closed in zip(p.subpath_offsets(), p.segments, p.closed, strict=True):
            count = 3 * nseg + (0 if closed else 1)
            sub = pts[off : off + count]
            if not sub:
                continue
            out.append(f"M{self.n(sub[0][0])} {self.n(sub[0][1])}")
            for j in range(nseg):
                q = [sub[3 * j + 1], sub[3 * j + 2], sub[(3 * j + 3) % count]]
                out.append("C" + " ".join(f"{self.n(x)} {self.n(y)}" for x, y in q))
            if closed:
                out.append("Z")
        return "".join(out)

    def paint_attrs(self, prop: str, color: torch.Tensor, paint: Gradient | None,
                    pattern: tuple[str, float] | None = None) -> list[str]:
        """``fill``/``stroke`` and its opacity: a gradient reference or the solid colour (or a
        ``pattern`` (id, opacity) in place of both)."""
        import torch

        if pattern is not None:
            out = [f'{prop}="url(#{pattern[0]})"']
            al = _alpha(pattern[1])
            if al is not None:
                out.append(f'{prop}-opacity="{al}"')
            return out
        c = color.detach().to(torch.float64).cpu().tolist()
        out = [f'{prop}="url(#{self.gradient(paint)})"' if paint is not None else f'{prop}="{_color(c)}"']
        al = _alpha(c[3])
        if al is not None:
            out.append(f'{prop}-opacity="{al}"')
        return out

    def gradient(self, g: Gradient) -> str:
        g = g.as_floats()  # a differentiable Gradient is written with its current values
        key = (g.kind, tuple(g.coords), tuple((s.offset, tuple(s.color)) for s in g.stops), g.spread,
               tuple(g.transform))
        if key in self.grad_ids:
            return self.grad_ids[key]
        gid = g.id if g.id and g.id not in self.used_ids else None
        k = len(self.grad_ids)
        while gid is None or gid in self.used_ids:
            gid = f"svgshade-gradient-{k}"
            k += 1
        self.used_ids.add(gid)
        self.grad_ids[key] = gid
        t = g.transform
        attrs = [f'id={quoteattr(gid)}', 'gradientUnits="userSpaceOnUse"']
        if tuple(t) != (1.0, 0.0, 0.0, 1.0, 0.0, 0.0):
            attrs.append('gradientTransform="matrix(' + " ".join(_fmt(v, 9) for v in t) + ')"')
        if g.spread != "pad":
            attrs.append(f'spreadMethod="{g.spread}"')
        names = ("x1", "y1", "x2", "y2") if g.kind == "linear" else ("cx", "cy", "r", "fx", "fy", "fr")
        for name, v in zip(names, g.coords, strict=False):
            attrs.append(f'{name}="{_fmt(float(v), 9)}"')
        stops = []
        for s in g.stops:
            sa = [f'offset="{_fmt(s.offset, 7)}"', f'stop-color="{_color(list(s.color))}"']
            a = _alpha(s.color[3])
            if a is not None:
                sa.append(f'stop-opacity="{a}"')
            stops.append("<stop " + " ".join(sa) + "/>")
        tag = "linearGradient" if g.kind == "linear" else "radialGradient"
        self.defs.append(f"<{tag} " + " ".join(attrs) + ">" + "".join(stops) + f"</{tag}>")
        return gid

    def path(self, p: Path, pattern: tuple[str, float] | None = None) -> str:
        a: list[str] = []
        if p.id:
            a.append(f"id={quoteattr(p.id)}")
        for k, v in p.attrs.items():
            if k in _KEEP or k.startswith(_KEEP_PREFIXES):
                a.append(f"{k}={quoteattr(str(v))}")
        a.append(f'd="{self.path_d(p)}"')
        if p.fill is None:
            a.append('fill="none"')
        else:
            a += self.paint_attrs("fill", p.fill, p.fill_paint, pattern)
        if p.fill_rule == "evenodd":  # kept even without a fill: the rule is part of the Path
            a.append('fill-rule="evenodd"')
        st = p.stroke
        if st is not None:
            a += self.paint_attrs("stroke", st.color, st.paint, pattern)
            a.append(f'stroke-width="{self.n(float(st.width.detach().cpu()))}"')
            if st.linecap != "butt":
                a.append(f'stroke-linecap="{st.linecap}"')
            if st.linejoin != "miter":
                a.append(f'stroke-linejoin="{st.linejoin}"')
            if st.miterlimit != 4.0:
                a.append(f'stroke-miterlimit="{_fmt(st.miterlimit, 6)}"')
            if st.dasharray:
                a.append('stroke-dasharray="' + " ".join(_fmt(v, 6) for v in st.dasharray) + '"')
                if st.dashoffset:
                    a.append(f'stroke-dashoffset="{_fmt(st.dashoffset, 6)}"')
        return "<path " + " ".join(a) + "/>"

    def fresh_id(self, want: str | None, stem: str) -> str:
        gid = want if want and want not in self.used_ids else None
        k = 0
        while gid is None or gid in self.used_ids:
            gid = f"svgshade-{stem}-{k}"
            k += 1
        self.used_ids.add(gid)
        return gid

    def body(self, paths: list[Path], layers: list[Layer], images: list[ImageLayer] | None = None
             ) -> list[str]:
        """Paths (and images) in paint order, each layer a ``<g>`` around its range (nested as
        the tree)."""
        ims = images or []
        return self.group(paths, ims, layer_tree(layers, len(paths), len(ims)))

    def group(self, paths: list[Path], images: list[ImageLayer], node: LayerNode) -> list[str]:
        out: list[str] = []
        at, j = node.start, node.image_start
        for kid in node.kids:
            out += self.flat(paths, images, at, kid.start, j, kid.image_start)
            inner = self.group(paths, images, kid)
            if inner:
                assert kid.layer is not None
                out.append("<g" + self.layer_attrs(kid.layer) + ">")
                out += inner
                out.append("</g>")
            at, j = kid.stop, kid.image_stop
        out += self.flat(paths, images, at, node.stop, j, node.image_stop)
        return out

    def flat(self, paths: list[Path], images: list[ImageLayer], p0: int, p1: int, j0: int, j1: int
             ) -> list[str]:
        """paths[p0:p1] with images[j0:j1] at their places (as the compositor draws them)."""
        out: list[str] = []
        for im in images[j0:j1]:
            k = min(max(int(im.index), p0), p1)
            out += [self.path(p) for p in paths[p0:k]]
            out += self.image(im)
            p0 = k
        return out + [self.path(p) for p in paths[p0:p1]]

    def pattern(self, tile: PatternTile, transform: tuple[float, ...]) -> str:
        """A ``<pattern>`` of ``tile`` (userSpaceOnUse, its transform as patternTransform) into
        ``<defs>``; its id."""
        pid = self.fresh_id(None, "pattern")
        w, h = (float(v) for v in tile.size)
        content = self.body(tile.paths, tile.layers, tile.images)
        t = "matrix(" + " ".join(_fmt(float(v), 9) for v in transform) + ")"
        self.defs.append(f'<pattern id="{pid}" patternUnits="userSpaceOnUse" width="{_fmt(w, 9)}" '
                         f'height="{_fmt(h, 9)}" patternTransform="{t}">' + "".join(content) + "</pattern>")
        return pid

    def image(self, im: ImageLayer) -> list[str]:
        """An image on its own: a pattern paint as its shape painted with a ``<pattern>`` of its
        tile, a raster as ``<image>`` (PNG data URI) under its transform and viewport."""
        if im.tile is not None:
            if not im.tile.shape:
                return []
            ref = (self.pattern(im.tile, im.transform), float(im.opacity))
            return [self.path(p, ref) for p in im.tile.shape]
        al = _alpha(float(im.opacity))
        op = f' opacity="{al}"' if al is not None else ""
        import base64
        import io

        import numpy as np
        from PIL import Image

        px = np.ascontiguousarray(np.asarray(im.pixels, np.uint8))
        buf = io.BytesIO()
        Image.fromarray(px, "RGBA").save(buf, "PNG")
        uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")
        t = "matrix(" + " ".join(_fmt(float(v), 9) for v in im.transform) + ")"
        h, w = px.shape[:2]
        attrs = f'transform="{t}" width="{w}" height="{h}" preserveAspectRatio="none"{op}'
        if im.rendering not in ("auto", ""):
            attrs += f" image-rendering={quoteattr(im.rendering)}"
        tag = f"<image {attrs} href={quoteattr(uri)}/>"
        if im.clip is None:
            return [tag]
        cid = self.fresh_id(None, "image-clip")
        cx, cy, cw, ch = (float(v) for v in im.clip)
        self.defs.append(f'<clipPath id="{cid}"><rect transform="{t}" x="{self.n(cx)}" y="{self.n(cy)}" '
                         f'width="{self.n(cw)}" height="{self.n(ch)}"/></clipPath>')
        return [f'<g clip-path="url(#{cid})">{tag}</g>']

    def layer_attrs(self, la: Layer) -> str:
        a: list[str] = []
        if la.id and la.id not in self.used_ids:  # a layer of one element shares its path's id
            self.used_ids.add(la.id)
            a.append(f"id={quoteattr(la.id)}")
        op = float(la.opacity.detach().cpu()) if hasattr(la.opacity, "detach") else float(la.opacity)
        al = _alpha(op)
        if al is not None:
            a.append(f'opacity="{al}"')
        style = []
        if la.blend != "normal":
            style.append(f"mix-blend-mode:{la.blend}")
        if la.isolate:
            style.append("isolation:isolate")
        if style:
            a.append(f'style="{"; ".join(style)}"')
        if la.mask is not None:
            a.append(f'mask="url(#{self.mask(la.mask)})"')
        return "".join(" " + x for x in a)

    def mask(self, m: Mask) -> str:
        """A ``<mask>`` in root user space (userSpaceOnUse units) into ``<defs>``; its id."""
        mid = self.fresh_id(m.id, "mask")
        attrs = [f"id={quoteattr(mid)}", 'maskUnits="userSpaceOnUse"']
        content = self.body(m.paths, m.layers, m.images)
        if m.region is not None:
            x, y, w, h = m.region
            a, b, c, d, e, f = m.transform
            if b == 0.0 and c == 0.0:  # axis-aligned: the region is a rectangle in root space
                xs = sorted((a * x + e, a * (x + w) + e))
                ys = sorted((d * y + f, d * (y + h) + f))
                attrs += [f'x="{self.n(xs[0])}"', f'y="{self.n(ys[0])}"', f'width="{self.n(xs[1] - xs[0])}"',
                          f'height="{self.n(ys[1] - ys[0])}"']
            else:  # a rotated or skewed region: a clip-path on the content does the same
                cid = self.fresh_id(None, "mask-region")
                t = "matrix(" + " ".join(_fmt(v, 9) for v in m.transform) + ")"
                rect = (f'<rect transform="{t}" x="{self.n(x)}" y="{self.n(y)}" width="{self.n(w)}" '
                        f'height="{self.n(h)}"/>')
                self.defs.append(f'<clipPath id="{cid}">{rect}</clipPath>')
                content = [f'<g clip-path="url(#{cid})">', *content, "</g>"]
                attrs += self.whole_canvas()
        else:
            attrs += self.whole_canvas()
        if m.kind == "alpha":
            attrs.append('style="mask-type:alpha"')
        if m.mask is not None:
            attrs.append(f'mask="url(#{self.mask(m.mask)})"')
        self.defs.append("<mask " + " ".join(attrs) + ">" + "".join(content) + "</mask>")
        return mid

    def whole_canvas(self) -> list[str]:
        """A region that covers everything the canvas shows (the mask region is then no clip)."""
        vx, vy, vw, vh = (float(v) for v in self.scene.canvas.view_box)
        big = 10.0 * max(abs(vw), abs(vh))
        return [f'x="{self.n(vx - big)}"', f'y="{self.n(vy - big)}"', f'width="{self.n(vw + 2 * big)}"',
                f'height="{self.n(vh + 2 * big)}"']

    def run(self) -> str:
        c = self.scene.canvas
        body = self.body(self.scene.paths, self.scene.layers, self.scene.images)
        vb = " ".join(_fmt(float(v), 9) for v in c.view_box)
        head = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{_fmt(c.width, 6)}" '
                f'height="{_fmt(c.height, 6)}" viewBox="{vb}">')
        parts = [head]
        if self.defs:
            parts.append("<defs>" + "".join(self.defs) + "</defs>")
        parts.extend(body)
        parts.append("</svg>")
        return "\n".join(parts) + "\n"


def scene_to_svg_string(scene: Scene) -> str:
    """The SVG text ``save_svg`` writes."""
    return _Writer(scene).run()


def save_svg(scene: Scene, path: str | os.PathLike[str]) -> str:
    """Write ``scene`` as SVG to ``path`` atomically (temp file + rename); returns the path."""
    text = scene_to_svg_string(scene)
    dest = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(dest))
    if not os.path.isdir(folder):
        raise InputError(f"output folder {folder!r} does not exist")
    atomic_write_text(dest, text)
    return dest
