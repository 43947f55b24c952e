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

A ``<pattern>`` tile (``ImageLayer.tile``) is drawn as resvg draws a pattern paint: its content
is rendered once into a pixmap sized by the tile under the full transform's scale (tiny-skia's
``get_scale``, rounded to whole pixels: the period is that many pixels), stored as 8-bit
premultiplied texels, and sampled with ``SpreadMode::Repeat`` (bicubic, nearest for a pure
translation) over the painted shape's bounds; the shape's exact coverage is the mask of the
layer around it (svg/parse.py), so abutting repeats have no seams.

Forward only, numpy only: ``svgshade render`` draws images without importing torch.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np

from ..scene import Canvas, ImageLayer, Scene

_NEAREST = {"optimizespeed", "crisp-edges", "crispedges", "pixelated"}
_BILINEAR = {"smooth"}
_SUPERSAMPLE = 4  # tiny-skia's anti-aliasing: SUPERSAMPLE_SHIFT = 2
# tiny-skia rounds an edge half up in super-sampled space: a sub-sample exactly on the left or
# top edge is out, one on the right or bottom edge is in; sampling a hair up-left does the same
_TIE = 1e-6
_CHUNK_PIXELS = 1 << 16  # device pixels processed at once (bounds the temporaries)
MAX_TILE_PIXELS = 1 << 24  # a bigger pattern tile is rendered at a lower resolution (warned)
RenderTile = Callable[[Scene, int, int], np.ndarray]  # (scene, w, h) → premultiplied [h, w, 4]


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


def _index(i: np.ndarray, size: int, repeat: bool) -> np.ndarray:
    """Texel index ``i`` inside the texture: the edge texel repeated (pad), or wrapped (repeat)."""
    return (np.mod(i, size) if repeat else np.clip(i, 0, size - 1)).astype(np.intp)


def taps(u: np.ndarray, size: int, kind: str, repeat: bool = False
         ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per axis: the texel indices (edge repeated, or wrapped with ``repeat``) and weights a
    filter reads at coordinates ``u``."""
    if kind == "nearest":
        return [_index(np.floor(u), size, repeat)], [np.ones_like(u)]
    base = np.floor(u + 0.5)
    f = u + 0.5 - base
    if kind == "bilinear":
        first, weights = -1, [1.0 - f, f]
    else:
        first, weights = -2, _mitchell(f)
    idx = [_index(base + first + i, size, repeat) for i in range(len(weights))]
    return idx, weights


def _valid(acc: np.ndarray, kind: str) -> np.ndarray:
    """Bicubic overshoots: clamp back to a valid premultiplied colour (tiny-skia's clamp_0, clamp_a)."""
    if kind == "bicubic":
        np.maximum(acc, 0.0, out=acc)
        np.minimum(acc[..., 3], 1.0, out=acc[..., 3])
        np.minimum(acc[..., :3], acc[..., 3:4], out=acc[..., :3])
    return acc


def sample(tex: np.ndarray, u: np.ndarray, v: np.ndarray, kind: str, repeat: bool = False) -> np.ndarray:
    """Premultiplied colours [N, 4] of ``tex`` (premultiplied [h, w, 4]) at image-pixel points."""
    h, w = tex.shape[:2]
    cols, wu = taps(u, w, kind, repeat)
    rows, wv = taps(v, h, kind, repeat)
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
                       rect: tuple[float, float, float, float] | None, box: tuple[int, int, int, int],
                       opacity: float) -> None:
    """No rotation or skew: filter and coverage are separable (rows, then columns). Without a
    ``rect`` the texture repeats and covers the whole box."""
    a, _, _, d, e, f = m
    px0, px1, py0, py1 = box
    xs = np.arange(px0, px1, dtype=np.float64)
    ys = np.arange(py0, py1, dtype=np.float64)
    repeat = rect is None
    if rect is None:
        cov_x, cov_y = np.ones_like(xs), np.ones_like(ys)
    else:
        x0, y0, x1, y1 = rect
        cov_x = _axis_coverage(xs, a, e, x0, x1)
        cov_y = _axis_coverage(ys, d, f, y0, y1)
    cols, wu = taps((xs + 0.5 - e) / a, tex.shape[1], kind, repeat)
    rows, wv = taps((ys + 0.5 - f) / d, tex.shape[0], kind, repeat)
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
                  rect: tuple[float, float, float, float] | None, box: tuple[int, int, int, int],
                  opacity: float) -> None:
    """Any affine map: per device pixel, sub-sampled coverage only where the edge passes.
    Without a ``rect`` the texture repeats and covers the whole box."""
    a, b, c, d, e, f = m
    det = a * d - b * c
    ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det  # device → image pixels
    ie, if_ = -(ia * e + ic * f), -(ib * e + id_ * f)
    repeat = rect is None
    x0, y0, x1, y1 = (-np.inf, -np.inf, np.inf, np.inf) if rect is None else rect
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
        weight = (cov[hit] * opacity).astype(np.float32)[:, None]
        block[hit] = sample(tex, u[hit], v[hit], kind, repeat) * weight
        out[r0:r1, px0:px1] = block.reshape(r1 - r0, px1 - px0, 4)


def quantize(premult: np.ndarray) -> np.ndarray:
    """A float premultiplied image as the 8-bit premultiplied pixmap resvg renders a tile into
    (rounded, colour kept at most alpha), back in float32 [0, 1] texels."""
    q = np.clip(np.rint(np.asarray(premult, np.float64) * 255.0), 0.0, 255.0)
    q[..., :3] = np.minimum(q[..., :3], q[..., 3:4])
    return (q / 255.0).astype(np.float32)


def tile_pixmap(layer: ImageLayer, scale: float, render: RenderTile) -> tuple[np.ndarray, float] | None:
    """(texels [h, w, 4], pixels per tile unit) of a pattern tile rendered at view ``scale``;
    None when the tile rounds to no pixel (resvg then paints nothing)."""
    tile = layer.tile
    assert tile is not None
    s = float(scale)
    tw, th = (float(v) * s for v in tile.size)
    if not (math.isfinite(tw) and math.isfinite(th)):
        return None
    if tw * th > MAX_TILE_PIXELS:  # resolution lowered to fit (the repeats stay where they are)
        s *= math.sqrt(MAX_TILE_PIXELS / (tw * th))
        tw, th = (float(v) * s for v in tile.size)
        warnings.warn(f"a pattern tile of {tile.size[0] * scale:.0f} x {tile.size[1] * scale:.0f} px is "
                      "rendered at a lower resolution", RuntimeWarning, stacklevel=3)
    w, h = int(math.floor(tw + 0.5)), int(math.floor(th + 0.5))  # Rust's f32::round (half away)
    if w < 1 or h < 1:
        return None
    canvas = Canvas(float(w), float(h), (0.0, 0.0, w / s, h / s))
    scene = Scene(canvas, tile.paths, [], tile.images, tile.layers)
    return quantize(render(scene, w, h)), s


def _draw_tile(layer: ImageLayer, width: int, height: int, view: tuple[float, float, float],
               render: RenderTile) -> np.ndarray:
    """A pattern tile repeated over its bounds (premultiplied [H, W, 4], opacity applied)."""
    out = np.zeros((height, width, 4), np.float32)
    tile = layer.tile
    assert tile is not None
    vs, vx, vy = (float(t) for t in view)
    if tile.bounds is None or not layer.opacity > 0 or not vs > 0:
        return out
    made = tile_pixmap(layer, vs, render)
    if made is None:
        return out
    tex, s = made
    a, b, c, d, e, f = (float(t) for t in layer.transform)
    k = vs / s  # tile pixels → tile units (1 / s) → root user (transform) → device (view)
    m = (k * a, k * b, k * c, k * d, vs * e + vx, vs * f + vy)
    det = m[0] * m[3] - m[1] * m[2]
    if not math.isfinite(det) or abs(det) < 1e-12:
        return out
    x0, y0, x1, y1 = tile.bounds
    box = (max(0, math.floor(vs * x0 + vx)), min(width, math.ceil(vs * x1 + vx)),
           max(0, math.floor(vs * y0 + vy)), min(height, math.ceil(vs * y1 + vy)))
    if box[1] <= box[0] or box[3] <= box[2]:
        return out
    kind = filter_for("auto", m)  # tiny-skia: FilterQuality::Bicubic, nearest for a translation
    draw = _draw_axis_aligned if m[1] == 0 and m[2] == 0 else _draw_general
    draw(out, tex, m, kind, None, box, float(layer.opacity))
    return out


def draw_image(layer: ImageLayer, width: int, height: int, view: tuple[float, float, float],
               render_tile: RenderTile | None = None) -> np.ndarray:
    """The image alone on a transparent canvas: float32 [H, W, 4] premultiplied RGBA, with
    ``layer.opacity`` applied; the caller composites it at the image's paint position. A
    pattern tile needs ``render_tile`` (the caller's forward render of its content)."""
    if layer.tile is not None:
        if render_tile is None:
            raise ValueError("a pattern tile layer needs a render_tile function")
        return _draw_tile(layer, width, height, view, render_tile)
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
