"""Coherent point drift (Myronenko & Song 2010), affine and similarity variants, in numpy.

The moving set Y (the exemplar path's points) is a Gaussian mixture whose centroids are pulled
onto the fixed set X (the target region's points); a uniform component with weight ``w`` absorbs
outliers. Both variants return a 3x3 matrix ``T`` with ``T @ [y, 1]`` the moved point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class CPDResult:
    matrix: np.ndarray  # [3, 3]
    sigma2: float
    iterations: int


def _init_sigma2(x: np.ndarray, y: np.ndarray) -> float:
    d = x.shape[1]
    diff = x[None, :, :] - y[:, None, :]
    return float((diff**2).sum() / (d * x.shape[0] * y.shape[0]))


def _posterior(x: np.ndarray, ty: np.ndarray, sigma2: float, w: float) -> np.ndarray:
    m, n, d = ty.shape[0], x.shape[0], x.shape[1]
    d2 = ((x[None, :, :] - ty[:, None, :]) ** 2).sum(-1)  # [M, N]
    p = np.exp(-d2 / (2 * sigma2))
    c = (2 * np.pi * sigma2) ** (d / 2) * w / (1 - w) * m / n
    den = p.sum(0, keepdims=True) + c
    return p / np.maximum(den, 1e-300)


def cpd(x: np.ndarray, y: np.ndarray, *, mode: str = "similarity", w: float = 0.1, max_iter: int = 100,
        tol: float = 1e-6) -> CPDResult:
    """Register y [M, 2] onto x [N, 2]; mode 'affine' or 'similarity' (rotation, uniform scale)."""
    if mode not in ("affine", "similarity"):
        raise ValueError(f"unknown CPD mode {mode!r}")
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    d = x.shape[1]
    b = np.eye(d)
    t = np.zeros(d)
    sigma2 = _init_sigma2(x, y)
    it = 0
    prev = np.inf
    for it in range(1, max_iter + 1):  # noqa: B007 - reported
        ty = y @ b.T + t
        p = _posterior(x, ty, sigma2, w)
        np_ = p.sum()
        if np_ < 1e-9:
            break
        p1, pt1 = p.sum(1), p.sum(0)
        mu_x = x.T @ pt1 / np_
        mu_y = y.T @ p1 / np_
        xh, yh = x - mu_x, y - mu_y
        a = xh.T @ p.T @ yh  # [d, d]
        yy = (yh * p1[:, None]).T @ yh
        xx = float(((xh**2) * pt1[:, None]).sum())
        if mode == "similarity":
            u, _s, vt = np.linalg.svd(a)
            c = np.eye(d)
            c[-1, -1] = np.linalg.det(u @ vt)
            r = u @ c @ vt
            tr_ar = float(np.trace(a.T @ r))
            s = tr_ar / max(float(np.trace(yy)), 1e-12)
            b = s * r
            sigma2 = (xx - s * tr_ar) / (np_ * d)
        else:
            b = a @ np.linalg.pinv(yy)
            sigma2 = (xx - float(np.trace(a @ b.T))) / (np_ * d)
        t = mu_x - b @ mu_y
        sigma2 = max(sigma2, 1e-8)
        if abs(prev - sigma2) < tol * max(prev, 1e-12) and it > 5:
            break
        prev = sigma2
    mat = np.eye(3)
    mat[:2, :2] = b
    mat[:2, 2] = t
    return CPDResult(matrix=mat, sigma2=float(sigma2), iterations=it)


def bbox_similarity(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Uniform scale and translation taking src's bounding box onto dst's (centre and size)."""
    s0, s1 = src.min(0), src.max(0)
    d0, d1 = dst.min(0), dst.max(0)
    ss = np.maximum(s1 - s0, 1e-6)
    ds = np.maximum(d1 - d0, 1e-6)
    k = float(np.sqrt((ds[0] * ds[1]) / (ss[0] * ss[1])))
    if not np.isfinite(k) or k <= 0:
        k = 1.0
    mat = np.eye(3)
    mat[0, 0] = mat[1, 1] = k
    mat[:2, 2] = (d0 + d1) / 2 - k * (s0 + s1) / 2
    return mat


def is_degenerate(pts: np.ndarray, min_extent: float = 2.0) -> bool:
    """Too few, too small or (nearly) collinear point sets, where CPD is ill-posed."""
    if len(pts) < 4:
        return True
    c = pts - pts.mean(0)
    ev = np.linalg.eigvalsh(c.T @ c / len(pts))
    return bool(np.sqrt(max(ev[0], 0)) < min_extent / 4 or np.ptp(pts, 0).min() < min_extent)
