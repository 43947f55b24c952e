"""pydiffvg shapes and groups → an svgshade Scene in pixel space, in torch so autograd reaches them.

Circles, ellipses and rects become cubic control points computed from their parameters, paths
and polygons are degree-elevated to cubics through fixed linear weights, and ``shape_to_canvas``
and the canvas → output scaling are applied as torch ops. Strokes are diffvg's: round caps and
joins, width ``2 * stroke_width``. A per-point ``stroke_width`` (a Path "thickness") is drawn as
pieces of constant width: each segment is split in ``THICKNESS_PIECES`` by de Casteljau (linear
in the points) and each piece stroked with the thickness curve's value at its middle; the pieces
are separate strokes, so a translucent variable-width stroke shows its overlaps at the joins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..errors import InputError
from ..raster.pack import paint_record, paint_record_torch, paints_tensor
from ..scene import Gradient, GradientStop
from . import color as _color
from . import shape as _shape

THICKNESS_PIECES = 4
_K = 4.0 * (math.sqrt(2.0) - 1.0) / 3.0
# unit circle as 4 cubic quarter arcs, closed (12 points), starting at (1, 0), counter-clockwise in y-down
_UNIT_CIRCLE = torch.tensor(
    [
        [1, 0],
        [1, _K],
        [_K, 1],
        [0, 1],
        [-_K, 1],
        [-1, _K],
        [-1, 0],
        [-1, -_K],
        [-_K, -1],
        [0, -1],
        [_K, -1],
        [1, -_K],
    ],
    dtype=torch.float64,
)


def _record(g: Gradient) -> Any:
    """The paint record (pixel space): differentiable when the Gradient holds tensors."""
    return paint_record_torch(g, 1.0, 0.0, 0.0) if g.has_tensors() else paint_record(g, 1.0, 0.0, 0.0)


@dataclass
class PaintRef:
    """A gradient paint's diffvg tensors in pixel space (the coverage decision reads its alphas)."""

    kind: str  # "linear" | "radial"
    a: torch.Tensor  # begin or center, pixel space [2]
    b: torch.Tensor  # end or radius, pixel space [2]
    offsets: torch.Tensor  # [N]
    stop_colors: torch.Tensor  # [N, 4]
    path_index: int = 0  # the item it paints
    stroke: bool = False


def _scalar(t: Any, name: str) -> torch.Tensor:
    if not isinstance(t, torch.Tensor):
        t = torch.tensor(float(t))
    if t.numel() != 1:
        raise InputError(f"{name} must be a scalar tensor, got shape {tuple(t.shape)}")
    return t.reshape(())


def path_weights(
    ncp: list[int], n_points: int, closed: bool
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Indices (ia, ib) and weight of ib, so that cubic point i = P[ia]·(1−w) + P[ib]·w."""
    need = sum(k + 1 for k in ncp) + (0 if closed else 1)
    if need != n_points:
        raise InputError(
            f"Path with num_control_points {ncp} ({'closed' if closed else 'open'}) needs {need} points, "
            f"got {n_points}"
        )
    ia: list[int] = []
    ib: list[int] = []
    wb: list[float] = []
    s = 0
    for j, k in enumerate(ncp):
        e = s + k + 1
        if closed and j == len(ncp) - 1:
            e = 0
        ia.append(s), ib.append(s), wb.append(0.0)
        if k == 0:
            ia += [s, s]
            ib += [e, e]
            wb += [1 / 3, 2 / 3]
        elif k == 1:
            ia += [s, e]
            ib += [s + 1, s + 1]
            wb += [2 / 3, 2 / 3]
        elif k == 2:
            ia += [s + 1, s + 2]
            ib += [s + 1, s + 2]
            wb += [0.0, 0.0]
        else:
            raise InputError(f"num_control_points must be 0, 1 or 2 per segment, got {k}")
        s = s + k + 1
    if not closed:
        ia.append(s), ib.append(s), wb.append(0.0)
    return torch.tensor(ia), torch.tensor(ib), torch.tensor(wb, dtype=torch.float64)


_PATH_CACHE: dict[tuple[tuple[int, ...], int, bool], tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}


def _elevate(values: torch.Tensor, ncp: list[int], closed: bool) -> torch.Tensor:
    key = (tuple(ncp), int(values.shape[0]), bool(closed))
    if key not in _PATH_CACHE:
        if len(_PATH_CACHE) > 4096:
            _PATH_CACHE.clear()
        _PATH_CACHE[key] = path_weights(list(ncp), values.shape[0], closed)
    ia, ib, wb = _PATH_CACHE[key]
    w = wb.to(values.dtype)
    if values.ndim == 2:
        w = w[:, None]
    return values[ia] * (1 - w) + values[ib] * w


def shape_cubics(sh: Any) -> tuple[torch.Tensor, int, bool]:
    """(cubic points [K, 2] in shape space, segment count, closed) of one pydiffvg shape."""
    if isinstance(sh, _shape.Circle):
        r = _scalar(sh.radius, "Circle.radius")
        c = sh.center.reshape(2)
        return c + r * _UNIT_CIRCLE.to(c.dtype), 4, True
    if isinstance(sh, _shape.Ellipse):
        r = sh.radius.reshape(2)
        c = sh.center.reshape(2)
        return c + r * _UNIT_CIRCLE.to(c.dtype), 4, True
    if isinstance(sh, _shape.Rect):
        lo, hi = sh.p_min.reshape(2), sh.p_max.reshape(2)
        corners = torch.stack([lo, torch.stack([hi[0], lo[1]]), hi, torch.stack([lo[0], hi[1]])])
        return _elevate(corners, [0, 0, 0, 0], True), 4, True
    if isinstance(sh, _shape.Polygon):
        pts = sh.points
        n = pts.shape[0]
        closed = bool(sh.is_closed)
        segs = n if closed else n - 1
        if segs < 1:
            raise InputError(f"Polygon needs at least 2 points, got {n}")
        return _elevate(pts, [0] * segs, closed), segs, closed
    if isinstance(sh, _shape.Path):
        ncp = [int(v) for v in sh.num_control_points.detach().cpu().reshape(-1).tolist()]
        closed = bool(sh.is_closed)
        if not ncp:
            raise InputError("Path has no segments (num_control_points is empty)")
        pts = sh.points
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise InputError(f"Path.points must have shape [N, 2], got {tuple(pts.shape)}")
        return _elevate(pts, ncp, closed), len(ncp), closed
    raise InputError(f"svgshade.pydiffvg cannot draw a shape of type {type(sh).__name__}")


def _affine(m: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    hom = torch.cat([pts, torch.ones_like(pts[:, :1])], 1) @ m.T
    return hom[:, :2] / hom[:, 2:3]


def _split_matrix(t0: float, t1: float) -> torch.Tensor:
    """4x4 weights giving the control points of a cubic's piece [t0, t1] from its own."""

    def bern(t: float) -> list[float]:
        s = 1 - t
        return [s**3, 3 * s * s * t, 3 * s * t * t, t**3]

    def dbern(t: float) -> list[float]:
        s = 1 - t
        return [-3 * s * s, 3 * s * s - 6 * s * t, 6 * s * t - 3 * t * t, 3 * t * t]

    p0, p3 = bern(t0), bern(t1)
    d0, d3 = dbern(t0), dbern(t1)
    dt = t1 - t0
    p1 = [a + dt / 3 * b for a, b in zip(p0, d0, strict=True)]
    p2 = [a - dt / 3 * b for a, b in zip(p3, d3, strict=True)]
    return torch.tensor([p0, p1, p2, p3], dtype=torch.float64)


def _bern(t: float) -> torch.Tensor:
    s = 1 - t
    return torch.tensor([s**3, 3 * s * s * t, 3 * s * t * t, t**3], dtype=torch.float64)


def _segments_of(cub: torch.Tensor, n_seg: int, closed: bool) -> torch.Tensor:
    idx = [[3 * j, 3 * j + 1, 3 * j + 2, (3 * j + 3) % cub.shape[0]] for j in range(n_seg)]
    return cub[torch.tensor(idx)]  # [S, 4, 2]


def _gradient(paint: Any, scale: torch.Tensor, what: str) -> tuple[Gradient, PaintRef]:
    """The paint as a Gradient in pixel space: of floats (forward only, exactly as before) unless
    one of its tensors requires grad; then of tensors, so the rasterizer's backward reaches
    begin / end (center / radius, through the gradient transform), offsets and stop colours."""
    offs = paint.offsets.reshape(-1)
    cols = paint.stop_colors.reshape(-1, 4)
    if offs.shape[0] != cols.shape[0]:
        raise InputError(f"{what}: {offs.shape[0]} offsets but {cols.shape[0]} stop colours")
    linear = isinstance(paint, _color.LinearGradient)
    if linear:
        a = paint.begin.reshape(2) * scale
        b = paint.end.reshape(2) * scale
    else:
        a = paint.center.reshape(2) * scale
        b = paint.radius.reshape(-1).expand(2) * scale
    ref = PaintRef("linear" if linear else "radial", a, b, offs, cols)
    if any(isinstance(t, torch.Tensor) and t.requires_grad for t in (a, b, offs, cols)):
        cc = cols.cpu().clamp(0, 1)
        stops = [GradientStop(offs.cpu()[i], cc[i]) for i in range(offs.shape[0])]
        a, b = a.cpu(), b.cpu()
        if linear:
            return Gradient("linear", torch.cat([a, b]), stops), ref
        z = torch.zeros((), dtype=b.dtype)
        return Gradient("radial", (0.0, 0.0, 1.0, 0.0, 0.0), stops,
                        transform=torch.stack([b[0], z, z, b[1], a[0], a[1]])), ref
    stops = [
        GradientStop(float(o), tuple(float(v) for v in c.clamp(0, 1)))
        for o, c in zip(offs.detach().cpu(), cols.detach().cpu(), strict=True)
    ]
    ad, bd = a.detach().cpu().tolist(), b.detach().cpu().tolist()
    if linear:
        return Gradient("linear", (ad[0], ad[1], bd[0], bd[1]), stops), ref
    g = Gradient("radial", (0.0, 0.0, 1.0, 0.0, 0.0), stops, transform=(bd[0], 0.0, 0.0, bd[1], ad[0], ad[1]))
    return g, ref


def _paint(
    value: Any, scale: torch.Tensor, what: str
) -> tuple[torch.Tensor | None, Gradient | None, PaintRef | None]:
    if value is None:
        return None, None, None
    if isinstance(value, torch.Tensor):
        if value.numel() != 4:
            raise InputError(f"{what} must be an RGBA tensor of 4 values, got shape {tuple(value.shape)}")
        return (value if value.shape == (4,) else value.reshape(4)), None, None
    if isinstance(value, (_color.LinearGradient, _color.RadialGradient)):
        g, ref = _gradient(value, scale, what)
        return None, g, ref
    raise InputError(f"svgshade.pydiffvg cannot paint with {type(value).__name__} ({what})")


def _thickness(sh: Any) -> torch.Tensor | None:
    w = sh.stroke_width
    if isinstance(w, torch.Tensor) and w.ndim > 0 and w.shape[0] > 1:
        if not isinstance(sh, _shape.Path):
            raise InputError(f"a per-point stroke_width is only supported on Path, not {type(sh).__name__}")
        return w.reshape(-1)
    return None


_INT_CACHE: dict[int, tuple[torch.Tensor, int, tuple[int, ...]]] = {}
_EYE_CACHE: dict[int, tuple[torch.Tensor, int, bool]] = {}
_NP_WEIGHTS: dict[tuple[tuple[int, ...], int, bool], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _ints(t: Any) -> tuple[int, ...]:
    """A small integer tensor's values, cached per (tensor, version): a script re-serializes the same
    ``num_control_points`` / ``shape_ids`` every iteration, and each read would cost torch calls.
    The cache holds the tensor itself, so its id cannot be reused while the entry lives."""
    if not isinstance(t, torch.Tensor):
        return tuple(int(v) for v in np.asarray(t).reshape(-1))
    hit = _INT_CACHE.get(id(t))
    if hit is not None and hit[0] is t and hit[1] == t._version:
        return hit[2]
    vals = tuple(int(v) for v in t.detach().cpu().reshape(-1).tolist())
    if len(_INT_CACHE) > 65536:
        _INT_CACHE.clear()
    _INT_CACHE[id(t)] = (t, t._version, vals)
    return vals


def _is_eye(t: torch.Tensor) -> bool:
    if t.requires_grad:
        return False
    hit = _EYE_CACHE.get(id(t))
    if hit is not None and hit[0] is t and hit[1] == t._version:
        return hit[2]
    val = bool(
        t.numel() == 9
        and torch.equal(t.detach().cpu().to(torch.float64).reshape(3, 3), torch.eye(3, dtype=torch.float64))
    )
    if len(_EYE_CACHE) > 65536:
        _EYE_CACHE.clear()
    _EYE_CACHE[id(t)] = (t, t._version, val)
    return val


def _weights_np(ncp: tuple[int, ...], n: int, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    key = (ncp, n, closed)
    hit = _NP_WEIGHTS.get(key)
    if hit is None:
        ia, ib, wb = path_weights(list(ncp), n, closed)
        hit = (ia.numpy(), ib.numpy(), wb.numpy())
        if len(_NP_WEIGHTS) > 4096:
            _NP_WEIGHTS.clear()
        _NP_WEIGHTS[key] = hit
    return hit


def _elevated_points(shapes: list[Any], groups: list[Any], dtype: torch.dtype
                     ) -> tuple[torch.Tensor, dict[int, tuple[int, int, int, bool]], list[Any]]:
    """Stage 1 of to_packed: every used shape's points elevated to cubic rows by one gather."""
    raw: list[torch.Tensor] = []
    ia_l: list[np.ndarray] = []
    ib_l: list[np.ndarray] = []
    w_l: list[np.ndarray] = []
    shape_info: dict[int, tuple[int, int, int, bool]] = {}  # id → (cubic row offset, rows, segments, closed)
    group_ids = [_ints(grp.shape_ids) for grp in groups]
    n_raw = n_cub = 0
    for gi, ids in enumerate(group_ids):
        for i in ids:
            if not 0 <= i < len(shapes):
                raise InputError(f"ShapeGroup {gi} names shape {i}, but there are {len(shapes)} shapes")
            if i in shape_info:
                continue
            sh = shapes[i]
            if isinstance(sh, (_shape.Path, _shape.Polygon)):
                pts = sh.points
                if pts.ndim != 2 or pts.shape[1] != 2:
                    raise InputError(
                        f"{type(sh).__name__}.points must have shape [N, 2], got {tuple(pts.shape)}"
                    )
                closed = bool(sh.is_closed)
                if isinstance(sh, _shape.Path):
                    ncp = _ints(sh.num_control_points)
                    if not ncp:
                        raise InputError("Path has no segments (num_control_points is empty)")
                else:
                    segs = pts.shape[0] if closed else pts.shape[0] - 1
                    if segs < 1:
                        raise InputError(f"Polygon needs at least 2 points, got {pts.shape[0]}")
                    ncp = (0,) * segs
                ia, ib, wb = _weights_np(ncp, int(pts.shape[0]), closed)
                n_seg = len(ncp)
            else:
                pts, n_seg, closed = shape_cubics(sh)
                ia = ib = np.arange(pts.shape[0])
                wb = np.zeros(pts.shape[0])
            raw.append(pts if pts.dtype == dtype else pts.to(dtype))
            ia_l.append(ia + n_raw)
            ib_l.append(ib + n_raw)
            w_l.append(wb)
            shape_info[i] = (n_cub, ia.shape[0], n_seg, closed)
            n_raw += pts.shape[0]
            n_cub += ia.shape[0]
    if raw:
        allp = torch.cat(raw) if len(raw) > 1 else raw[0]
        wv_np = np.concatenate(w_l)
        ia_np, ib_np = np.concatenate(ia_l), np.concatenate(ib_l)
        if not wv_np.any() and ia_np.shape[0] == n_raw and (ia_np == np.arange(n_raw)).all():
            cub = allp
        else:
            wv = torch.from_numpy(wv_np).to(dtype)[:, None]
            cub = allp[torch.from_numpy(ia_np)] * (1 - wv) + allp[torch.from_numpy(ib_np)] * wv
    else:
        cub = torch.zeros((0, 2), dtype=dtype)
    return cub, shape_info, group_ids


def _instance_points(
    groups: list[Any],
    group_ids: list[Any],
    shape_info: dict[int, tuple[int, int, int, bool]],
    cub: torch.Tensor,
    sx: float,
    sy: float,
    scale_m: torch.Tensor,
    dtype: torch.dtype,
) -> tuple[torch.Tensor, list[tuple[int, int]], list[int], list[torch.Tensor | float]]:
    """Stage 2 of to_packed: each group instance's rows in canvas pixels, and its width scale."""
    mats: list[torch.Tensor] = []
    all_identity = True
    wscales: list[torch.Tensor | float] = []
    for grp in groups:
        stc = grp.shape_to_canvas
        if stc is None or _is_eye(stc):
            m = scale_m
            wscales.append(math.sqrt(abs(sx * sy)))
        else:
            all_identity = False
            m = scale_m @ stc.to(dtype).reshape(3, 3).cpu()
            lin = m[:2, :2]
            wscales.append(torch.sqrt(torch.abs(lin[0, 0] * lin[1, 1] - lin[0, 1] * lin[1, 0])))
        mats.append(m)
    seq: list[tuple[int, int]] = [(gi, i) for gi, ids in enumerate(group_ids) for i in ids]
    info = np.array([shape_info[i][:2] for _, i in seq], np.int64).reshape(-1, 2)  # (offset, rows)
    n_rows = info[:, 1]
    base = np.cumsum(n_rows) - n_rows
    inst_base: list[int] = base.tolist()
    rows_all = np.arange(int(n_rows.sum())) + np.repeat(info[:, 0] - base, n_rows)
    if rows_all.shape[0] == cub.shape[0] and (rows_all == np.arange(cub.shape[0])).all():
        pts = cub
    else:
        pts = cub[torch.from_numpy(rows_all)]
    if all_identity:
        pts = pts * torch.tensor([sx, sy], dtype=dtype)
    else:
        gidx = torch.from_numpy(np.repeat(np.array([gi for gi, _ in seq], np.int64), n_rows))
        mm = torch.stack(mats)[gidx]  # [K, 3, 3]
        hom = torch.einsum("kij,kj->ki", mm, torch.cat([pts, torch.ones_like(pts[:, :1])], 1))
        pts = hom[:, :2] / hom[:, 2:3]
    return pts, seq, inst_base, wscales


def _segment_rows(runs: list[tuple[int, int, int, int, int, int]]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment rows [S, 4] (int64; -1 marks a straight closing segment), items and flags (int32)
    of the runs, built in numpy at once rather than per segment (thousands of strokes).

    A run (first row b, rows, segments n, closed, stroke, item) is n consecutive cubics of one
    shape instance, segment j on rows b + 3j .. b + 3j + 3 (the last wrapping to b when closed);
    an open fill also gets its straight closing segment, an open stroke its caps (flags 1 and 2).
    """
    if not runs:
        z = np.zeros(0, np.int32)
        return np.zeros((0, 4), np.int64), z, z
    r = np.asarray(runs, np.int64)
    b, rows, n, closed, stroke, item = r.T
    m = n + ((stroke == 0) & (closed == 0))
    run_of = np.repeat(np.arange(r.shape[0]), m)
    j = np.arange(run_of.shape[0]) - np.repeat(np.cumsum(m) - m, m)
    b, rows, n, closed, stroke = b[run_of], rows[run_of], n[run_of], closed[run_of], stroke[run_of]
    r0 = b + 3 * j
    seg = np.stack([r0, r0 + 1, r0 + 2, b + (3 * j + 3) % rows], 1)
    shut = j == n  # an open fill's closing segment
    if shut.any():
        seg[shut] = np.stack([r0[shut], -np.ones_like(b[shut]), -np.ones_like(b[shut]), b[shut]], 1)
    capped = (stroke == 1) & (closed == 0)
    flags = (capped & (j == 0)).astype(np.int32) | (2 * (capped & (j == n - 1))).astype(np.int32)
    return seg, item[run_of].astype(np.int32), flags


# Stage 3 (items and segments) stays inline on purpose: it fills twelve parallel lists (segments,
# items, colours, stroke widths and scales, paint records, refs, variable-width pieces) in one pass
# over the groups; split, each helper would take and return most of them.
def to_packed(
    width: int,
    height: int,
    canvas_width: float,
    canvas_height: float,
    shapes: list[Any],
    groups: list[Any],
    dtype: torch.dtype = torch.float32,
) -> tuple[dict[str, torch.Tensor], list[PaintRef]]:
    """The rasterizer's input buffers (``svgshade.raster.pack``'s layout) of a pydiffvg scene, built
    with a fixed number of torch ops whatever the shape count (one gather for all elevations, one
    for all segments), so autograd's graph stays small for thousands of strokes."""
    from ..raster.pack import CAPS, KIND_STROKE

    sx, sy = width / float(canvas_width), height / float(canvas_height)
    scale_m = torch.tensor([[sx, 0, 0], [0, sy, 0], [0, 0, 1]], dtype=dtype)
    # 1. every used shape's raw points, elevated to cubics
    cub, shape_info, group_ids = _elevated_points(shapes, groups, dtype)
    # 2. per group instance: its rows, transformed by scale · shape_to_canvas
    pts, seq, inst_base, wscales = _instance_points(groups, group_ids, shape_info, cub, sx, sy, scale_m,
                                                    dtype)
    # 3. items and their segments, pack's layout
    runs: list[tuple[int, int, int, int, int, int]] = []  # segment runs, see _segment_rows
    items: list[tuple[int, int, int, int]] = []
    colors: list[torch.Tensor] = []
    stroke_pos: list[int] = []
    stroke_raw: list[torch.Tensor] = []
    stroke_scale: list[torch.Tensor | float] = []
    paint_recs: list[Any] = []
    refs: list[PaintRef] = []
    extra: list[torch.Tensor] = []  # variable-width stroke pieces, appended after pts
    n_extra = pts.shape[0]
    black = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dtype)
    scale_v = torch.tensor([sx, sy], dtype=dtype)
    k = 0
    for gi, grp in enumerate(groups):
        insts = []
        while k < len(seq) and seq[k][0] == gi:
            insts.append((seq[k][1], inst_base[k]))
            k += 1
        fill, fill_g, fill_ref = _paint(grp.fill_color, scale_v, "fill_color")
        stroke, stroke_g, stroke_ref = _paint(grp.stroke_color, scale_v, "stroke_color")
        if (fill is not None or fill_g is not None) and insts:
            item = len(items)
            pi = -1
            if fill_g is not None:
                pi = len(paint_recs)
                paint_recs.append(_record(fill_g))
                assert fill_ref is not None
                fill_ref.path_index = item
                refs.append(fill_ref)
            items.append((1 if grp.use_even_odd_rule else 0, pi, 0, gi))
            colors.append(black if fill is None else fill)
            for i, b in insts:
                _, rows, n, closed = shape_info[i]
                runs.append((b, rows, n, int(closed), 0, item))
        if stroke is None and stroke_g is None:
            continue
        for i, b in insts:
            sh = shapes[i]
            _, rows, n, closed = shape_info[i]
            thick = _thickness(sh)
            pieces: list[tuple[tuple[int, int, int], torch.Tensor, bool]] = []  # (first row, rows, n)
            if thick is None:
                sw = sh.stroke_width
                pieces.append(
                    (
                        (b, rows, n),
                        sw if isinstance(sw, torch.Tensor) and sw.ndim == 0 else _scalar(sw, "stroke_width"),
                        not closed,
                    )
                )
            else:
                if thick.shape[0] != sh.points.shape[0]:
                    raise InputError(
                        f"per-point stroke_width has {thick.shape[0]} values for {sh.points.shape[0]} points"
                    )
                ncp = [int(v) for v in sh.num_control_points.detach().cpu().reshape(-1).tolist()]
                wc = _elevate(thick.to(dtype), ncp, closed)
                my = pts[b : b + rows]
                segs = _segments_of(my, n, closed)
                wsegs = _segments_of(wc[:, None], n, closed)[..., 0]
                for q in range(THICKNESS_PIECES):
                    t0, t1 = q / THICKNESS_PIECES, (q + 1) / THICKNESS_PIECES
                    piece = torch.einsum("ij,sjd->sid", _split_matrix(t0, t1).to(dtype), segs)
                    wmid = wsegs @ _bern((t0 + t1) / 2).to(dtype)
                    extra.append(piece.reshape(-1, 2))
                    for s_ in range(piece.shape[0]):
                        r0 = n_extra + 4 * s_
                        pieces.append(((r0, 4, 1), wmid[s_] / 1.0, True))
                    n_extra += 4 * piece.shape[0]
            for seg, sw, is_open in pieces:
                item = len(items)
                pi = -1
                if stroke_g is not None:
                    pi = len(paint_recs)
                    paint_recs.append(_record(stroke_g))
                    assert stroke_ref is not None
                    refs.append(
                        PaintRef(
                            stroke_ref.kind,
                            stroke_ref.a,
                            stroke_ref.b,
                            stroke_ref.offsets,
                            stroke_ref.stop_colors,
                            item,
                            True,
                        )
                    )
                items.append((KIND_STROKE, pi, CAPS["round"], gi))
                colors.append(black if stroke is None else stroke)
                stroke_pos.append(item)
                stroke_raw.append(sw if sw.dtype == dtype else sw.to(dtype))
                stroke_scale.append(wscales[gi])
                runs.append((seg[0], seg[1], seg[2], 0 if is_open else 1, 1, item))
    if extra:
        pts = torch.cat([pts, *extra])
    n_items = len(items)
    seg_rows, seg_item, seg_flags = _segment_rows(runs)
    if seg_rows.shape[0]:
        idx = torch.from_numpy(seg_rows)
        g = pts[idx.clamp(min=0)]
        straight = (idx[:, 1] < 0)[:, None]
        p0, p3 = g[:, 0], g[:, 3]
        p1 = torch.where(straight, p0 + (p3 - p0) / 3, g[:, 1])
        p2 = torch.where(straight, p0 + (p3 - p0) * (2.0 / 3.0), g[:, 2])
        cubics = torch.stack([p0, p1, p2, p3], 1).reshape(-1, 8)
    else:
        cubics = torch.zeros((0, 8), dtype=dtype)
    widths = torch.zeros(n_items, dtype=dtype)
    if stroke_pos:
        if all(isinstance(v, float) for v in stroke_scale):
            sc = torch.tensor(stroke_scale, dtype=dtype)
        else:
            sc = torch.stack([torch.as_tensor(v, dtype=dtype).reshape(()) for v in stroke_scale])
        widths = widths.index_put((torch.tensor(stroke_pos),), 2 * torch.stack(stroke_raw) * sc)
    packed = {
        "cubics": cubics,
        "seg_item": torch.from_numpy(seg_item),
        "seg_flags": torch.from_numpy(seg_flags),
        "items": torch.tensor(items, dtype=torch.int32).reshape(n_items, 4),
        "item_color": (
            torch.stack(
                [c if c.shape == (4,) and c.dtype == dtype else c.reshape(4).to(dtype) for c in colors]
            ).clamp(0, 1)
            if colors
            else torch.zeros((0, 4), dtype=dtype)
        ),
        "item_width": widths,
        "paints": paints_tensor(paint_recs),
        "item_path": torch.tensor([it[3] for it in items], dtype=torch.long),
    }
    return packed, refs
