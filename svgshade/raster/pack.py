"""Scene → the rasterizer's input buffers (torch tensors that keep the autograd graph).

The viewBox is mapped to the W×H pixel canvas with ``preserveAspectRatio="xMidYMid meet"``.
Each path gives one draw item for its fill and one for its stroke (fill first). Fills close open
subpaths with an exact straight cubic; strokes keep them open and flag their first and last
segments for caps. Gradients become 96-float paint records.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import RenderError
from ..scene import Gradient, Scene
from .arrayops import NumpyArrays, TorchArrays
from .contract import (
    CAPS,
    ITEM_ALIASED,
    KIND_EVENODD,
    KIND_NONZERO,
    KIND_STROKE,
    LINE_END_CAP,
    LINE_START_CAP,
    MAX_STOPS,
    PAINT_AFFINE,
    PAINT_COORDS,
    PAINT_LINEAR,
    PAINT_RADIAL,
    PAINT_STOP_COLORS,
    PAINT_STOP_OFFSETS,
    PAINT_STRIDE,
    SPREADS,
    aliased,
)

if TYPE_CHECKING:  # imported in pack(): the helpers here serve the torch-free forward.py too
    import torch


def viewbox_transform(scene: Scene, width: int, height: int) -> tuple[float, float, float]:
    """(scale, tx, ty) with pixel = user·scale + (tx, ty), xMidYMid meet."""
    vx, vy, vw, vh = (float(v) for v in scene.canvas.view_box)
    if not (vw > 0 and vh > 0 and math.isfinite(vw) and math.isfinite(vh)):
        raise RenderError(f"viewBox must have a positive finite size, got {scene.canvas.view_box}")
    s = min(width / vw, height / vh)
    return s, (width - vw * s) / 2 - vx * s, (height - vh * s) / 2 - vy * s


def paint_record(g: Gradient, s: float, tx: float, ty: float,
                 xp: NumpyArrays | TorchArrays | None = None) -> Any:
    """The 96-float record of a gradient; the affine maps pixel space to gradient space.

    Written once over an ``arrayops`` namespace: float64 numpy by default (the forward path stays
    torch-free), or torch float64 (:func:`paint_record_torch`), where autograd carries the
    backward's dL/d(record) to coords, stop offsets and colours (and a tensor ``transform``).
    The choices (stop order, the focal clamp, a degenerate transform) are made on the detached
    float values, so both give the same bits.
    """
    xp = xp or NumpyArrays(np.float64)
    rec = np.zeros(PAINT_STRIDE, np.float64)  # the constant entries; the rest are xp values
    rec[0] = PAINT_LINEAR if g.kind == "linear" else PAINT_RADIAL
    rec[1] = SPREADS.get(g.spread, 0)
    stops = sorted(g.stops, key=lambda st: _f(st.offset))[:MAX_STOPS] if g.stops else []
    rec[2] = max(len(stops), 1)  # no stops: one transparent stop
    a, b, c, d, e, f = (xp.scalar(v) for v in _as_list(g.transform))
    # gradient → pixel: scale·(G·p) + t, and its inverse
    m = (s * a, s * b, s * c, s * d, s * e + tx, s * f + ty)
    det = m[0] * m[3] - m[1] * m[2]
    if not math.isfinite(_f(det)) or abs(_f(det)) < 1e-12:
        if not isinstance(xp, NumpyArrays):  # nothing to differentiate
            return xp.wrap(paint_record(g, s, tx, ty))
        stops = stops[-1:]  # degenerate transform: paint the last stop colour everywhere
        rec[2] = max(len(stops), 1)
        inv: tuple[Any, ...] = (0.0,) * 6
    else:
        ia, ib, ic, id_ = m[3] / det, -m[1] / det, -m[2] / det, m[0] / det
        inv = (ia, ib, ic, id_, -(ia * m[4] + ic * m[5]), -(ib * m[4] + id_ * m[5]))
    vals: dict[int, Any] = {PAINT_AFFINE + k: xp.scalar(v) for k, v in enumerate(inv)}
    # radial: cx cy r fx fy and SVG 2's focal radius fr (0 if absent)
    coords = [xp.scalar(v) for v in _as_list(g.coords)[:6]]
    vals.update((PAINT_COORDS + k, v) for k, v in enumerate(coords))
    if g.kind == "radial" and len(coords) >= 5:
        cx, cy, r, fx, fy = coords[:5]
        dist = xp.hypot(fx - cx, fy - cy)
        if _f(r) > 0 and _f(dist) > 0.99 * _f(r):  # SVG: a focal point outside the circle moves onto it
            k = 0.99 * r / dist
            vals[PAINT_COORDS + 3], vals[PAINT_COORDS + 4] = cx + (fx - cx) * k, cy + (fy - cy) * k
    if stops:
        offs = xp.stack([xp.scalar(0.0), *(xp.clip(xp.scalar(st.offset), 0.0, 1.0) for st in stops)], 0)
        offs = xp.running_max(offs)  # offsets never decrease; from 0
        for i, st in enumerate(stops):
            vals[PAINT_STOP_OFFSETS + i] = offs[i + 1]
            col = _as_list(st.color)
            for j in range(4):
                vals[PAINT_STOP_COLORS + 4 * i + j] = xp.scalar(col[j])
    idx = sorted(vals)
    return xp.put(xp.wrap(rec), np.array(idx, np.int64), xp.stack([vals[k] for k in idx], 0))


def paint_record_torch(g: Gradient, s: float, tx: float, ty: float) -> torch.Tensor:
    """:func:`paint_record` in torch float64, differentiable in the Gradient's tensors."""
    import torch

    return paint_record(g, s, tx, ty, TorchArrays(torch.float64, torch.device("cpu")))


def _f(v: object) -> float:
    """A float of a number or a (0-d) tensor, without autograd's warning."""
    return float(v.detach()) if hasattr(v, "detach") else float(v)  # type: ignore[union-attr, arg-type]


def _as_list(v: object) -> list:
    """A tuple, list or 1-D tensor as a list of its entries (tensor entries keep autograd)."""
    if hasattr(v, "detach"):
        return list(v.reshape(-1).unbind(0))  # type: ignore[union-attr]
    return list(v)  # type: ignore[call-overload]


def pack(scene: Scene, width: int, height: int) -> dict[str, torch.Tensor]:
    """Build the input buffers of ``docs/architecture.md`` plus ``item_path`` (scene path index)."""
    import torch

    s, tx, ty = viewbox_transform(scene, width, height)
    dev = torch.device("cpu")
    dtype = torch.float32
    for p in scene.paths:
        dev, dtype = p.points.device, p.points.dtype
        break
    pts_all: list[torch.Tensor] = []
    idx_all: list[list[int]] = []
    counts: list[int] = []
    flag_at: list[tuple[int, int]] = []  # (segment index, flag bits) for stroke caps
    items, colors, paints, paint_ids = [], [], [], {}
    stroke_pos: list[int] = []
    stroke_w: list[torch.Tensor] = []
    base = 0
    n_seg = 0

    def paint_index(g: Gradient | None) -> int:
        if g is None:
            return -1
        if id(g) not in paint_ids:
            paint_ids[id(g)] = len(paints)
            # a Gradient holding tensors gets a differentiable record (paint_record_torch)
            paints.append(paint_record_torch(g, s, tx, ty) if g.has_tensors() else paint_record(g, s, tx, ty))
        return paint_ids[id(g)]

    black = None
    for pi, p in enumerate(scene.paths):
        pts_all.append(p.points if p.points.dtype == dtype else p.points.to(dtype))
        if p.fill is not None or p.fill_paint is not None:
            idx, _ = cubic_rows(p, close_open=True, base=base)
            if len(idx):
                kind = KIND_EVENODD if p.fill_rule == "evenodd" else KIND_NONZERO
                items.append((kind, paint_index(p.fill_paint), ITEM_ALIASED if aliased(p) else 0, pi))
                if p.fill is not None:
                    col = p.fill if p.fill.dtype == dtype else p.fill.to(dtype)
                    if p.fill_paint is not None:  # the gradient gives rgb; fill alpha is the opacity
                        col = torch.cat([col[:3].detach(), col[3:4]])
                else:
                    if black is None:
                        black = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dtype, device=dev)
                    col = black
                colors.append(col)
                idx_all.extend(idx)
                counts.append(len(idx))
                n_seg += len(idx)
        st = p.stroke
        if st is not None and float(st.width.detach()) > 0:
            idx, spans = cubic_rows(p, close_open=False, base=base)
            if len(idx):
                stroke_pos.append(len(items))
                items.append((KIND_STROKE, paint_index(st.paint), CAPS.get(st.linecap, 0), pi))
                colors.append(st.color if st.color.dtype == dtype else st.color.to(dtype))
                stroke_w.append(st.width.to(dtype).reshape(()) * s)
                idx_all.extend(idx)
                counts.append(len(idx))
                for first, count, is_open in spans:
                    if is_open and count > 0:
                        flag_at.append((n_seg + first, LINE_START_CAP))
                        flag_at.append((n_seg + first + count - 1, LINE_END_CAP))
                n_seg += len(idx)
        base += p.points.shape[0]

    n_items = len(items)
    if pts_all:
        pts = torch.cat(pts_all, 0) * s + torch.tensor([tx, ty], dtype=dtype, device=dev)
    else:
        pts = torch.zeros((0, 2), dtype=dtype, device=dev)
    if idx_all:
        idx = torch.tensor(idx_all, dtype=torch.long, device=dev)
        gathered = pts[idx.clamp(min=0)]  # [S, 4, 2]
        straight = (idx[:, 1] < 0)[:, None]
        p0, p3 = gathered[:, 0], gathered[:, 3]
        p1 = torch.where(straight, p0 + (p3 - p0) / 3, gathered[:, 1])
        p2 = torch.where(straight, p0 + (p3 - p0) * (2.0 / 3.0), gathered[:, 2])
        cubics = torch.stack([p0, p1, p2, p3], 1).reshape(-1, 8)
    else:
        cubics = torch.zeros((0, 8), dtype=dtype, device=dev)
    seg_flags = np.zeros(n_seg, np.int32)
    for at, bit in flag_at:
        seg_flags[at] |= bit
    widths = torch.zeros(n_items, dtype=dtype, device=dev)
    if stroke_w:
        widths = widths.index_put((torch.tensor(stroke_pos, device=dev),), torch.stack(stroke_w).to(dev))
    packed = {
        "cubics": cubics,
        "seg_item": torch.from_numpy(np.repeat(np.arange(n_items, dtype=np.int32), counts)),
        "seg_flags": torch.from_numpy(seg_flags),
        "items": torch.tensor(items, dtype=torch.int32).reshape(n_items, 4),
        "item_color": (torch.stack(colors).clamp(0, 1) if colors
                       else torch.zeros((0, 4), dtype=dtype, device=dev)),
        "item_width": widths,
        "paints": paints_tensor(paints),
        "item_path": torch.tensor([it[3] for it in items], dtype=torch.long),
    }
    # --- exact strokes hook (svgshade/raster/stroke_expand.py): stroke items become fill outlines
    from . import stroke_expand  # (torch-free since arrayops: forward.py runs it on numpy too)

    if stroke_expand.enabled():
        packed = stroke_expand.expand_packed(packed, scene, s)
    return packed


def paints_tensor(paints: list) -> torch.Tensor:
    """[G, PAINT_STRIDE] records: float32 from numpy as before, unless some record is a torch one
    (a Gradient with tensors): then float64 with autograd (the backends cast to their dtype)."""
    import torch

    if not any(isinstance(r, torch.Tensor) for r in paints):
        return torch.tensor(np.array(paints), dtype=torch.float32).reshape(len(paints), PAINT_STRIDE)
    return torch.stack([r if isinstance(r, torch.Tensor) else torch.from_numpy(r) for r in paints])


def cubic_rows(path, close_open: bool, base: int = 0) -> tuple[list[list[int]], list[tuple[int, int, bool]]]:
    """``Path.cubic_index`` as plain lists with ``base`` added (−1 kept for a closing line's
    handles): one array conversion for the whole scene instead of one tensor per path."""
    rows: list[list[int]] = []
    spans = []
    off = 0
    for n, closed in zip(path.segments, path.closed, strict=True):
        count = 3 * n + (0 if closed else 1)
        first = len(rows)
        b = base + off
        for j in range(n):
            rows.append([b + 3 * j, b + 3 * j + 1, b + 3 * j + 2, b + (3 * j + 3) % count])
        if not closed and close_open:
            rows.append([b + 3 * n, -1, -1, b])
        spans.append((first, len(rows) - first, not closed))
        off += count
    return rows, spans
