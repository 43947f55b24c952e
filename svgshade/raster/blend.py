"""The compositing math of layers (W3C Compositing and Blending 1), premultiplied [..., 4], over
a tiny array namespace (``Ops``): numpy for ``render_array`` and the fine stage's numpy twin,
torch for ``render`` (autograd flows through every op).

Why a module of its own: ``composite.py`` (the layer walk over separate passes) and ``fine.py``
(the twin of the shaders' blend stack) both blend; the formulas are written once, here (and
once in GLSL, ``shaders/common.glsl``'s ``blend_px``, checked against these).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .contract import BLEND_LUM_B, BLEND_LUM_G, BLEND_LUM_R, MASK_LUMA_B, MASK_LUMA_G, MASK_LUMA_R

LUMA = (MASK_LUMA_R, MASK_LUMA_G, MASK_LUMA_B)  # resvg's (tiny-skia's) mask luminance coefficients
_NONSEP_LUM = (BLEND_LUM_R, BLEND_LUM_G, BLEND_LUM_B)  # W3C Compositing 1, Lum() of the non-separable modes


class NumpyOps:
    """The array namespace of the compositing math for numpy (``render_array``)."""

    def __init__(self, dtype: Any = np.float32) -> None:
        self.dtype = dtype

    where = staticmethod(np.where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    abs = staticmethod(np.abs)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def clip(x: Any, lo: float, hi: float) -> Any:
        return np.clip(x, lo, hi)

    @staticmethod
    def cat(xs: Sequence[Any]) -> Any:
        return np.concatenate(list(xs), axis=-1)

    @staticmethod
    def cmin(x: Any) -> Any:
        return x.min(axis=-1, keepdims=True)

    @staticmethod
    def cmax(x: Any) -> Any:
        return x.max(axis=-1, keepdims=True)

    def zeros(self, h: int, w: int) -> Any:
        return np.zeros((h, w, 4), self.dtype)

    def asarray(self, a: np.ndarray) -> Any:
        return np.asarray(a, self.dtype)

    def scalar(self, v: Any) -> Any:
        if hasattr(v, "detach"):
            v = v.detach().cpu().numpy()
        return self.dtype(float(np.asarray(v)))


class TorchOps:
    """The same namespace for torch tensors (``render``): autograd flows through every op."""

    def __init__(self, dtype: Any, device: Any) -> None:
        import torch

        self.torch, self.dtype, self.device = torch, dtype, device

    def where(self, c: Any, a: Any, b: Any) -> Any:
        t = self.torch
        if not isinstance(a, t.Tensor):
            a = t.tensor(a, dtype=self.dtype, device=self.device)
        if not isinstance(b, t.Tensor):
            b = t.tensor(b, dtype=self.dtype, device=self.device)
        return t.where(c, a, b)

    def minimum(self, a: Any, b: Any) -> Any:
        t = self.torch
        return t.minimum(a, b) if isinstance(b, t.Tensor) else t.clamp(a, max=b)

    def maximum(self, a: Any, b: Any) -> Any:
        t = self.torch
        return t.maximum(a, b) if isinstance(b, t.Tensor) else t.clamp(a, min=b)

    def abs(self, x: Any) -> Any:
        return self.torch.abs(x)

    def sqrt(self, x: Any) -> Any:
        return self.torch.sqrt(x)

    def clip(self, x: Any, lo: float, hi: float) -> Any:
        return self.torch.clamp(x, lo, hi)

    def cat(self, xs: Sequence[Any]) -> Any:
        return self.torch.cat(list(xs), dim=-1)

    @staticmethod
    def cmin(x: Any) -> Any:
        return x.amin(dim=-1, keepdim=True)

    @staticmethod
    def cmax(x: Any) -> Any:
        return x.amax(dim=-1, keepdim=True)

    def zeros(self, h: int, w: int) -> Any:
        return self.torch.zeros((h, w, 4), dtype=self.dtype, device=self.device)

    def asarray(self, a: np.ndarray) -> Any:
        return self.torch.as_tensor(np.asarray(a), dtype=self.dtype, device=self.device)

    def scalar(self, v: Any) -> Any:
        if isinstance(v, self.torch.Tensor):
            return v.to(dtype=self.dtype, device=self.device).reshape(())
        return float(v)


# -- the compositing math (W3C Compositing and Blending 1), premultiplied [..., 4] -------------
def over(src: Any, dst: Any) -> Any:
    """Source-over: ``src + (1 − αs)·dst``."""
    return src + (1 - src[..., 3:4]) * dst


def _straight(o: Any, c: Any, a: Any) -> Any:
    """c / a where a > 0 (0 elsewhere), with a safe denominator so gradients stay finite."""
    pos = a > 0
    return o.clip(o.where(pos, c / o.where(pos, a, 1.0), 0.0), 0.0, 1.0)


def _hard_light(o: Any, cb: Any, cs: Any) -> Any:
    return o.where(cs <= 0.5, cb * 2 * cs, _screen(cb, 2 * cs - 1))


def _screen(cb: Any, cs: Any) -> Any:
    return cb + cs - cb * cs


def _safe(o: Any, d: Any) -> Any:
    return o.where(o.abs(d) > 1e-12, d, 1.0)


def separable(o: Any, mode: str, cb: Any, cs: Any) -> Any:
    """B(Cb, Cs) of a separable blend mode on straight colours in [0, 1]."""
    if mode == "normal":
        return cs
    if mode == "multiply":
        return cb * cs
    if mode == "screen":
        return _screen(cb, cs)
    if mode == "overlay":
        return _hard_light(o, cs, cb)
    if mode == "darken":
        return o.minimum(cb, cs)
    if mode == "lighten":
        return o.maximum(cb, cs)
    if mode == "color-dodge":
        return o.where(cb <= 0, 0.0, o.where(cs >= 1, 1.0, o.minimum(cb / _safe(o, 1 - cs), 1.0)))
    if mode == "color-burn":
        return o.where(cb >= 1, 1.0, o.where(cs <= 0, 0.0, 1 - o.minimum((1 - cb) / _safe(o, cs), 1.0)))
    if mode == "hard-light":
        return _hard_light(o, cb, cs)
    if mode == "soft-light":
        d = o.where(cb <= 0.25, ((16 * cb - 12) * cb + 4) * cb, o.sqrt(o.maximum(cb, 0.25)))
        return o.where(cs <= 0.5, cb - (1 - 2 * cs) * cb * (1 - cb), cb + (2 * cs - 1) * (d - cb))
    if mode == "difference":
        return o.abs(cb - cs)
    if mode == "exclusion":
        return cb + cs - 2 * cb * cs
    raise ValueError(f"unknown blend mode {mode!r}")


def _lum(c: Any) -> Any:
    r, g, b = _NONSEP_LUM
    return r * c[..., 0:1] + g * c[..., 1:2] + b * c[..., 2:3]


def _clip_color(o: Any, c: Any) -> Any:
    lum = _lum(c)
    n, x = o.cmin(c), o.cmax(c)
    c = o.where(n < 0, lum + (c - lum) * lum / _safe(o, lum - n), c)
    return o.where(x > 1, lum + (c - lum) * (1 - lum) / _safe(o, x - lum), c)


def _set_lum(o: Any, c: Any, lum: Any) -> Any:
    return _clip_color(o, c + (lum - _lum(c)))


def _sat(o: Any, c: Any) -> Any:
    return o.cmax(c) - o.cmin(c)


def _set_sat(o: Any, c: Any, s: Any) -> Any:
    mx, mn = o.cmax(c), o.cmin(c)
    return o.where(mx > mn, (c - mn) * s / _safe(o, mx - mn), 0.0)


def nonseparable(o: Any, mode: str, cb: Any, cs: Any) -> Any:
    """B(Cb, Cs) of hue / saturation / color / luminosity on straight RGB [..., 3]."""
    if mode == "hue":
        return _set_lum(o, _set_sat(o, cs, _sat(o, cb)), _lum(cb))
    if mode == "saturation":
        return _set_lum(o, _set_sat(o, cb, _sat(o, cs)), _lum(cb))
    if mode == "color":
        return _set_lum(o, cs, _lum(cb))
    if mode == "luminosity":
        return _set_lum(o, cb, _lum(cs))
    raise ValueError(f"unknown blend mode {mode!r}")


def blend(o: Any, src: Any, dst: Any, mode: str) -> Any:
    """``src`` composited onto ``dst`` (both premultiplied) with blend ``mode`` and source-over:
    co = (1 − αb)·cs + (1 − αs)·cb + αs·αb·B(Cb, Cs), αo = αs + αb − αs·αb."""
    if mode == "normal":
        return over(src, dst)
    a_s, a_b = src[..., 3:4], dst[..., 3:4]
    cs, cb = _straight(o, src[..., :3], a_s), _straight(o, dst[..., :3], a_b)
    if mode in ("hue", "saturation", "color", "luminosity"):
        b = nonseparable(o, mode, cb, cs)
    else:
        b = separable(o, mode, cb, cs)
    rgb = (1 - a_b) * src[..., :3] + (1 - a_s) * dst[..., :3] + a_s * a_b * b
    return o.cat([rgb, a_s + a_b - a_s * a_b])


def mask_value(img: Any, kind: str) -> Any:
    """The coverage [..., 1] a mask's premultiplied content gives (luminance or alpha)."""
    if kind == "alpha":
        return img[..., 3:4]
    r, g, b = LUMA
    return r * img[..., 0:1] + g * img[..., 1:2] + b * img[..., 2:3]
