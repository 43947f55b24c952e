"""Stage 2, numpy twin of ``binning_count.comp`` / ``binning_fill.comp`` / ``backdrop.comp``.

Sorts lines into 16×16 tiles per draw item and precomputes each path-tile's backdrop (the
winding that lines wholly left of the tile contribute to each of its rows), so that the fine
stage only looks at the lines that cross a tile.

:func:`binning` computes the whole stage in one vectorized pass; :func:`binning_count`,
:func:`binning_fill` and :func:`backdrop` are the parts of its result that each shader writes
(the twins the stage table pairs with the shaders), not second implementations.
"""

from __future__ import annotations

import numpy as np

from .contract import KIND_EVENODD, KIND_NONZERO, KIND_STROKE, TILE
from .tessellate import float_dtype

KIND_FILL_NONZERO, KIND_FILL_EVENODD = KIND_NONZERO, KIND_EVENODD


def tile_index(v: np.ndarray, hi: int) -> np.ndarray:
    """floor(v / 16) as int, clamped in float first so that huge coordinates cannot overflow."""
    with np.errstate(invalid="ignore"):
        q = np.clip(np.asarray(v, dtype=np.float64) / TILE, -2.0, hi + 2.0)
    return np.floor(np.nan_to_num(q, nan=-2.0)).astype(np.int64)


def line_reach(lines: np.ndarray, line_item: np.ndarray, items: np.ndarray,
               item_width: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per line: reach bbox [L, 4] (minx, miny, maxx, maxy) and whether its item is a stroke."""
    ln = np.asarray(lines, dtype=np.float64).reshape(-1, 4)
    stroke = np.asarray(items)[line_item, 0] == KIND_STROKE if len(ln) else np.zeros(0, bool)
    pad = np.where(stroke, np.asarray(item_width, np.float64)[line_item] / 2 + 1, 0.0) if len(ln) else 0.0
    minx = np.minimum(ln[:, 0], ln[:, 2]) - pad
    maxx = np.maximum(ln[:, 0], ln[:, 2]) + pad
    miny = np.minimum(ln[:, 1], ln[:, 3]) - pad
    maxy = np.maximum(ln[:, 1], ln[:, 3]) + pad
    return np.stack([minx, miny, maxx, maxy], axis=1), stroke


def binning(lines: np.ndarray, line_seg: np.ndarray, line_flags: np.ndarray, seg_item: np.ndarray,
            items: np.ndarray, item_width: np.ndarray, width: int, height: int) -> dict[str, np.ndarray]:
    """Lines → per-item tile bboxes, per-path-tile sorted line references and backdrops."""
    dt = float_dtype(lines)
    ln = np.asarray(lines).reshape(-1, 4)
    items = np.asarray(items, dtype=np.int32).reshape(-1, 4)
    n_items = items.shape[0]
    tx_n, ty_n = -(-width // TILE), -(-height // TILE)
    line_item = np.asarray(seg_item, dtype=np.int64)[np.asarray(line_seg, dtype=np.int64)]
    reach, stroke = line_reach(ln, line_item, items, item_width)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(ln).all(axis=1) & np.isfinite(reach).all(axis=1)
        rows_in = (reach[:, 3] >= 0) & (reach[:, 1] < height)
        keep = finite & rows_in & (reach[:, 0] < width) & ~(stroke & (reach[:, 2] < 0))
        # Fill lines right of the canvas: no references, but their rows reach column TX−1 of the
        # bbox (a fill wider than the canvas keeps only its left edge otherwise).
        right = finite & rows_in & ~stroke & (reach[:, 0] >= width)
    # "Clamped to column 0": a fill line's x is clamped to ≥ 0 before the tile formulas.
    reach[:, 0] = np.where(stroke, reach[:, 0], np.maximum(reach[:, 0], 0))
    reach[:, 2] = np.where(stroke, reach[:, 2], np.maximum(reach[:, 2], 0))
    kept = np.nonzero(keep)[0]
    r = reach[kept]
    it = line_item[kept]
    c0 = tile_index(r[:, 0], tx_n)
    c1 = tile_index(r[:, 2], tx_n)
    b0 = tile_index(r[:, 1], ty_n)
    b1 = tile_index(r[:, 3], ty_n)

    # Item bboxes: union of reaches, clipped to the grid (half-open).
    rt = np.nonzero(right)[0]
    all_it = np.concatenate([it, line_item[rt]])
    big = np.iinfo(np.int64).max
    lo_x = np.full(n_items, big, np.int64)
    lo_y = np.full(n_items, big, np.int64)
    hi_x = np.full(n_items, -big, np.int64)
    hi_y = np.full(n_items, -big, np.int64)
    edge = np.full(len(rt), tx_n - 1, np.int64)
    np.minimum.at(lo_x, all_it, np.concatenate([c0, edge]))
    np.minimum.at(lo_y, all_it, np.concatenate([b0, tile_index(reach[rt, 1], ty_n)]))
    np.maximum.at(hi_x, all_it, np.concatenate([c1, edge]))
    np.maximum.at(hi_y, all_it, np.concatenate([b1, tile_index(reach[rt, 3], ty_n)]))
    has = np.zeros(n_items, bool)
    has[all_it] = True
    bbox = np.zeros((n_items, 4), np.int64)
    bbox[has, 0] = np.clip(lo_x[has], 0, tx_n)
    bbox[has, 1] = np.clip(lo_y[has], 0, ty_n)
    bbox[has, 2] = np.clip(hi_x[has] + 1, 0, tx_n)
    bbox[has, 3] = np.clip(hi_y[has] + 1, 0, ty_n)
    ntx = np.maximum(bbox[:, 2] - bbox[:, 0], 0)
    nty = np.maximum(bbox[:, 3] - bbox[:, 1], 0)
    n_tiles = ntx * nty
    item_tile_offset = np.zeros(n_items, np.int64)
    if n_items:
        item_tile_offset[1:] = np.cumsum(n_tiles)[:-1]
    pt_total = int(n_tiles.sum())

    # Per-line tile ranges, clamped into the item bbox.
    ok = n_tiles[it] > 0
    kept, it, c0, c1, b0, b1 = kept[ok], it[ok], c0[ok], c1[ok], b0[ok], b1[ok]
    bx0, by0, bx1, by1 = (bbox[it, k] for k in range(4))
    c0 = np.clip(c0, bx0, bx1 - 1)
    c1 = np.clip(c1, bx0, bx1 - 1)
    b0 = np.clip(b0, by0, by1 - 1)
    b1 = np.clip(b1, by0, by1 - 1)
    ncol = c1 - c0 + 1
    nrow = b1 - b0 + 1
    cnt = ncol * nrow
    ref_line_local = np.repeat(np.arange(len(kept)), cnt)
    k = np.arange(int(cnt.sum()), dtype=np.int64) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    rr = k // ncol[ref_line_local]
    cc = k % ncol[ref_line_local]
    ref_b = b0[ref_line_local] + rr
    ref_c = c0[ref_line_local] + cc
    ref_it = it[ref_line_local]
    ref_pt = item_tile_offset[ref_it] + (ref_b - bbox[ref_it, 1]) * ntx[ref_it] + (ref_c - bbox[ref_it, 0])
    ref_line = kept[ref_line_local]
    order = np.lexsort((ref_line, ref_pt))
    tile_refs = ref_line[order].astype(np.int32)
    counts = np.bincount(ref_pt, minlength=pt_total) if pt_total else np.zeros(0, np.int64)
    tile_start = np.zeros(pt_total + 1, np.int64)
    tile_start[1:] = np.cumsum(counts)

    fill = (items[it, 0] != KIND_STROKE) & (c1 + 1 < bx1)
    backdrop = backdrop_rows(ln, kept[fill], it[fill], c1[fill], b0[fill], b1[fill], bbox,
                             item_tile_offset, pt_total)
    return {
        "item_bbox": bbox.astype(np.int32),
        "item_tile_offset": item_tile_offset.astype(np.int32),
        "tile_start": tile_start.astype(np.int32),
        "tile_refs": tile_refs,
        "tile_backdrop": backdrop.astype(dt),
    }


def backdrop_rows(lines: np.ndarray, line_idx: np.ndarray, line_item: np.ndarray, c_max: np.ndarray,
                  b0: np.ndarray, b1: np.ndarray, bbox: np.ndarray, item_tile_offset: np.ndarray,
                  pt_total: int) -> np.ndarray:
    """Backdrops [PT, 16] of fill lines ``line_idx`` (with c_max + 1 < tx1 and bands b0..b1):
    ``delta[c_max + 1] += dy`` per row, then an inclusive prefix sum along each tile row."""
    backdrop = np.zeros((pt_total, TILE), np.float64)
    if len(line_idx) == 0:
        return backdrop
    ln = np.asarray(lines)
    ntx = np.maximum(bbox[:, 2] - bbox[:, 0], 0)
    y0 = ln[line_idx, 1].astype(np.float64)
    y1 = ln[line_idx, 3].astype(np.float64)
    with np.errstate(invalid="ignore"):
        row_lo = np.maximum(np.floor(np.minimum(y0, y1)), b0 * TILE).astype(np.int64)
        row_hi = np.minimum(np.floor(np.maximum(y0, y1)), b1 * TILE + TILE - 1).astype(np.int64)
    nr = np.maximum(row_hi - row_lo + 1, 0)
    j = np.repeat(np.arange(len(line_idx)), nr)
    row = row_lo[j] + np.arange(int(nr.sum())) - np.repeat(np.cumsum(nr) - nr, nr)
    yy = row.astype(np.float64)
    dy = np.clip(y1[j], yy, yy + 1) - np.clip(y0[j], yy, yy + 1)
    itf = line_item[j]
    band = row // TILE
    col = c_max[j] + 1
    pt = item_tile_offset[itf] + (band - bbox[itf, 1]) * ntx[itf] + (col - bbox[itf, 0])
    np.add.at(backdrop, (pt, row % TILE), dy)
    # Inclusive prefix sum over the columns of each (item, band) run of tiles.
    csum = np.cumsum(backdrop, axis=0)
    pt_all = np.arange(pt_total)
    item_of = np.searchsorted(item_tile_offset, pt_all, side="right") - 1
    run_start = pt_all - (pt_all - item_tile_offset[item_of]) % np.maximum(ntx[item_of], 1)
    before = np.where(run_start[:, None] > 0, csum[np.maximum(run_start - 1, 0)], 0.0)
    return csum - before


def binning_count(lines: np.ndarray, line_seg: np.ndarray, seg_item: np.ndarray, items: np.ndarray,
                  item_width: np.ndarray, width: int, height: int) -> dict[str, np.ndarray]:
    """What ``binning_count.comp`` writes: PASS 0 the item tile bboxes [I, 4] (empty ones zeroed,
    as the host does), PASS 1 the reference count of every path-tile [PT]."""
    b = binning(lines, line_seg, None, seg_item, items, item_width, width, height)
    return {"item_bbox": b["item_bbox"], "item_tile_offset": b["item_tile_offset"],
            "tile_count": np.diff(b["tile_start"]).astype(np.int32)}


def binning_fill(lines: np.ndarray, line_seg: np.ndarray, seg_item: np.ndarray, items: np.ndarray,
                 item_width: np.ndarray, width: int, height: int) -> dict[str, np.ndarray]:
    """What ``binning_fill.comp`` writes: the reference lists ``tile_refs`` [R] delimited by
    ``tile_start`` [PT + 1]. The shader writes each list in arrival order; ``backdrop.comp``
    sorts it ascending, the order given here."""
    b = binning(lines, line_seg, None, seg_item, items, item_width, width, height)
    return {"tile_start": b["tile_start"], "tile_refs": b["tile_refs"]}


def backdrop(lines: np.ndarray, line_seg: np.ndarray, seg_item: np.ndarray, items: np.ndarray,
             item_width: np.ndarray, width: int, height: int) -> dict[str, np.ndarray]:
    """What ``backdrop.comp`` writes: the sorted ``tile_refs`` [R] and ``tile_backdrop`` [PT, 16]."""
    b = binning(lines, line_seg, None, seg_item, items, item_width, width, height)
    return {"tile_refs": b["tile_refs"], "tile_backdrop": b["tile_backdrop"]}
