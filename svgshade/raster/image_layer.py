"""Raster ``<image>`` drawn as resvg draws it: a pattern-filled rectangle.

resvg fills the image's rectangle (0, 0, W, H) in image pixels, under the image's transform,
with a pattern of its pixels (tiny-skia, ``SpreadMode::Pad``), so that:

* texels are premultiplied 8-bit values (rounded ``c·a/255``), and filtering mixes those;
* ``image-rendering`` picks the filter: ``optimizeSpeed`` / ``crisp-edges`` / ``pixelated``
  nearest, ``smooth`` bilinear, anything else (``auto``, ``optimizeQuality``,
  ``high-quality``) bicubic with the Mitchell-Netravali weights (B = C = 1/3), clamped
  afterwards to a valid premultiplied colour; a transform that is a pure translation always
  samples nearest (tiny-skia's rule);
* a device pixel samples at its centre (x + 0.5, y + 0.5), mapped back to image pixels; a
  texel's area is [i, i + 1), and samples outside the image repeat the edge texel;
* the rectangle's edge gets a path's anti-aliasing: tiny-skia counts 4 x 4 sample points at
  sub-pixel centres (a point on a left or top edge is out, on a right or bottom edge in), so
  the coverage here does the same;
* ``opacity`` scales the result (the image's group layer), and the viewport ``clip`` (the
  ``slice`` case) narrows the rectangle.

Forward only, numpy only: ``svgshade render`` draws images without importing torch.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene import ImageLayer

_NEAREST = {"optimizespeed", "crisp-edges", "crispedges", "pixelated"}
_BILINEAR = {"smooth"}
_SUPERSAMPLE = 4  # tiny-skia's anti-aliasing: SUPERSAMPLE_SHIFT = 2
# tiny-skia rounds an edge half up in super-sampled space: a sub-sample exactly on the left or
# top edge is out, one on the right or bottom edge is in; sampling a hair up-left does the same
_TIE = 1e-6
_CHUNK_PIXELS = 1 << 16  # device pixels processed at once (bounds the temporaries)


def filter_for(rendering: str, transform: tuple[float, ...]) -> str:
    """'nearest', 'bilinear' or 'bicubic' for an ``image-rendering`` value and the image →
    device transform (a translation samples texels 1:1, so tiny-skia takes nearest)."""
    a, b, c, d = (np.float32(v) for v in transform[:4])
    if a == 1 and b == 0 and c == 0 and d == 1:
        return "nearest"
    key = rendering.strip().lower()
    if key in _NEAREST:
        return "nearest"
    if key in _BILINEAR:
        return "bilinear"
    return "bicubic"


def premultiplied_texels(pixels: np.ndarray) -> np.ndarray:
    """Straight RGBA uint8 → premultiplied float32 in [0, 1], rounded to 8 bits as a pixmap
    holds it (so that filtering sees the values resvg's filter sees)."""
    p = pixels.astype(np.uint32)
    prod = p[..., :3] * p[..., 3:4] + 128
    rgb = (prod + (prod >> 8)) >> 8
    out = np.concatenate([rgb, p[..., 3:4]], axis=-1).astype(np.float32)
    return out / np.float32(255.0)


def _mitchell(f: np.ndarray) -> list[np.ndarray]:
    """Weights of the 4 texels around a sample whose fractional offset is ``f``."""
    def near(t: np.ndarray) -> np.ndarray:
        return ((-21.0 / 18.0 * t + 27.0 / 18.0) * t + 9.0 / 18.0) * t + 1.0 / 18.0

    def far(t: np.ndarray) -> np.ndarray:
        return t * t * (7.0 / 18.0 * t - 6.0 / 18.0)

    g = 1.0 - f
    return [far(g), near(g), near(f), far(f)]


def taps(u: np.ndarray, size: int, kind: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per axis: the texel indices (edge repeated) and weights a filter reads at coordinates ``u``."""
    if kind == "nearest":
        return [np.clip(np.floor(u), 0, size - 1).astype(np.intp)], [np.ones_like(u)]
    base = np.floor(u + 0.5)
    f = u + 0.5 - base
    if kind == "bilinear":
        first, weights = -1, [1.0 - f, f]
    else:
        first, weights = -2, _mitchell(f)
    idx = [np.clip(base + first + i, 0, size - 1).astype(np.intp) for i in range(len(weights))]
    return idx, weights


def _valid(acc: np.ndarray, kind: str) -> np.ndarray:
    """Bicubic overshoots: clamp back to a valid premultiplied colour (tiny-skia's clamp_0, clamp_a)."""
    if kind == "bicubic":
        np.maximum(acc, 0.0, out=acc)
        np.minimum(acc[..., 3], 1.0, out=acc[..., 3])
        np.minimum(acc[..., :3], acc[..., 3:4], out=acc[..., :3])
    return acc


def sample(tex: np.ndarray, u: np.ndarray, v: np.ndarray, kind: str) -> np.ndarray:
    """Premultiplied colours [N, 4] of ``tex`` (premultiplied [h, w, 4]) at image-pixel points."""
    h, w = tex.shape[:2]
    cols, wu = taps(u, w, kind)
    rows, wv = taps(v, h, kind)
    idx = np.stack([r * w + c for r in rows for c in cols])  # [taps, N] into the flat texels
    wts = np.stack([wr * wc for wr in wv for wc in wu]).astype(np.float32)
    acc = np.einsum("kn,knc->nc", wts, np.take(tex.reshape(-1, 4), idx, axis=0))
    return _valid(acc, kind)


def _rect(layer: ImageLayer) -> tuple[float, float, float, float] | None:
    """The drawn rectangle (x0, y0, x1, y1) in image pixels: the image ∩ its viewport clip."""
    ih, iw = layer.pixels.shape[:2]
    x0, y0, x1, y1 = 0.0, 0.0, float(iw), float(ih)
    if layer.clip is not None:
        cx, cy, cw, ch = (float(t) for t in layer.clip)
        x0, y0, x1, y1 = max(x0, cx), max(y0, cy), min(x1, cx + cw), min(y1, cy + ch)
    if not (x1 > x0 and y1 > y0):
        return None
    return x0, y0, x1, y1


def device_transform(layer: ImageLayer, view: tuple[float, float, float]) -> tuple[float, ...]:
    """(a, b, c, d, e, f) from image pixels to device pixels (x_px = s·x_user + tx)."""
    s, tx, ty = (float(t) for t in view)
    a, b, c, d, e, f = (float(t) for t in layer.transform)
    return s * a, s * b, s * c, s * d, s * e + tx, s * f + ty


_OFFSETS = (np.arange(_SUPERSAMPLE) + 0.5) / _SUPERSAMPLE - _TIE


def _axis_coverage(px: np.ndarray, scale: float, shift: float, lo: float, hi: float) -> np.ndarray:
    """Share of the 4 sub-sample columns (or rows) of device pixels ``px`` whose image
    coordinate (px + offset - shift) / scale lies in [lo, hi)."""
    u = (px[:, None] + _OFFSETS[None, :] - shift) / scale
    return ((u >= lo) & (u < hi)).mean(axis=1)


def _draw_axis_aligned(out: np.ndarray, tex: np.ndarray, m: tuple[float, ...], kind: str,
                       rect: tuple[float, float, float, float], box: tuple[int, int, int, int],
                       opacity: float) -> None:
    """No rotation or skew: filter and coverage are separable (rows, then columns)."""
    a, _, _, d, e, f = m
    x0, y0, x1, y1 = rect
    px0, px1, py0, py1 = box
    xs = np.arange(px0, px1, dtype=np.float64)
    ys = np.arange(py0, py1, dtype=np.float64)
    cov_x = _axis_coverage(xs, a, e, x0, x1)
    cov_y = _axis_coverage(ys, d, f, y0, y1)
    cols, wu = taps((xs + 0.5 - e) / a, tex.shape[1], kind)
    rows, wv = taps((ys + 0.5 - f) / d, tex.shape[0], kind)
    wu32 = [w_.astype(np.float32)[None, :, None] for w_ in wu]
    step = max(1, _CHUNK_PIXELS // max(1, px1 - px0))
    for r0 in range(0, py1 - py0, step):
        r1 = min(py1 - py0, r0 + step)
        need, inv = np.unique(np.stack([r[r0:r1] for r in rows]), return_inverse=True)
        inv = inv.reshape(len(rows), r1 - r0)
        sub = np.take(tex, need, axis=0)  # the texel rows this band of device rows reads
        line = np.zeros((need.shape[0], px1 - px0, 4), np.float32)
        for col, wc in zip(cols, wu32, strict=True):
            line += wc * np.take(sub, col, axis=1)
        acc = np.zeros((r1 - r0, px1 - px0, 4), np.float32)
        for k, wr in enumerate(wv):
            acc += wr[r0:r1].astype(np.float32)[:, None, None] * np.take(line, inv[k], axis=0)
        _valid(acc, kind)
        cov = (cov_y[r0:r1, None] * cov_x[None, :] * opacity).astype(np.float32)
        out[py0 + r0:py0 + r1, px0:px1] = acc * cov[..., None]


def _draw_general(out: np.ndarray, tex: np.ndarray, m: tuple[float, ...], kind: str,
                  rect: tuple[float, float, float, float], box: tuple[int, int, int, int],
                  opacity: float) -> None:
    """Any affine map: per device pixel, sub-sampled coverage only where the edge passes."""
    a, b, c, d, e, f = m
    det = a * d - b * c
    ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det  # device → image pixels
    ie, if_ = -(ia * e + ic * f), -(ib * e + id_ * f)
    x0, y0, x1, y1 = rect
    px0, px1, py0, py1 = box
    ru, rv = 0.5 * (abs(ia) + abs(ic)), 0.5 * (abs(ib) + abs(id_))  # half a pixel, in image px
    xs = np.arange(px0, px1, dtype=np.float64)
    step = max(1, _CHUNK_PIXELS // max(1, px1 - px0))
    for r0 in range(py0, py1, step):
        r1 = min(py1, r0 + step)
        gy, gx = np.meshgrid(np.arange(r0, r1, dtype=np.float64), xs, indexing="ij")
        gx, gy = gx.ravel(), gy.ravel()
        u = ia * (gx + 0.5) + ic * (gy + 0.5) + ie
        v = ib * (gx + 0.5) + id_ * (gy + 0.5) + if_
        cov = ((u - x0 > ru) & (x1 - u > ru) & (v - y0 > rv) & (y1 - v > rv)).astype(np.float64)
        near = ((u > x0 - ru) & (u < x1 + ru) & (v > y0 - rv) & (v < y1 + rv)) & (cov == 0)
        if near.any():
            ex, ey = gx[near], gy[near]
            hits = np.zeros(ex.shape, np.float64)
            for oy in _OFFSETS:
                for ox in _OFFSETS:
                    su = ia * (ex + ox) + ic * (ey + oy) + ie
                    sv = ib * (ex + ox) + id_ * (ey + oy) + if_
                    hits += (su >= x0) & (su < x1) & (sv >= y0) & (sv < y1)
            cov[near] = hits / _SUPERSAMPLE**2
        hit = cov > 0
        if not hit.any():
            continue
        block = np.zeros((gx.shape[0], 4), np.float32)
        block[hit] = sample(tex, u[hit], v[hit], kind) * (cov[hit] * opacity).astype(np.float32)[:, None]
        out[r0:r1, px0:px1] = block.reshape(r1 - r0, px1 - px0, 4)


def draw_image(layer: ImageLayer, width: int, height: int,
               view: tuple[float, float, float]) -> np.ndarray:
    """The image alone on a transparent canvas: float32 [H, W, 4] premultiplied RGBA, with
    ``layer.opacity`` applied; the caller composites it at the image's paint position."""
    out = np.zeros((height, width, 4), np.float32)
    rect = _rect(layer)
    m = device_transform(layer, view)
    a, b, c, d, e, f = m
    det = a * d - b * c
    if rect is None or not layer.opacity > 0 or not math.isfinite(det) or abs(det) < 1e-12:
        return out
    x0, y0, x1, y1 = rect
    corners = [(a * x + c * y + e, b * x + d * y + f) for x in (x0, x1) for y in (y0, y1)]
    if not all(math.isfinite(p) for q in corners for p in q):
        return out
    box = (max(0, math.floor(min(p[0] for p in corners))), min(width, math.ceil(max(p[0] for p in corners))),
           max(0, math.floor(min(p[1] for p in corners))), min(height, math.ceil(max(p[1] for p in corners))))
    if box[1] <= box[0] or box[3] <= box[2]:
        return out
    tex = premultiplied_texels(np.asarray(layer.pixels, np.uint8))
    kind = filter_for(layer.rendering, m)
    draw = _draw_axis_aligned if b == 0 and c == 0 else _draw_general
    draw(out, tex, m, kind, rect, box, float(layer.opacity))
    return out
