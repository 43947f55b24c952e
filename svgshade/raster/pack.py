"""Scene → the rasterizer's input buffers (torch tensors that keep the autograd graph).

The viewBox is mapped to the W×H pixel canvas with ``preserveAspectRatio="xMidYMid meet"``.
Each path gives one draw item for its fill and one for its stroke (fill first). Fills close open
subpaths with an exact straight cubic; strokes keep them open and flag their first and last
segments for caps. Gradients become 96-float paint records.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..errors import RenderError
from ..scene import Gradient, Scene

KIND_STROKE = 2
CAPS = {"butt": 0, "round": 1, "square": 2}
SPREADS = {"pad": 0, "reflect": 1, "repeat": 2}
MAX_STOPS = 16


def viewbox_transform(scene: Scene, width: int, height: int) -> tuple[float, float, float]:
    """(scale, tx, ty) with pixel = user·scale + (tx, ty), xMidYMid meet."""
    vx, vy, vw, vh = (float(v) for v in scene.canvas.view_box)
    if not (vw > 0 and vh > 0 and math.isfinite(vw) and math.isfinite(vh)):
        raise RenderError(f"viewBox must have a positive finite size, got {scene.canvas.view_box}")
    s = min(width / vw, height / vh)
    return s, (width - vw * s) / 2 - vx * s, (height - vh * s) / 2 - vy * s


def _affine_inv(m: tuple[float, ...]) -> tuple[float, ...] | None:
    a, b, c, d, e, f = m
    det = a * d - b * c
    if not math.isfinite(det) or abs(det) < 1e-12:
        return None
    ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det
    return ia, ib, ic, id_, -(ia * e + ic * f), -(ib * e + id_ * f)


def paint_record(g: Gradient, s: float, tx: float, ty: float) -> np.ndarray:
    """The 96-float record of a gradient; the affine maps pixel space to gradient space."""
    rec = np.zeros(96, np.float64)
    rec[0] = 1 if g.kind == "linear" else 2
    rec[1] = SPREADS.get(g.spread, 0)
    stops = sorted(g.stops, key=lambda st: st.offset)[:MAX_STOPS] if g.stops else []
    if not stops:
        rec[2] = 1
        rec[32:36] = 0.0
    a, b, c, d, e, f = (float(v) for v in g.transform)
    # gradient → pixel: scale·(G·p) + t
    m = (s * a, s * b, s * c, s * d, s * e + tx, s * f + ty)
    inv = _affine_inv(m)
    if inv is None:  # degenerate transform: paint the last stop colour everywhere
        inv = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        stops = stops[-1:]
    rec[4:10] = inv
    coords = list(g.coords)[:5]
    rec[10:10 + len(coords)] = coords
    if g.kind == "radial" and len(coords) >= 5:
        cx, cy, r, fx, fy = coords
        dist = math.hypot(fx - cx, fy - cy)
        if r > 0 and dist > 0.99 * r:  # SVG: a focal point outside the circle moves onto it
            k = 0.99 * r / dist
            rec[13], rec[14] = cx + (fx - cx) * k, cy + (fy - cy) * k
    if stops:
        rec[2] = len(stops)
        last = 0.0
        for i, st in enumerate(stops):
            last = max(last, min(max(float(st.offset), 0.0), 1.0))
            rec[16 + i] = last
            rec[32 + 4 * i: 36 + 4 * i] = [float(v) for v in st.color]
    return rec


def pack(scene: Scene, width: int, height: int) -> dict[str, torch.Tensor]:
    """Build the input buffers of ``docs/architecture.md`` plus ``item_path`` (scene path index)."""
    s, tx, ty = viewbox_transform(scene, width, height)
    dev = torch.device("cpu")
    dtype = torch.float32
    for p in scene.paths:
        dev, dtype = p.points.device, p.points.dtype
        break
    pts_all, idx_all, seg_item, seg_flags = [], [], [], []
    items, colors, widths, paints, paint_ids = [], [], [], [], {}
    base = 0

    def paint_index(g: Gradient | None) -> int:
        if g is None:
            return -1
        if id(g) not in paint_ids:
            paint_ids[id(g)] = len(paints)
            paints.append(paint_record(g, s, tx, ty))
        return paint_ids[id(g)]

    one = torch.ones((), dtype=dtype, device=dev)
    for pi, p in enumerate(scene.paths):
        n_pts = p.points.shape[0]
        pts_all.append(p.points.to(dtype))
        has_fill = p.fill is not None or p.fill_paint is not None
        if has_fill:
            idx, _ = p.cubic_index(close_open=True)
            if idx.shape[0]:
                k = len(items)
                items.append((1 if p.fill_rule == "evenodd" else 0, paint_index(p.fill_paint), 0, pi))
                if p.fill is not None:
                    col = p.fill.to(dtype)
                    if p.fill_paint is not None:  # the gradient gives rgb; fill alpha is the opacity
                        col = torch.cat([col[:3].detach(), col[3:4]])
                else:
                    col = torch.stack([one * 0, one * 0, one * 0, one])
                colors.append(col)
                widths.append(one * 0)
                idx_all.append(torch.where(idx >= 0, idx + base, idx))
                seg_item.append(torch.full((idx.shape[0],), k, dtype=torch.int32))
                seg_flags.append(torch.zeros(idx.shape[0], dtype=torch.int32))
        st = p.stroke
        if st is not None and float(st.width.detach()) > 0:
            idx, spans = p.cubic_index(close_open=False)
            if idx.shape[0]:
                k = len(items)
                cap = CAPS.get(st.linecap, 0)
                items.append((KIND_STROKE, paint_index(st.paint), cap, pi))
                colors.append(st.color.to(dtype))
                widths.append(st.width.to(dtype).reshape(()) * s)
                idx_all.append(idx + base)
                seg_item.append(torch.full((idx.shape[0],), k, dtype=torch.int32))
                fl = torch.zeros(idx.shape[0], dtype=torch.int32)
                for first, count, is_open in spans:
                    if is_open and count > 0:
                        fl[first] |= 1
                        fl[first + count - 1] |= 2
                seg_flags.append(fl)
        base += n_pts

    n_items = len(items)
    if pts_all:
        pts = torch.cat(pts_all, 0) * s + torch.tensor([tx, ty], dtype=dtype, device=dev)
    else:
        pts = torch.zeros((0, 2), dtype=dtype, device=dev)
    if idx_all:
        idx = torch.cat(idx_all, 0).to(dev)
        gathered = pts[idx.clamp(min=0)]  # [S, 4, 2]
        straight = (idx[:, 1] < 0)[:, None]
        p0, p3 = gathered[:, 0], gathered[:, 3]
        p1 = torch.where(straight, p0 + (p3 - p0) / 3, gathered[:, 1])
        p2 = torch.where(straight, p0 + (p3 - p0) * (2.0 / 3.0), gathered[:, 2])
        cubics = torch.stack([p0, p1, p2, p3], 1).reshape(-1, 8)
    else:
        cubics = torch.zeros((0, 8), dtype=dtype, device=dev)
    return {
        "cubics": cubics,
        "seg_item": torch.cat(seg_item) if seg_item else torch.zeros(0, dtype=torch.int32),
        "seg_flags": torch.cat(seg_flags) if seg_flags else torch.zeros(0, dtype=torch.int32),
        "items": torch.tensor(items, dtype=torch.int32).reshape(n_items, 4),
        "item_color": (torch.stack(colors).clamp(0, 1) if colors
                       else torch.zeros((0, 4), dtype=dtype, device=dev)),
        "item_width": (torch.stack(widths) if widths else torch.zeros(0, dtype=dtype, device=dev)),
        "paints": torch.tensor(np.array(paints), dtype=torch.float32).reshape(len(paints), 96),
        "item_path": torch.tensor([it[3] for it in items], dtype=torch.long),
    }
