"""Stage 3, numpy twin of ``fine.comp``: exact area coverage per pixel and source-over composite.

Vectorized over (reference line, pixel row) pairs, each spanning the 16 pixels of a tile row:
cost grows with lines per tile, not with items × pixels. ``backward.py`` reuses the helpers here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .blend import NumpyOps, blend, mask_value
from .contract import (
    ALIAS_CUT,
    BLEND_MODES,
    CAP_BUTT,
    CAP_ROUND,
    CAP_SQUARE,
    ITEM_ALIASED,
    KIND_BEGIN_LAYER,
    KIND_BEGIN_MASK,
    KIND_END_MASK,
    KIND_EVENODD,
    KIND_STROKE,
    LINE_END_CAP,
    LINE_START_CAP,
    MASK_ALPHA,
    PAINT_AFFINE,
    PAINT_COORDS,
    PAINT_LINEAR,
    PAINT_STOP_COLORS,
    PAINT_STOP_OFFSETS,
    SPREAD_REFLECT,
    SPREAD_REPEAT,
    TILE,
)
from .contract import EPS_SMALL as SMALL
from .tessellate import float_dtype

KIND_FILL_EVENODD = KIND_EVENODD
_OPS = NumpyOps(np.float64)


@dataclass
class TileMap:
    """Path-tile bookkeeping derived from ``binned`` (works with either backend's output)."""

    pt_total: int
    tile_item: np.ndarray  # [PT]
    tile_tx: np.ndarray  # [PT]
    tile_ty: np.ndarray  # [PT]
    ref_tile: np.ndarray  # [R]
    ref_line: np.ndarray  # [R]


def tile_map(binned: dict[str, np.ndarray]) -> TileMap:
    bbox = np.asarray(binned["item_bbox"], np.int64).reshape(-1, 4)
    off = np.asarray(binned["item_tile_offset"], np.int64)
    start = np.asarray(binned["tile_start"], np.int64)
    pt_total = len(start) - 1
    pts = np.arange(pt_total)
    item = np.searchsorted(off, pts, side="right") - 1 if pt_total else np.zeros(0, np.int64)
    ntx = np.maximum(bbox[item, 2] - bbox[item, 0], 1)
    local = pts - off[item]
    ref_tile = np.repeat(pts, np.diff(start))
    return TileMap(pt_total, item, bbox[item, 0] + local % ntx, bbox[item, 1] + local // ntx,
                   ref_tile, np.asarray(binned["tile_refs"], np.int64)[: start[-1] if pt_total else 0])


def expand_rows(ref_idx: np.ndarray, row_lo: np.ndarray, row_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ref, row) pairs for each ref and each row in [row_lo, row_hi] (empty ranges allowed)."""
    n = np.maximum(row_hi - row_lo + 1, 0)
    j = np.repeat(np.arange(len(ref_idx)), n)
    row = row_lo[j] + np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    return ref_idx[j], row


# ---------------------------------------------------------------- fills

def mean_f(ua: np.ndarray, ub: np.ndarray, grad: bool = False):
    """Mean of f(u) = clamp(1 − u, 0, 1) over [ua, ub], without cancellation; with its partials."""
    lo = np.minimum(ua, ub)
    hi = np.maximum(ua, ub)
    span = hi - lo
    m0 = np.clip(lo, 0, 1)
    m1 = np.clip(hi, 0, 1)
    integral = (np.minimum(hi, 0) - np.minimum(lo, 0)) + (m1 - m0) * (1 - (m0 + m1) / 2)
    wide = span > SMALL
    safe = np.where(wide, span, 1)
    mid = (ua + ub) / 2
    a = np.where(wide, integral / safe, np.clip(1 - mid, 0, 1))
    if not grad:
        return a
    fp_half = np.where((mid > 0) & (mid < 1), -0.5, 0.0)
    d_hi = np.where(wide, -(m1 - m0) * (m0 + m1 - 2 * lo) / (2 * safe * safe), fp_half)
    d_lo = np.where(wide, -(m1 - m0) * (2 * hi - m0 - m1) / (2 * safe * safe), fp_half)
    a_is_lo = ua <= ub
    return a, np.where(a_is_lo, d_lo, d_hi), np.where(a_is_lo, d_hi, d_lo)


def fill_contrib(x0, y0, x1, y1, px, py, grad: bool = False):
    """Signed area contribution of a line to pixel (px, py) (see the doc), optionally its partials."""
    dx = x1 - x0
    dy = y1 - y0
    ya = np.clip(y0, py, py + 1)
    yb = np.clip(y1, py, py + 1)
    horiz = dy == 0
    sdy = np.where(horiz, 1, dy)
    la = np.where(horiz, 0, np.clip((ya - y0) / sdy, 0, 1))
    lb = np.where(horiz, 1, np.clip((yb - y0) / sdy, 0, 1))
    ua = x0 + la * dx - px
    ub = x0 + lb * dx - px
    d = yb - ya
    if not grad:
        return d * mean_f(ua, ub)
    a, aa, ab = mean_f(ua, ub, grad=True)
    ds = (lb - la) * dx
    ia = ((y0 > py) & (y0 < py + 1)).astype(a.dtype)
    ib = ((y1 > py) & (y1 < py + 1)).astype(a.dtype)
    g_x0 = d * (aa * (1 - la) + ab * (1 - lb))
    g_x1 = d * (aa * la + ab * lb)
    g_y0 = -ia * a + aa * ds * (ia - 1 + la) + ab * ds * (lb - 1)
    g_y1 = ib * a - aa * ds * la + ab * ds * (ib - lb)
    return d * a, (g_x0, g_y0, g_x1, g_y1)


@dataclass
class FillCands:
    """(ref, row) candidates of fill items, each covering the 16 pixels of one tile row."""

    tile: np.ndarray
    line: np.ndarray
    row: np.ndarray  # absolute pixel row

    def px(self, tm: TileMap, sl: slice) -> np.ndarray:
        """[n, 16] absolute pixel columns of candidates ``sl``."""
        return tm.tile_tx[self.tile[sl]][:, None] * TILE + np.arange(TILE)[None, :]

    def keys(self, sl: slice) -> np.ndarray:
        """[n, 16] flat path-tile pixel indices (pt·256 + r·16 + x) of candidates ``sl``."""
        return (self.tile[sl] * TILE * TILE + (self.row[sl] % TILE) * TILE)[:, None] + np.arange(TILE)


CHUNK = 1 << 15  # candidates per vectorized block: bounds the temporaries to a few MB


def chunks(n: int) -> list[slice]:
    return [slice(i, min(i + CHUNK, n)) for i in range(0, n, CHUNK)]


def fill_candidates(tm: TileMap, lines: np.ndarray, items: np.ndarray) -> FillCands:
    sel = np.nonzero(items[tm.tile_item[tm.ref_tile], 0] != KIND_STROKE)[0]
    line = tm.ref_line[sel]
    ln = lines[line].astype(np.float64)
    ty = tm.tile_ty[tm.ref_tile[sel]]
    with np.errstate(invalid="ignore"):
        lo = np.maximum(np.floor(np.minimum(ln[:, 1], ln[:, 3])), ty * TILE)
        hi = np.minimum(np.floor(np.maximum(ln[:, 1], ln[:, 3])), ty * TILE + TILE - 1)
    ref, row = expand_rows(sel, lo.astype(np.int64), hi.astype(np.int64))
    return FillCands(tm.ref_tile[ref], tm.ref_line[ref], row)


def fill_cov_from_acc(acc: np.ndarray, evenodd: np.ndarray) -> np.ndarray:
    """Coverage from the winding accumulator: nonzero min(|acc|, 1), evenodd a triangle wave.
    ``evenodd`` broadcasts against ``acc`` (per row of path-tiles, or a scalar)."""
    a = np.abs(acc)
    out = np.minimum(a, 1)
    if a.size == 0:
        return out
    eo = np.broadcast_to(evenodd, acc.shape) if np.ndim(evenodd) else np.full(acc.shape, bool(evenodd))
    rows = np.nonzero(eo.reshape(acc.shape[0], -1).any(axis=1))[0] if acc.ndim else []
    if len(rows):
        m = np.mod(a[rows], 2.0)
        out[rows] = np.where(eo[rows], np.where(m <= 1, m, 2 - m), out[rows])
    return out


def fill_cov_slope(acc: np.ndarray, evenodd: np.ndarray) -> np.ndarray:
    """d cov / d acc (zero on the flat parts)."""
    s = np.sign(acc)
    out = np.where(np.abs(acc) < 1, s, 0.0)
    eo = np.broadcast_to(evenodd, acc.shape)
    rows = np.nonzero(eo.reshape(acc.shape[0], -1).any(axis=1))[0]
    if len(rows):
        m = np.mod(np.abs(acc[rows]), 2.0)
        out[rows] = np.where(eo[rows], s[rows] * np.where(m < 1, 1.0, -1.0), out[rows])
    return out


# ---------------------------------------------------------------- strokes

def _ramp(v):
    return np.clip(v, 0, 1), ((v > 0) & (v < 1))


def stroke_cov(x0, y0, x1, y1, cx, cy, h, flags, cap, grad: bool = False):
    """Coverage of a pixel centre (cx, cy) by one stroke line; optionally partials [.., 5].

    Capped ends (butt, square) multiply by a ramp in the signed distance past the end along the
    whole line, so coverage is continuous at the end; round caps and joins use endpoint distance.
    """
    dx = x1 - x0
    dy = y1 - y0
    len2 = dx * dx + dy * dy
    ln = np.sqrt(len2)
    degen = ln < SMALL
    sl = np.where(degen, 1, ln)
    ux, uy = dx / sl, dy / sl
    wx, wy = cx - x0, cy - y0
    along = wx * ux + wy * uy  # distance from p0 along the line
    t = along / sl
    cross = ux * wy - uy * wx
    q = np.abs(cross)
    sgn = np.sign(cross)
    nx, ny = -uy * sgn, ux * sgn  # unit normal from the line towards c
    start_cap = (flags & LINE_START_CAP) != 0
    end_cap = (flags & LINE_END_CAP) != 0
    flat = cap != CAP_ROUND
    ext = np.where(cap == CAP_SQUARE, h, 0.0)
    before = t < 0
    after = t > 1
    use_end_dist = (before & ~(start_cap & flat)) | (after & ~(end_cap & flat))
    ex = np.where(after, x1, x0)
    ey = np.where(after, y1, y0)
    e = np.hypot(cx - ex, cy - ey)
    # Exact 1-D box-filter overlap of [−h, h] with the pixel: the ramp, capped at the width 2h.
    base_v = h + 0.5 - np.where(use_end_dist, e, q)
    base_thin = 2 * h < base_v
    base, base_on = _ramp(np.minimum(base_v, 2 * h))
    a_end = along - ln  # signed distance past p1
    a_start = -along  # signed distance past p0
    fe_on_cap = end_cap & flat
    fs_on_cap = start_cap & flat
    fe, fe_on = _ramp(ext + 0.5 - a_end)
    fs, fs_on = _ramp(ext + 0.5 - a_start)
    fe = np.where(fe_on_cap, fe, 1.0)
    fs = np.where(fs_on_cap, fs, 1.0)
    cov = base * fe * fs
    e0 = np.hypot(cx - x0, cy - y0)
    dot_thin = 2 * h < h + 0.5 - e0
    dot_v, dot_on = _ramp(np.minimum(h + 0.5 - e0, 2 * h))
    dot_ok = ~((start_cap | end_cap) & (cap == CAP_BUTT))
    cov = np.where(degen, np.where(dot_ok, dot_v, 0.0), cov)
    if not grad:
        return cov
    zero = np.zeros_like(cov)
    # d base / d(p0, p1, h)
    se = np.where(e > 0, e, 1)
    de_px, de_py = -(cx - ex) / se, -(cy - ey) / se  # d e / d endpoint
    g_base = [
        np.where(use_end_dist, np.where(after, 0, -de_px), (1 - t) * nx),
        np.where(use_end_dist, np.where(after, 0, -de_py), (1 - t) * ny),
        np.where(use_end_dist, np.where(after, -de_px, 0), t * nx),
        np.where(use_end_dist, np.where(after, -de_py, 0), t * ny),
        np.ones_like(cov),
    ]  # derivative of base_v (−de or −dq); dq/dp0 = −(1−t)n
    g_base[4] = np.where(base_thin, 2.0, 1.0)
    g_base = [np.where(base_on, np.where(base_thin & (k < 4), 0.0, g), zero) for k, g in enumerate(g_base)]
    r = q / sl
    # d(−a_end)/d(p0, p1): a_end = (c − p1)·d̂
    g_fe = [r * nx, r * ny, ux - r * nx, uy - r * ny, np.where(cap == CAP_SQUARE, 1.0, 0.0)]
    # d(−a_start): a_start = (p0 − c)·d̂
    g_fs = [-ux - r * nx, -uy - r * ny, r * nx, r * ny, np.where(cap == CAP_SQUARE, 1.0, 0.0)]
    fe_act = fe_on_cap & fe_on
    fs_act = fs_on_cap & fs_on
    out = []
    for k in range(5):
        g = g_base[k] * fe * fs
        g = g + np.where(fe_act, g_fe[k], 0) * base * fs
        g = g + np.where(fs_act, g_fs[k], 0) * base * fe
        out.append(g)
    # degenerate: round dot around p0
    se0 = np.where(e0 > 0, e0, 1)
    on = degen & dot_ok & dot_on
    on_pos = on & ~dot_thin
    dgen = [np.where(on_pos, (cx - x0) / se0, 0), np.where(on_pos, (cy - y0) / se0, 0), zero, zero,
            np.where(on, np.where(dot_thin, 2.0, 1.0), 0.0)]
    out = [np.where(degen, dgen[k], out[k]) for k in range(5)]
    return cov, out


@dataclass
class StrokeCands(FillCands):
    """(ref, row) candidates of stroke items (same layout as fills)."""


def stroke_candidates(tm: TileMap, lines, line_flags, items, item_width) -> StrokeCands:
    sel = np.nonzero(items[tm.tile_item[tm.ref_tile], 0] == KIND_STROKE)[0]
    line = tm.ref_line[sel]
    ln = lines[line]
    h = (np.asarray(item_width)[tm.tile_item[tm.ref_tile[sel]]] / 2).astype(np.float64)
    ty = tm.tile_ty[tm.ref_tile[sel]]
    lo = np.maximum(np.floor(np.minimum(ln[:, 1], ln[:, 3]) - h - 1), ty * TILE)
    hi = np.minimum(np.floor(np.maximum(ln[:, 1], ln[:, 3]) + h + 1), ty * TILE + TILE - 1)
    ref, row = expand_rows(sel, lo.astype(np.int64), hi.astype(np.int64))
    return StrokeCands(tm.ref_tile[ref], tm.ref_line[ref], row)


def _stroke_eval(lines, line_flags, items, item_width, item, line, px, row, grad=False):
    dt = lines.dtype
    ln = lines[line]
    col = lambda v: v[:, None]  # noqa: E731
    h = (np.asarray(item_width, dt)[item] / 2)
    cap = np.asarray(items)[item, 2]
    if px.ndim == 1:
        col = lambda v: v  # noqa: E731
        cy = row.astype(dt) + 0.5
    else:
        cy = row[:, None].astype(dt) + 0.5
    cx = px.astype(dt) + 0.5
    return stroke_cov(col(ln[:, 0]), col(ln[:, 1]), col(ln[:, 2]), col(ln[:, 3]), cx, cy, col(h),
                      col(np.asarray(line_flags)[line]), col(cap), grad=grad)


# ---------------------------------------------------------------- coverage of all path-tiles

@dataclass
class Coverage:
    cov: np.ndarray  # [PT, 256]
    acc: np.ndarray  # [PT, 256] fill winding accumulators (0 for strokes)
    fills: FillCands
    strokes: StrokeCands
    stroke_arg: np.ndarray  # [PT*256] index into stroke candidates ×16 (flattened), −1 if none
    tm: TileMap


def coverage(binned, lines, line_flags, items, item_width, for_backward: bool = False) -> Coverage:
    """Coverage of every pixel of every path-tile (the part of fine shared with backward); the
    stroke arg-max lines only ``for_backward``."""
    dt = float_dtype(lines)
    lines = np.asarray(lines, dt).reshape(-1, 4)
    items = np.asarray(items, np.int64).reshape(-1, 4)
    tm = tile_map(binned)
    npx = tm.pt_total * TILE * TILE
    fc = fill_candidates(tm, lines, items)
    acc = np.zeros(npx, np.float64)
    for sl in chunks(len(fc.line)):
        ln = lines[fc.line[sl]]
        contrib = fill_contrib(ln[:, 0:1], ln[:, 1:2], ln[:, 2:3], ln[:, 3:4], fc.px(tm, sl).astype(dt),
                               fc.row[sl, None].astype(dt))
        acc += np.bincount(fc.keys(sl).ravel(), contrib.ravel().astype(np.float64), minlength=npx)
    backdrop = np.asarray(binned["tile_backdrop"], np.float64).reshape(-1, TILE)
    acc = acc.reshape(-1, TILE, TILE) + backdrop[:, :, None]
    acc = acc.reshape(-1, TILE * TILE)
    kind = items[tm.tile_item, 0] if tm.pt_total else np.zeros(0, np.int64)
    cov = fill_cov_from_acc(acc, (kind == KIND_FILL_EVENODD)[:, None])
    flags = items[tm.tile_item, 2] if tm.pt_total else np.zeros(0, np.int64)
    aliased = ((flags & ITEM_ALIASED) != 0) & (kind != KIND_STROKE)  # shape-rendering: no AA
    if aliased.any():
        cov = np.where(aliased[:, None], (cov >= ALIAS_CUT).astype(cov.dtype), cov)
    # Strokes: max over lines; the arg-max (first in reference order) takes the gradient.
    sc = stroke_candidates(tm, lines, line_flags, items, item_width)
    smax = np.zeros(npx, np.float64)
    scov = []
    for sl in chunks(len(sc.line)):
        c = _stroke_eval(lines, line_flags, items, item_width, tm.tile_item[sc.tile[sl]], sc.line[sl],
                         sc.px(tm, sl), sc.row[sl])
        np.maximum.at(smax, sc.keys(sl).ravel(), c.ravel())
        if for_backward:
            scov.append(c)
    big = np.iinfo(np.int64).max
    arg = np.full(npx if for_backward else 0, big, np.int64)
    for sl, c in zip(chunks(len(sc.line)) if for_backward else [], scov, strict=True):
        key = sc.keys(sl).ravel()
        c = c.ravel()
        idx = np.nonzero((c == smax[key]) & (c > 0))[0]
        np.minimum.at(arg, key[idx], idx + sl.start * TILE)
    del scov
    arg[arg == big] = -1
    is_stroke = (kind == KIND_STROKE)[:, None]
    cov = np.where(is_stroke, smax.reshape(-1, TILE * TILE), cov)
    acc = np.where(is_stroke, 0.0, acc)
    return Coverage(cov.astype(dt), acc, fc, sc, arg, tm)


# ---------------------------------------------------------------- paints and composite

def paint_colors(rec: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Straight RGBA [h, w, 4] of a gradient record at pixel centres xs [w], ys [h]."""
    rec = np.asarray(rec, np.float64)
    a, b, c, d, e, f = rec[PAINT_AFFINE:PAINT_AFFINE + 6]
    gx = a * xs[None, :] + c * ys[:, None] + e
    gy = b * xs[None, :] + d * ys[:, None] + f
    if int(rec[0]) == PAINT_LINEAR:
        x1, y1, x2, y2 = rec[PAINT_COORDS:PAINT_COORDS + 4]
        vx, vy = x2 - x1, y2 - y1
        den = vx * vx + vy * vy
        t = ((gx - x1) * vx + (gy - y1) * vy) / den if den > 0 else np.zeros_like(gx)
    else:
        cx, cy, r, fx, fy, fr = rec[PAINT_COORDS:PAINT_COORDS + 6]
        dr = r - fr  # SVG 2's focal radius fr: circles f + t (c - f), radius fr + t dr
        dfx, dfy = gx - fx, gy - fy
        cdx, cdy = cx - fx, cy - fy
        qa = cdx * cdx + cdy * cdy - dr * dr
        qb = dfx * cdx + dfy * cdy + fr * dr
        qc = dfx * dfx + dfy * dfy - fr * fr
        if r <= 0:
            t = np.ones_like(gx)
        elif abs(qa) < 1e-12:
            t = np.where(qb != 0, qc / (2 * np.where(qb != 0, qb, 1)), 0.0)
        else:
            t = (qb - np.sqrt(np.maximum(qb * qb - qa * qc, 0))) / qa
    spread = int(rec[1])
    if spread == SPREAD_REFLECT:
        m = np.mod(t, 2.0)
        t = np.where(m > 1, 2 - m, m)
    elif spread == SPREAD_REPEAT:
        t = t - np.floor(t)
    # pad keeps t: below the first offset the first colour, from the last one the last; between,
    # the interval [o_k, o_k+1) holding t (a repeated offset: the later stop wins), as the shader
    n = max(int(rec[2]), 1)
    offs = rec[PAINT_STOP_OFFSETS:PAINT_STOP_OFFSETS + n]
    cols = rec[PAINT_STOP_COLORS:PAINT_STOP_COLORS + 4 * n].reshape(n, 4)
    k = np.searchsorted(offs, t, side="right") - 1
    k0 = np.clip(k, 0, max(n - 2, 0))
    k1 = np.minimum(k0 + 1, n - 1)
    span = offs[k1] - offs[k0]
    s = np.clip((t - offs[k0]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    out = cols[k0] + s[..., None] * (cols[k1] - cols[k0])
    out = np.where((k < 0)[..., None], cols[0], out)
    return np.where((k >= n - 1)[..., None], cols[n - 1], out)


def item_region(bbox_row: np.ndarray) -> tuple[slice, slice, int, int]:
    tx0, ty0, tx1, ty1 = (int(v) for v in bbox_row)
    return slice(ty0 * TILE, ty1 * TILE), slice(tx0 * TILE, tx1 * TILE), ty1 - ty0, tx1 - tx0


def tiles_to_region(tiles: np.ndarray, nty: int, ntx: int) -> np.ndarray:
    return tiles.reshape(nty, ntx, TILE, TILE).transpose(0, 2, 1, 3).reshape(nty * TILE, ntx * TILE)


def region_to_tiles(region: np.ndarray, nty: int, ntx: int) -> np.ndarray:
    return region.reshape(nty, TILE, ntx, TILE).transpose(0, 2, 1, 3).reshape(nty * ntx, TILE * TILE)


def item_rgba(k: int, items, item_color, paints, bbox_row, shape) -> np.ndarray:
    """Per-pixel straight RGBA of item k over its region (solid colour broadcast or a paint)."""
    col = np.asarray(item_color[k], np.float64)
    paint = int(items[k, 1])
    if paint < 0:
        return np.broadcast_to(col, shape + (4,))
    tx0, ty0 = int(bbox_row[0]), int(bbox_row[1])
    xs = tx0 * TILE + np.arange(shape[1]) + 0.5
    ys = ty0 * TILE + np.arange(shape[0]) + 0.5
    rgba = paint_colors(paints[paint], xs, ys)
    rgba[..., 3] *= col[3]
    return rgba


def fine(binned, lines, line_flags, items, item_color, item_width, paints, width, height, mode=0):
    """Premultiplied RGBA image [H, W, 4] (mode 0), topmost item ids [H, W] (mode 1), or the image
    with a fifth channel [H, W, 5] (mode 2): the alpha of the same items drawn opaque white without
    paints, 1 - prod(1 - cov), the covered fraction diffvg's colour convention divides by."""
    dt = float_dtype(lines)
    items = np.asarray(items, np.int64).reshape(-1, 4)
    item_color = np.asarray(item_color, np.float64).reshape(-1, 4)
    cv = coverage(binned, lines, line_flags, items, item_width)
    bbox = np.asarray(binned["item_bbox"], np.int64).reshape(-1, 4)
    off = np.asarray(binned["item_tile_offset"], np.int64)
    ty_n, tx_n = -(-height // TILE), -(-width // TILE)
    if mode == 1:
        if (items[:, 0] >= KIND_BEGIN_LAYER).any():
            raise ValueError("layer markers are drawn in mode 0 only")
        ids = np.full((ty_n * TILE, tx_n * TILE), -1, np.int32)
        for k in range(items.shape[0]):
            ys, xs, nty, ntx = item_region(bbox[k])
            if nty * ntx == 0:
                continue
            c = tiles_to_region(cv.cov[off[k]:off[k] + nty * ntx], nty, ntx)
            ids[ys, xs] = np.where(c > 0.5, k, ids[ys, xs])
        return ids[:height, :width]
    img = np.zeros((ty_n * TILE, tx_n * TILE, 5 if mode == 2 else 4), np.float64)
    stack: list[np.ndarray] = []  # the blend stack of layer markers (the whole canvas per level)
    for k in range(items.shape[0]):
        if items[k, 0] >= KIND_BEGIN_LAYER:
            if mode == 2:
                raise ValueError("layer markers are drawn in mode 0 only")
            img[..., :4] = layer_step(stack, img[..., :4], items[k], item_color[k])
            continue
        ys, xs, nty, ntx = item_region(bbox[k])
        if nty * ntx == 0:
            continue
        c = tiles_to_region(cv.cov[off[k]:off[k] + nty * ntx], nty, ntx).astype(np.float64)
        rgba = item_rgba(k, items, item_color, paints, bbox[k], c.shape)
        alpha = rgba[..., 3] * c
        src = np.concatenate([rgba[..., :3] * alpha[..., None], alpha[..., None]], axis=-1)
        img[ys, xs, :4] = src + (1 - alpha[..., None]) * img[ys, xs, :4]
        if mode == 2:
            img[ys, xs, 4] = c + (1 - c) * img[ys, xs, 4]
    return img[:height, :width].astype(dt)


def layer_step(stack: list[np.ndarray], buf: np.ndarray, item: np.ndarray, color: np.ndarray) -> np.ndarray:
    """One layer marker on the premultiplied canvas ``buf`` (float64 [H, W, 4]): a BEGIN pushes
    it and starts a transparent one; END_LAYER blends the faded buffer onto the popped one;
    END_MASK multiplies the popped buffer by the buffer's luminance or alpha (contract.py).
    The math is ``blend.py``'s, as composite.py's; the shader draws only the tiles of the
    layer's box, which equals this whole-canvas step (a transparent layer blends to identity)."""
    kind = int(item[0])
    if kind in (KIND_BEGIN_LAYER, KIND_BEGIN_MASK):
        stack.append(buf.copy())
        return np.zeros_like(buf)
    below = stack.pop()
    if kind == KIND_END_MASK:
        return below * mask_value(buf, "alpha" if int(item[2]) == MASK_ALPHA else "luminance")
    return blend(_OPS, buf * float(color[0]), below, BLEND_MODES[int(item[2])])
