"""pydiffvg's ``svg_to_scene``: an SVG file → (canvas_width, canvas_height, shapes, shape_groups).

Parsed by svgshade's own safe loader (no entity expansion, no external references), so every path
arrives as cubics: each subpath becomes a ``Path`` with all ``num_control_points`` 2, each
svgshade path one ``ShapeGroup``; the viewBox mapping is the groups' ``shape_to_canvas``.
Gradients are given in canvas units (diffvg evaluates paints in canvas space).
"""

from __future__ import annotations

import math
import os
from typing import Any

import torch

from ..raster.pack import viewbox_transform
from ..scene import Gradient
from . import color as _color
from . import shape as _shape


def _gradient(g: Gradient, s: float, tx: float, ty: float) -> Any:
    a, b, c, d, e, f = (float(v) for v in g.transform)

    def to_canvas(x: float, y: float) -> list[float]:
        return [s * (a * x + c * y + e) + tx, s * (b * x + d * y + f) + ty]

    stops = sorted(g.stops, key=lambda st: st.offset) or []
    offs = torch.tensor([float(st.offset) for st in stops] or [0.0])
    cols = torch.tensor([list(st.color) for st in stops] or [[0.0, 0.0, 0.0, 0.0]])
    if g.kind == "linear":
        x1, y1, x2, y2 = (float(v) for v in g.coords[:4])
        return _color.LinearGradient(
            torch.tensor(to_canvas(x1, y1)), torch.tensor(to_canvas(x2, y2)), offs, cols
        )
    cx, cy, r = (float(v) for v in g.coords[:3])
    rx = r * s * math.hypot(a, b)
    ry = r * s * math.hypot(c, d)
    return _color.RadialGradient(torch.tensor(to_canvas(cx, cy)), torch.tensor([rx, ry]), offs, cols)


def svg_to_scene(filename: str | os.PathLike[str]) -> tuple[int, int, list[Any], list[Any]]:
    from ..svg import load_svg

    scene = load_svg(os.fspath(filename)).flatten_layers()  # diffvg shape groups have no layers
    w = int(round(scene.canvas.width))
    h = int(round(scene.canvas.height))
    s, tx, ty = viewbox_transform(scene, w, h)
    m = torch.tensor([[s, 0.0, tx], [0.0, s, ty], [0.0, 0.0, 1.0]])
    shapes: list[Any] = []
    groups: list[Any] = []
    for p in scene.paths:
        ids = []
        pts = p.points.detach().to(torch.float32)
        for off, n, closed in zip(p.subpath_offsets(), p.segments, p.closed, strict=True):
            count = 3 * n + (0 if closed else 1)
            sw = p.stroke.width.detach().reshape(()) / 2 if p.stroke is not None else torch.tensor(0.5)
            ids.append(len(shapes))
            shapes.append(
                _shape.Path(
                    torch.full((n,), 2, dtype=torch.int32),
                    pts[off : off + count].clone(),
                    bool(closed),
                    stroke_width=sw.clone(),
                )
            )
        if not ids:
            continue
        fill: Any = None
        if p.fill_paint is not None:
            fill = _gradient(p.fill_paint, s, tx, ty)
        elif p.fill is not None:
            fill = p.fill.detach().clone()
        stroke: Any = None
        if p.stroke is not None:
            stroke = (
                _gradient(p.stroke.paint, s, tx, ty)
                if p.stroke.paint is not None
                else p.stroke.color.detach().clone()
            )
        groups.append(
            _shape.ShapeGroup(
                torch.tensor(ids), fill, p.fill_rule == "evenodd", stroke, m.clone(), id=p.id or ""
            )
        )
    return w, h, shapes, groups
