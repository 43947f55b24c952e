"""Numpy twin of ``paint_grad_px`` (shaders/common.glsl): dL/d(paint record) from dL/d(paint colour).

Why a record-shaped gradient: the shaders only see the 96-float record of ``pack.paint_record``;
the backward returns dL/d(record) per paint and torch autograd carries it to the Gradient's
tensors through ``pack.paint_record_torch`` (the pixel-space affine, the focal clamp, the
offset clamps). Per pixel the colour is ``mix(c_k, c_k+1, s)`` with ``s = (t - o_k) / (o_k+1 - o_k)``
and ``t`` the spread of the raw parameter: linear ``(q - a)·v / v·v``, radial the root of
``|q - f - t (c - f)| = fr + t (r - fr)``, differentiated implicitly. Kinks (stop offsets, the
reflect / repeat folds at integers, the pad ends) take the derivative of the side the forward
picks (the interval ``[o_k, o_k+1)`` holding ``t``).
"""

from __future__ import annotations

import numpy as np

from .contract import (
    PAINT_AFFINE,
    PAINT_COORDS,
    PAINT_LINEAR,
    PAINT_STOP_COLORS,
    PAINT_STOP_OFFSETS,
    PAINT_STRIDE,
    SPREAD_REFLECT,
    SPREAD_REPEAT,
)


def _t_and_partials(rec: np.ndarray, px: np.ndarray, py: np.ndarray):
    """Spread t at pixel-space points, dt/d(coords) [6, n] and dt/d(q) [2, n] (after the spread)."""
    a, b, c, d, e, f = rec[PAINT_AFFINE:PAINT_AFFINE + 6]
    gx = a * px + c * py + e
    gy = b * px + d * py + f
    n = px.shape[0]
    dco = np.zeros((6, n))
    dq = np.zeros((2, n))
    if int(rec[0]) == PAINT_LINEAR:
        x1, y1, x2, y2 = rec[PAINT_COORDS:PAINT_COORDS + 4]
        vx, vy = x2 - x1, y2 - y1
        vv = vx * vx + vy * vy
        if vv > 0:
            wx, wy = gx - x1, gy - y1
            t = (wx * vx + wy * vy) / vv
            dvx, dvy = wx / vv - 2 * t * vx / vv, wy / vv - 2 * t * vy / vv  # dt/dv
            dco[0], dco[1] = -vx / vv - dvx, -vy / vv - dvy
            dco[2], dco[3] = dvx, dvy
            dq[0], dq[1] = vx / vv, vy / vv
        else:
            t = np.zeros(n)
    else:
        cx, cy, r, fx, fy, fr = rec[PAINT_COORDS:PAINT_COORDS + 6]
        dr = r - fr
        wx, wy = gx - fx, gy - fy
        ddx, ddy = cx - fx, cy - fy
        qa = ddx * ddx + ddy * ddy - dr * dr
        qb = wx * ddx + wy * ddy + fr * dr
        qc = wx * wx + wy * wy - fr * fr
        den = qb + np.sqrt(np.maximum(qb * qb - qa * qc, 0))
        ok = np.abs(den) > 1e-12
        t = np.where(ok, qc / np.where(ok, den, 1.0), 0.0)
        if r <= 0:
            t = np.ones(n)
        else:
            # F = |u|^2 - rho^2 = 0, u = w - t d, rho = fr + t dr: dt/dθ = -F_θ / F_t,
            # F_t = -2 (u·d + rho dr)
            ux, uy = wx - t * ddx, wy - t * ddy
            rho = fr + t * dr
            ft = ux * ddx + uy * ddy + rho * dr  # -F_t / 2
            good = ok & (np.abs(ft) > 1e-12)
            inv = np.where(good, 1.0 / np.where(good, ft, 1.0), 0.0)
            dco[0], dco[1] = -t * ux * inv, -t * uy * inv  # c
            dco[2] = -rho * t * inv  # r
            dco[3], dco[4] = -(1 - t) * ux * inv, -(1 - t) * uy * inv  # f
            dco[5] = -rho * (1 - t) * inv  # fr
            dq[0], dq[1] = ux * inv, uy * inv
    spread = int(rec[1])
    sign = np.ones(n)
    if spread == SPREAD_REFLECT:
        m = np.mod(t, 2.0)
        sign = np.where(m > 1, -1.0, 1.0)
        t = np.where(m > 1, 2 - m, m)
    elif spread == SPREAD_REPEAT:
        t = t - np.floor(t)
    return t, dco * sign, dq * sign


def paint_record_grad(rec: np.ndarray, px: np.ndarray, py: np.ndarray, dpc: np.ndarray) -> np.ndarray:
    """dL/d(record) [PAINT_STRIDE] of ``rec`` given dL/d(straight RGBA) ``dpc`` [n, 4] at the
    pixel-space points (px, py) [n] (pixel centres). Entries 0..3 (type, spread, count) get 0."""
    rec = np.asarray(rec, np.float64)
    px = np.asarray(px, np.float64).ravel()
    py = np.asarray(py, np.float64).ravel()
    dpc = np.asarray(dpc, np.float64).reshape(-1, 4)
    out = np.zeros(PAINT_STRIDE)
    if px.size == 0:
        return out
    t, dco, dq = _t_and_partials(rec, px, py)
    n = max(int(rec[2]), 1)
    offs = rec[PAINT_STOP_OFFSETS:PAINT_STOP_OFFSETS + n]
    cols = rec[PAINT_STOP_COLORS:PAINT_STOP_COLORS + 4 * n].reshape(n, 4)
    k = np.searchsorted(offs, t, side="right") - 1
    low, high = k < 0, k >= n - 1
    mid = ~(low | high)
    gcol = np.zeros((n, 4))
    np.add.at(gcol, 0, dpc[low].sum(axis=0))
    np.add.at(gcol, n - 1, dpc[high].sum(axis=0))
    if mid.any():
        km = k[mid]
        o0, o1 = offs[km], offs[km + 1]
        span = o1 - o0
        wide = span > 0
        s = np.where(wide, (t[mid] - o0) / np.where(wide, span, 1.0), 1.0)
        d = dpc[mid]
        np.add.at(gcol, km, (1 - s)[:, None] * d)
        np.add.at(gcol, km + 1, s[:, None] * d)
        dls = np.sum(d * (cols[km + 1] - cols[km]), axis=1)  # dL/ds
        inv = np.where(wide, 1.0 / np.where(wide, span, 1.0), 0.0)
        goff = np.zeros(n)
        np.add.at(goff, km, dls * (s - 1) * inv)
        np.add.at(goff, km + 1, -dls * s * inv)
        out[PAINT_STOP_OFFSETS:PAINT_STOP_OFFSETS + n] = goff
        dlt = dls * inv
        out[PAINT_COORDS:PAINT_COORDS + 6] = dco[:, mid] @ dlt
        gqx, gqy = dq[0, mid] * dlt, dq[1, mid] * dlt
        pxm, pym = px[mid], py[mid]
        out[PAINT_AFFINE:PAINT_AFFINE + 6] = [np.dot(gqx, pxm), np.dot(gqy, pxm), np.dot(gqx, pym),
                                              np.dot(gqy, pym), gqx.sum(), gqy.sum()]
    out[PAINT_STOP_COLORS:PAINT_STOP_COLORS + 4 * n] = gcol.ravel()
    return out
