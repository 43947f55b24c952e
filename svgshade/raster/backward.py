"""Stage 4, numpy twin of ``backward_prep.comp`` (:func:`backward_prep`), ``backward.comp``
(:func:`backward`) and ``reduce.comp`` (:func:`reduce`): gradients of the image w.r.t. line
endpoints, item colours and stroke widths (reduced with ``np.add.at``-style sums)."""

from __future__ import annotations

import numpy as np

from .binning import backdrop_rows
from .blend import LUMA, TorchOps, blend, mask_value
from .contract import (
    ALPHA_OPAQUE,
    BLEND_MODES,
    KIND_BEGIN_LAYER,
    KIND_BEGIN_MASK,
    KIND_END_LAYER,
    KIND_END_MASK,
    KIND_EVENODD,
    KIND_STROKE,
    MASK_ALPHA,
    PAINT_STRIDE,
    SNAP_LIMIT,
    SNAP_SHIFT,
    TILE,
)
from .fine import (
    _stroke_eval,
    chunks,
    coverage,
    fill_contrib,
    fill_cov_slope,
    item_region,
    item_rgba,
    layer_step,
    region_to_tiles,
    tile_map,
    tiles_to_region,
)
from .paint_grad import paint_record_grad
from .tessellate import float_dtype

SHIFT = SNAP_SHIFT  # px, see backward()
KIND_FILL_EVENODD = KIND_EVENODD


def backward(binned, lines, line_flags, items, item_color, item_width, paints, width, height, grad_image,
             paint_grad: bool = False):
    """dL/d(lines, item_color, item_width) from dL/d(premultiplied image) [H, W, 4], or from
    dL/d(fine's mode 2 output) [H, W, 5]: its fifth channel, the opaque-white coverage alpha
    C = 1 - prod(1 - cov), adds dL/dC · dC/dcov to every item's coverage gradient. With
    ``paint_grad`` also ``grad_paints`` [G, PAINT_STRIDE], dL/d(paint records) (paint_grad.py)."""
    dt = float_dtype(lines)
    # Coordinates that are multiples of 1/2 px (pixel-aligned geometry) sit on kinks (f at u = 0/1,
    # row clamps, cov at acc = 0/1, stroke ramps) where only one-sided derivatives exist and the
    # strict rules of the contract give zero. They are moved by +SHIFT before the partials are
    # evaluated: the (+x, +y) one-sided derivative. Other coordinates are untouched. The forward's
    # tile structure is kept; backdrops are recomputed for the moved lines.
    lines = snap_shift(np.asarray(lines, dt).reshape(-1, 4))
    n_lines = lines.shape[0]
    items = np.asarray(items, np.int64).reshape(-1, 4)
    n_items = items.shape[0]
    item_color = np.asarray(item_color, np.float64).reshape(-1, 4)
    binned = shifted_backdrop(binned, lines, items)
    cv = coverage(binned, lines, line_flags, items, item_width, for_backward=True)
    tm = cv.tm
    bbox = np.asarray(binned["item_bbox"], np.int64).reshape(-1, 4)
    off = np.asarray(binned["item_tile_offset"], np.int64)
    ty_n, tx_n = -(-height // TILE), -(-width // TILE)
    gin = np.asarray(grad_image, np.float64)
    n_ch = 5 if gin.ndim == 3 and gin.shape[-1] == 5 else 4
    g = np.zeros((ty_n * TILE, tx_n * TILE, 4), np.float64)
    g[:height, :width] = gin.reshape(height, width, n_ch)[..., :4]
    gq = None
    if n_ch == 5:
        gq = np.zeros(g.shape[:2])
        gq[:height, :width] = gin[..., 4]
        img_q = np.zeros(g.shape[:2])
        trans_q = np.ones(g.shape[:2])

    # Composite bottom-up, keeping what backward needs per item region (and per layer marker:
    # the buffers its END combines, whole-canvas, as fine.layer_step).
    img = np.zeros_like(g)
    saved: list[tuple | None] = []
    below_q: list[np.ndarray | None] = []
    layered = bool((items[:, 0] >= KIND_BEGIN_LAYER).any()) if n_items else False
    if layered and gq is not None:
        raise ValueError("layer markers are drawn in mode 0 only")
    stack: list[np.ndarray] = []
    for k in range(n_items):
        if items[k, 0] >= KIND_BEGIN_LAYER:
            popped = stack[-1] if items[k, 0] in (KIND_END_LAYER, KIND_END_MASK) else None
            saved.append((img, popped))  # an END's (buffer it closes, buffer below)
            img = layer_step(stack, img, items[k], item_color[k])
            below_q.append(None)
            continue
        ys, xs, nty, ntx = item_region(bbox[k])
        if nty * ntx == 0:
            saved.append(None)
            below_q.append(None)
            continue
        c = tiles_to_region(cv.cov[off[k]:off[k] + nty * ntx], nty, ntx).astype(np.float64)
        rgba = item_rgba(k, items, item_color, paints, bbox[k], c.shape)
        alpha = rgba[..., 3] * c
        below = img[ys, xs].copy()
        src = np.concatenate([rgba[..., :3] * alpha[..., None], alpha[..., None]], axis=-1)
        img[ys, xs] = src + (1 - alpha[..., None]) * below
        saved.append((c, rgba, alpha, below))
        if gq is not None:
            below_q.append(img_q[ys, xs].copy())
            img_q[ys, xs] = c + (1 - c) * below_q[-1]

    # Top-down: transmittance of the items above, colour and coverage gradients. With layers
    # ``adj`` is dL/d(the buffer) at the last marker passed (dL/d(image) without any) and an
    # item's adjoint is its transmittance within its buffer times that; a marker folds the
    # transmittance into ``adj`` and steps the adjoint through its blend or mask.
    adj = g
    adj_stack: list[np.ndarray] = []
    trans = np.ones(g.shape[:2])
    grad_color = np.zeros((n_items, 4), np.float64)
    paints_a = np.asarray(paints, np.float64).reshape(-1, PAINT_STRIDE)
    grad_paints = np.zeros(paints_a.shape, np.float64)
    dcov = np.zeros((tm.pt_total, TILE * TILE), np.float64)
    for k in range(n_items - 1, -1, -1):
        if saved[k] is None:
            continue
        if items[k, 0] >= KIND_BEGIN_LAYER:
            adj = layer_step_grad(adj_stack, trans[..., None] * adj, items[k], item_color[k], saved[k],
                                  grad_color[k])
            trans = np.ones(g.shape[:2])
            continue
        ys, xs, nty, ntx = item_region(bbox[k])
        c, rgba, alpha, below = saved[k]
        tk = trans[ys, xs]
        gk = adj[ys, xs]
        chat = np.concatenate([rgba[..., :3], np.ones(c.shape + (1,))], axis=-1)
        d_alpha = tk * np.sum(gk * (chat - below), axis=-1)
        if items[k, 1] < 0:
            grad_color[k, :3] = np.sum((tk * alpha)[..., None] * gk[..., :3], axis=(0, 1))
            grad_color[k, 3] = np.sum(d_alpha * c)
        elif paint_grad:
            # dL/d(straight paint colour): rgb as a flat colour's, alpha through a = pc.a · col.a · cov
            dpc = np.concatenate([(tk * alpha)[..., None] * gk[..., :3],
                                  (d_alpha * c * item_color[k, 3])[..., None]], axis=-1)
            yy, xx = np.nonzero(np.any(dpc != 0, axis=-1))
            if len(yy):
                p = int(items[k, 1])
                grad_paints[p] += paint_record_grad(paints_a[p], xs.start + xx + 0.5, ys.start + yy + 0.5,
                                                    dpc[yy, xx])
        d_cov = d_alpha * rgba[..., 3]
        if gq is not None:
            tq = trans_q[ys, xs]
            d_cov = d_cov + gq[ys, xs] * tq * (1 - below_q[k])
            trans_q[ys, xs] = np.where(c >= ALPHA_OPAQUE, 0.0, tq * (1 - c))
        dcov[off[k]:off[k] + nty * ntx] = region_to_tiles(d_cov, nty, ntx)
        trans[ys, xs] = np.where(alpha >= ALPHA_OPAQUE, 0.0, tk * (1 - alpha))

    grad_lines = np.zeros((n_lines, 4), np.float64)
    grad_width = np.zeros(n_items, np.float64)
    kind = items[tm.tile_item, 0] if tm.pt_total else np.zeros(0, np.int64)

    # Fills: d acc, spread to the ref lines' partials and to the backdrop.
    dacc = dcov * fill_cov_slope(cv.acc, (kind == KIND_FILL_EVENODD)[:, None])
    dacc = np.where((kind == KIND_STROKE)[:, None], 0.0, dacc)
    fc = cv.fills
    dacc_rows = dacc.reshape(-1, TILE, TILE)
    for sl in chunks(len(fc.line)):
        ln = lines[fc.line[sl]]
        _, parts = fill_contrib(ln[:, 0:1], ln[:, 1:2], ln[:, 2:3], ln[:, 3:4], fc.px(tm, sl).astype(dt),
                                fc.row[sl, None].astype(dt), grad=True)
        w = dacc_rows[fc.tile[sl], fc.row[sl] % TILE]  # [n, 16]
        for j in range(4):
            grad_lines[:, j] += np.bincount(fc.line[sl], np.sum(w * parts[j], axis=1), minlength=n_lines)
    reduce(binned, tm, lines, items, bbox, off, dacc, grad_lines)

    # Strokes: the arg-max line of each pixel takes dL/dcov.
    sc = cv.strokes
    hit = np.nonzero(cv.stroke_arg >= 0)[0]
    if len(hit):
        cand = cv.stroke_arg[hit]
        ci, xi = cand // TILE, cand % TILE
        line = sc.line[ci]
        item = tm.tile_item[sc.tile[ci]]
        px = tm.tile_tx[sc.tile[ci]] * TILE + xi
        _, parts = _stroke_eval(lines, line_flags, items, np.asarray(item_width, dt), item, line,
                                px, sc.row[ci], grad=True)
        w = dcov.ravel()[hit]
        for j in range(4):
            grad_lines[:, j] += np.bincount(line, w * parts[j], minlength=n_lines)
        grad_width += 0.5 * np.bincount(item, w * parts[4], minlength=n_items)
    out = {"grad_lines": grad_lines.astype(dt), "grad_color": grad_color.astype(dt),
           "grad_width": grad_width.astype(dt)}
    if paint_grad:
        out["grad_paints"] = grad_paints.astype(dt)
    return out


def snap_shift(lines: np.ndarray) -> np.ndarray:
    """Coordinates that are exact multiples of 1/2 get +SHIFT (see ``backward``)."""
    with np.errstate(invalid="ignore"):
        on_grid = np.isfinite(lines) & (np.abs(lines) < SNAP_LIMIT) & (lines * 2 == np.round(lines * 2))
    return np.where(on_grid, lines + lines.dtype.type(SHIFT), lines)


def backward_prep(tm, items: np.ndarray, n_lines: int) -> dict[str, np.ndarray]:
    """Per line, read from its references (as ``backward_prep.comp`` mode 0): ``line_item`` [L]
    (-1 without references) and ``line_cmax`` [L], its largest tile column (-1 without); and the
    first / last tile row band ``line_b0`` / ``line_b1`` (mode 1 moves the backdrops there).
    ``fill`` [L] marks the lines of fill items (the only ones with a backdrop)."""
    cmax = np.full(n_lines, -1, np.int64)
    b0 = np.full(n_lines, np.iinfo(np.int64).max, np.int64)
    b1 = np.full(n_lines, -1, np.int64)
    litem = np.full(n_lines, -1, np.int64)
    rl, rt = tm.ref_line, tm.ref_tile
    np.maximum.at(cmax, rl, tm.tile_tx[rt])
    np.minimum.at(b0, rl, tm.tile_ty[rt])
    np.maximum.at(b1, rl, tm.tile_ty[rt])
    litem[rl] = tm.tile_item[rt]
    fill = litem >= 0
    if fill.any():
        fill &= np.asarray(items)[np.maximum(litem, 0), 0] != KIND_STROKE
    return {"line_item": litem, "line_cmax": cmax, "line_b0": b0, "line_b1": b1, "fill": fill}


def shifted_backdrop(binned, lines, items) -> dict:
    """``binned`` with ``tile_backdrop`` recomputed for ``lines`` on the same tile structure
    (each fill line's item, last column and bands are read from its references)."""
    tm = tile_map(binned)
    bbox = np.asarray(binned["item_bbox"], np.int64).reshape(-1, 4)
    off = np.asarray(binned["item_tile_offset"], np.int64)
    prep = backward_prep(tm, items, lines.shape[0])
    litem, cmax = prep["line_item"], prep["line_cmax"]
    idx = np.nonzero(prep["fill"])[0]
    idx = idx[cmax[idx] + 1 < bbox[litem[idx], 2]]
    bd = backdrop_rows(lines, idx, litem[idx], cmax[idx], prep["line_b0"][idx], prep["line_b1"][idx],
                       bbox, off, tm.pt_total)
    return dict(binned, tile_backdrop=bd)


def reduce(binned, tm, lines, items, bbox, off, dacc, grad_lines) -> None:
    """Twin of ``reduce.comp``'s per-line half: lines left of a tile shift its backdrop, so add
    d/dy0, d/dy1 from the row sums of dacc to the right into ``grad_lines`` (in place). (The
    shader's other half, summing the fallback's slots, is the ``np.bincount`` in :func:`backward`.)"""
    if tm.pt_total == 0 or len(tm.ref_line) == 0:
        return
    row_sum = dacc.reshape(-1, TILE, TILE).sum(axis=2)  # G[t][r]
    # Suffix sums over the columns of each (item, band) run: S[t] = sum of G over tiles c' >= c.
    ntx = np.maximum(bbox[tm.tile_item, 2] - bbox[tm.tile_item, 0], 1)
    run_end = tm.tile_ty * 0 + off[tm.tile_item] + (tm.tile_ty - bbox[tm.tile_item, 1] + 1) * ntx
    csuf = np.zeros((tm.pt_total + 1, TILE))
    csuf[:-1] = np.cumsum(row_sum[::-1], axis=0)[::-1]
    suffix = csuf[:-1] - csuf[run_end]
    # Per fill line: its item and c_max from its references.
    prep = backward_prep(tm, items, lines.shape[0])
    if not prep["fill"].any():
        return
    litem, cmax = prep["line_item"], prep["line_cmax"]
    has = np.nonzero(prep["fill"])[0]
    it = litem[has]
    col = cmax[has] + 1
    ok = col < bbox[it, 2]
    has, it, col = has[ok], it[ok], col[ok]
    for j, sign in ((1, -1.0), (3, 1.0)):
        y = lines[has, j].astype(np.float64)
        with np.errstate(invalid="ignore"):
            fy = np.floor(y)
        inside = (y > fy) & np.isfinite(y)
        row = np.where(inside, fy, -1).astype(np.int64)
        band = row // TILE
        sel = inside & (band >= bbox[it, 1]) & (band < bbox[it, 3]) & (row >= 0)
        its = it[sel]
        pt = off[its] + (band[sel] - bbox[its, 1]) * ntx_of(bbox, its) + (col[sel] - bbox[its, 0])
        np.add.at(grad_lines[:, j], has[sel], sign * suffix[pt, row[sel] % TILE])


def ntx_of(bbox: np.ndarray, it: np.ndarray) -> np.ndarray:
    return np.maximum(bbox[it, 2] - bbox[it, 0], 1)


def layer_step_grad(adj_stack: list[np.ndarray], adj: np.ndarray, item: np.ndarray, color: np.ndarray,
                    saved: tuple, grad_color: np.ndarray) -> np.ndarray:
    """The adjoint through one marker, top-down (the reverse of ``fine.layer_step``): ``adj`` is
    dL/d(the buffer after the marker); returns dL/d(the buffer before it) and writes the layer
    opacity's gradient into ``grad_color[0]`` (END_LAYER: opacity is item_color[0]).

    An END's adjoint of the buffer below is kept on ``adj_stack`` until its BEGIN; the blend's
    vector-Jacobian products come from autograd over ``blend.py``'s formula (float64), the one
    the forward evaluates, so no blend mode's derivative is written by hand."""
    kind = int(item[0])
    if kind in (KIND_BEGIN_LAYER, KIND_BEGIN_MASK):
        return adj_stack.pop()  # the layer's own transparent start has no inputs
    top, below = saved
    if kind == KIND_END_MASK:
        alpha = int(item[2]) == MASK_ALPHA
        m = mask_value(top, "alpha" if alpha else "luminance")
        adj_stack.append(adj * m)
        dm = np.sum(adj * below, axis=-1, keepdims=True)
        dvalue = np.array([0.0, 0.0, 0.0, 1.0]) if alpha else np.array([*LUMA, 0.0])
        return dm * dvalue
    import torch

    op = float(color[0])
    with torch.enable_grad():  # (render's backward runs with grad mode off)
        src = torch.from_numpy(top * op).requires_grad_()
        dst = torch.from_numpy(below).requires_grad_()
        out = blend(TorchOps(torch.float64, torch.device("cpu")), src, dst, BLEND_MODES[int(item[2])])
        d_src, d_dst = torch.autograd.grad(out, (src, dst), torch.from_numpy(np.ascontiguousarray(adj)),
                                           allow_unused=True)
    d_src = np.zeros_like(top) if d_src is None else d_src.numpy()
    adj_stack.append(np.zeros_like(below) if d_dst is None else d_dst.numpy())
    grad_color[0] += float(np.sum(d_src * top))
    return d_src * op
