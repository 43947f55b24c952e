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


def sample(tex: np.ndarray, u: np.ndarray, v: np.ndarray, kind: str) -> np.ndarray:
    """Premultiplied colours [N, 4] of ``tex`` (premultiplied [h, w, 4]) at image-pixel points."""
    h, w = tex.shape[:2]
    if kind == "nearest":
        iu = np.clip(np.floor(u), 0, w - 1).astype(np.intp)
        iv = np.clip(np.floor(v), 0, h - 1).astype(np.intp)
        return tex[iv, iu].astype(np.float32)
    n = 2 if kind == "bilinear" else 4
    bu, bv = np.floor(u + 0.5), np.floor(v + 0.5)
    fu, fv = u + 0.5 - bu, v + 0.5 - bv
    wu = [1.0 - fu, fu] if n == 2 else _mitchell(fu)
    wv = [1.0 - fv, fv] if n == 2 else _mitchell(fv)
    first = -1 if n == 2 else -2  # texel index of the first tap relative to floor(x + 0.5)
    cols = [np.clip(bu + first + i, 0, w - 1).astype(np.intp) for i in range(n)]
    acc = np.zeros((u.shape[0], 4), np.float64)
    for j in range(n):
        row = np.clip(bv + first + j, 0, h - 1).astype(np.intp)
        line = np.zeros_like(acc)
        for i in range(n):
            line += wu[i][:, None] * tex[row, cols[i]]
        acc += wv[j][:, None] * line
    if n == 4:  # bicubic overshoots: back to a valid premultiplied colour
        acc = np.maximum(acc, 0.0)
        acc[:, 3] = np.minimum(acc[:, 3], 1.0)
        acc[:, :3] = np.minimum(acc[:, :3], acc[:, 3:4])
    return acc.astype(np.float32)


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


def draw_image(layer: ImageLayer, width: int, height: int,
               view: tuple[float, float, float]) -> np.ndarray:
    """The image alone on a transparent canvas: float32 [H, W, 4] premultiplied RGBA, with
    ``layer.opacity`` applied; the caller composites it at the image's paint position."""
    out = np.zeros((height, width, 4), np.float32)
    rect = _rect(layer)
    m = device_transform(layer, view)
    a, b, c, d, e, f = m
    det = a * d - b * c
    if rect is None or layer.opacity <= 0 or not math.isfinite(det) or abs(det) < 1e-12:
        return out
    x0, y0, x1, y1 = rect
    corners = [(a * x + c * y + e, b * x + d * y + f) for x in (x0, x1) for y in (y0, y1)]
    if not all(math.isfinite(p) for q in corners for p in q):
        return out
    px0 = max(0, math.floor(min(p[0] for p in corners)))
    px1 = min(width, math.ceil(max(p[0] for p in corners)))
    py0 = max(0, math.floor(min(p[1] for p in corners)))
    py1 = min(height, math.ceil(max(p[1] for p in corners)))
    if px1 <= px0 or py1 <= py0:
        return out
    # device → image pixels
    ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det
    ie, if_ = -(ia * e + ic * f), -(ib * e + id_ * f)
    tex = premultiplied_texels(np.asarray(layer.pixels, np.uint8))
    kind = filter_for(layer.rendering, m)
    xs = np.arange(px0, px1, dtype=np.float64)
    rows = max(1, _CHUNK_PIXELS // max(1, px1 - px0))
    offsets = (np.arange(_SUPERSAMPLE) + 0.5) / _SUPERSAMPLE
    for r0 in range(py0, py1, rows):
        r1 = min(py1, r0 + rows)
        gy, gx = np.meshgrid(np.arange(r0, r1, dtype=np.float64), xs, indexing="ij")
        gx, gy = gx.ravel(), gy.ravel()
        cov = np.zeros(gx.shape, np.float64)
        for oy in offsets:
            for ox in offsets:
                sx, sy = gx + (ox - _TIE), gy + (oy - _TIE)
                u = ia * sx + ic * sy + ie
                v = ib * sx + id_ * sy + if_
                cov += (u >= x0) & (u < x1) & (v >= y0) & (v < y1)
        hit = cov > 0
        if not hit.any():
            continue
        cx, cy = gx[hit] + 0.5, gy[hit] + 0.5
        col = sample(tex, ia * cx + ic * cy + ie, ib * cx + id_ * cy + if_, kind)
        scale = (cov[hit] / _SUPERSAMPLE**2 * float(layer.opacity)).astype(np.float32)
        block = np.zeros((gx.shape[0], 4), np.float32)
        block[hit] = col * scale[:, None]
        out[r0:r1, px0:px1] = block.reshape(r1 - r0, px1 - px0, 4)
    return out
