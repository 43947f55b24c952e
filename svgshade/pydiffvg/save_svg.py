"""pydiffvg's ``save_svg``: shapes and groups back to an SVG file (written atomically)."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path as FsPath
from typing import Any

import torch

from ..errors import InputError
from . import color as _color
from . import shape as _shape


def _num(v: Any) -> str:
    return f"{float(v):.6g}"


def _rgb(c: torch.Tensor) -> str:
    c = c.detach().cpu().reshape(-1).clamp(0, 1)
    return "rgb({}, {}, {})".format(*(int(round(255 * float(v))) for v in c[:3]))


def _add_gradient(defs: ET.Element, paint: Any, gid: str) -> None:
    if isinstance(paint, _color.LinearGradient):
        el = ET.SubElement(defs, "linearGradient", id=gid, gradientUnits="userSpaceOnUse")
        b, e = paint.begin.detach().cpu().reshape(2), paint.end.detach().cpu().reshape(2)
        el.set("x1", _num(b[0])), el.set("y1", _num(b[1])), el.set("x2", _num(e[0])), el.set("y2", _num(e[1]))
    else:
        el = ET.SubElement(defs, "radialGradient", id=gid, gradientUnits="userSpaceOnUse")
        c = paint.center.detach().cpu().reshape(2)
        r = paint.radius.detach().cpu().reshape(-1).expand(2)
        el.set("r", "1")
        # a unit circle at the origin scaled to the ellipse: diffvg's radial gradients are elliptical
        el.set("cx", "0"), el.set("cy", "0")
        el.set("gradientTransform", f"matrix({_num(r[0])} 0 0 {_num(r[1])} {_num(c[0])} {_num(c[1])})")
    offs = paint.offsets.detach().cpu().reshape(-1)
    cols = paint.stop_colors.detach().cpu().reshape(-1, 4)
    for o, c in zip(offs, cols, strict=True):
        ET.SubElement(el, "stop", offset=_num(o), **{"stop-color": _rgb(c), "stop-opacity": _num(c[3])})


def _path_d(sh: _shape.Path) -> str:
    ncp = [int(v) for v in sh.num_control_points.detach().cpu().reshape(-1)]
    pts = sh.points.detach().cpu()
    n = pts.shape[0]
    out = [f"M {_num(pts[0, 0])} {_num(pts[0, 1])}"]
    at = 1
    for k in ncp:
        if k == 0:
            p = pts[at % n]
            out.append(f"L {_num(p[0])} {_num(p[1])}")
        elif k == 1:
            q, p = pts[at], pts[(at + 1) % n]
            out.append(f"Q {_num(q[0])} {_num(q[1])} {_num(p[0])} {_num(p[1])}")
        else:
            a, b, p = pts[at], pts[at + 1], pts[(at + 2) % n]
            out.append(f"C {_num(a[0])} {_num(a[1])} {_num(b[0])} {_num(b[1])} {_num(p[0])} {_num(p[1])}")
        at += k + 1
    if sh.is_closed:
        out.append("Z")
    return " ".join(out)


def _shape_element(parent: ET.Element, sh: Any) -> ET.Element:
    if isinstance(sh, _shape.Circle):
        c = sh.center.detach().cpu().reshape(2)
        return ET.SubElement(
            parent, "circle", r=_num(sh.radius.detach().reshape(())), cx=_num(c[0]), cy=_num(c[1])
        )
    if isinstance(sh, _shape.Ellipse):
        c, r = sh.center.detach().cpu().reshape(2), sh.radius.detach().cpu().reshape(2)
        return ET.SubElement(parent, "ellipse", rx=_num(r[0]), ry=_num(r[1]), cx=_num(c[0]), cy=_num(c[1]))
    if isinstance(sh, _shape.Rect):
        lo, hi = sh.p_min.detach().cpu().reshape(2), sh.p_max.detach().cpu().reshape(2)
        return ET.SubElement(
            parent,
            "rect",
            x=_num(lo[0]),
            y=_num(lo[1]),
            width=_num(hi[0] - lo[0]),
            height=_num(hi[1] - lo[1]),
        )
    if isinstance(sh, _shape.Polygon):
        pts = " ".join(f"{_num(x)} {_num(y)}" for x, y in sh.points.detach().cpu().tolist())
        return ET.SubElement(parent, "polygon" if sh.is_closed else "polyline", points=pts)
    if isinstance(sh, _shape.Path):
        return ET.SubElement(parent, "path", d=_path_d(sh))
    raise InputError(f"save_svg cannot write a shape of type {type(sh).__name__}")


def save_svg(
    filename: str | os.PathLike[str],
    width: int,
    height: int,
    shapes: list[Any],
    shape_groups: list[Any],
    use_gamma: bool = False,
) -> None:
    """One ``<g>`` per group (its ``shape_to_canvas`` as a transform) holding its shapes; strokes are
    round-capped and joined with width ``2 * stroke_width``, as diffvg draws them."""
    root = ET.Element(
        "svg",
        version="1.1",
        xmlns="http://www.w3.org/2000/svg",
        width=str(width),
        height=str(height),
        viewBox=f"0 0 {width} {height}",
    )
    defs = ET.SubElement(root, "defs")
    top = ET.SubElement(root, "g")
    if use_gamma:
        f = ET.SubElement(defs, "filter", id="gamma", x="0", y="0", width="100%", height="100%")
        tr = ET.SubElement(f, "feComponentTransfer", **{"color-interpolation-filters": "sRGB"})
        for ch in "RGBA":
            ET.SubElement(tr, f"feFunc{ch}", type="gamma", amplitude="1", exponent=_num(1 / 2.2))
        top.set("style", "filter:url(#gamma)")
    for i, grp in enumerate(shape_groups):
        g = ET.SubElement(top, "g")
        m = (
            grp.shape_to_canvas.detach().cpu().reshape(3, 3)
            if grp.shape_to_canvas is not None
            else torch.eye(3)
        )
        if not torch.equal(m, torch.eye(3)):
            g.set(
                "transform",
                "matrix({} {} {} {} {} {})".format(
                    *(_num(v) for v in (m[0, 0], m[1, 0], m[0, 1], m[1, 1], m[0, 2], m[1, 2]))
                ),
            )
        for sh_id in torch.as_tensor(grp.shape_ids).reshape(-1).tolist():
            el = _shape_element(g, shapes[int(sh_id)])
            fill, stroke = grp.fill_color, grp.stroke_color
            if fill is None:
                el.set("fill", "none")
            elif isinstance(fill, torch.Tensor):
                el.set("fill", _rgb(fill))
                el.set("fill-opacity", _num(fill.detach().reshape(-1)[3]))
            else:
                _add_gradient(defs, fill, f"shape_{i}_fill")
                el.set("fill", f"url(#shape_{i}_fill)")
            if fill is not None:
                el.set("fill-rule", "evenodd" if grp.use_even_odd_rule else "nonzero")
            if stroke is not None:
                sw = shapes[int(sh_id)].stroke_width
                sw = (
                    sw.detach().reshape(-1).mean()
                    if isinstance(sw, torch.Tensor)
                    else torch.tensor(float(sw))
                )
                el.set("stroke-width", _num(2 * sw))
                if isinstance(stroke, torch.Tensor):
                    el.set("stroke", _rgb(stroke))
                    el.set("stroke-opacity", _num(stroke.detach().reshape(-1)[3]))
                else:
                    _add_gradient(defs, stroke, f"shape_{i}_stroke")
                    el.set("stroke", f"url(#shape_{i}_stroke)")
                el.set("stroke-linecap", "round")
                el.set("stroke-linejoin", "round")
    path = FsPath(filename)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    ET.indent(root)
    tmp.write_text(ET.tostring(root, encoding="unicode") + "\n", encoding="utf-8")
    os.replace(tmp, path)
