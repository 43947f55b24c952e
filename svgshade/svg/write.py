"""``save_svg``: a Scene back to a clean, flat SVG (one ``<path>`` per Path, in layer order).

Everything is baked: no transforms, no groups, no style sheets; gradients go into ``<defs>`` in
user space. Numbers are rounded to about 1e-6 of the canvas size (so that ``load_svg`` gives the
points back within 1e-5 of the canvas) and trailing zeros are dropped. Colours are ``#rrggbb``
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
from ..scene import Gradient, Path, Scene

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

    def paint_attrs(self, prop: str, color: torch.Tensor, paint: Gradient | None) -> list[str]:
        """``fill``/``stroke`` and its opacity: a gradient reference or the solid colour."""
        import torch

        c = color.detach().to(torch.float64).cpu().tolist()
        out = [f'{prop}="url(#{self.gradient(paint)})"' if paint is not None else f'{prop}="{_color(c)}"']
        al = _alpha(c[3])
        if al is not None:
            out.append(f'{prop}-opacity="{al}"')
        return out

    def gradient(self, g: Gradient) -> str:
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

    def path(self, p: Path) -> str:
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
            a += self.paint_attrs("fill", p.fill, p.fill_paint)
        if p.fill_rule == "evenodd":  # kept even without a fill: the rule is part of the Path
            a.append('fill-rule="evenodd"')
        st = p.stroke
        if st is not None:
            a += self.paint_attrs("stroke", st.color, st.paint)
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

    def run(self) -> str:
        c = self.scene.canvas
        body = [self.path(p) for p in self.scene.paths]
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
