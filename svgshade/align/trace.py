"""Trace a binary component into a smooth closed cubic Bézier path, corners kept, holes kept.

Potrace is GPL, so this is a small tracer of its own (no maintained permissive library does it
well): the marching-squares contour of the mask at level 0.5 (on the pixel edges, corners cut by
at most 0.35 px), corners found on a Douglas-Peucker polygon of it (sharp turns between long
enough sides), then each corner-to-corner run fitted with Schneider's algorithm (least-squares
cubics with fixed end tangents, Newton reparameterization, split at the worst point with a shared
tangent so that the curve stays G1 away from corners) until every contour point is within
``tol`` px. Holes are further subpaths; the path uses the evenodd rule.
"""

from __future__ import annotations

import numpy as np
from skimage import measure

from ..geometry import apply_affine, bezier, fill_polygons, flatten
from ..scene import Path


def contours(mask: np.ndarray, min_area: float = 2.0) -> list[np.ndarray]:
    """Closed boundary polylines [N, 2] (x, y) in pixel coordinates (pixel centre = index + 0.5)."""
    pad = np.pad(mask.astype(np.float32), 1)
    out = []
    for c in measure.find_contours(pad, 0.5, fully_connected="high"):
        if len(c) < 4:
            continue
        xy = np.stack([c[:, 1] - 0.5, c[:, 0] - 0.5], 1)
        if np.allclose(xy[0], xy[-1]):
            xy = xy[:-1]
        x, y = xy[:, 0], xy[:, 1]
        area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        if area >= min_area:
            out.append(xy)
    return out


def _dp(pts: np.ndarray, eps: float) -> list[int]:
    """Douglas-Peucker on a closed polyline; indices of kept vertices (sorted)."""
    n = len(pts)
    far = int(np.argmax(np.linalg.norm(pts - pts[0], axis=1)))
    keep = {0, far}

    def rec(i: int, j: int) -> None:
        idx = np.arange(i, j + 1) % n if j >= i else np.arange(i, j + n + 1) % n
        if len(idx) < 3:
            return
        a, b = pts[idx[0]], pts[idx[-1]]
        d = b - a
        L = np.linalg.norm(d)
        q = pts[idx[1:-1]] - a
        dist = np.abs(d[0] * q[:, 1] - d[1] * q[:, 0]) / L if L > 1e-9 else np.linalg.norm(q, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > eps:
            m = int(idx[k + 1])
            keep.add(m)
            rec(i, m)
            rec(m, j if j >= m else j)

    rec(0, far)
    rec(far, n)  # wraps to 0
    return sorted(k % n for k in keep)


def find_corners(pts: np.ndarray, angle: float = 70.0, eps: float = 0.9, min_side: float = 2.0) -> list[int]:
    """Indices of sharp corners: polygon vertices turning more than ``angle`` degrees."""
    n = len(pts)
    if n < 8:
        return []
    v = _dp(pts, eps)
    if len(v) < 3:
        return []
    out = []
    for k, i in enumerate(v):
        a, b = pts[v[k - 1]], pts[v[(k + 1) % len(v)]]
        d1, d2 = pts[i] - a, b - pts[i]
        l1, l2 = np.linalg.norm(d1), np.linalg.norm(d2)
        if l1 < min_side or l2 < min_side:
            continue
        cosang = float(np.dot(d1, d2) / (l1 * l2))
        if np.degrees(np.arccos(np.clip(cosang, -1, 1))) > angle:
            out.append(i)
    return out


def _bez(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    return bezier(c[None], t)[0]


def _chord_param(d: np.ndarray) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(d, axis=0), axis=1))])
    return s / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(d))


def _generate(d: np.ndarray, u: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """Least-squares cubic through d[0], d[-1] with handles along t1 (start) and t2 (end)."""
    p0, p3 = d[0], d[-1]
    b0, b1, b2, b3 = (1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u * u * (1 - u), u**3
    a1, a2 = b1[:, None] * t1, b2[:, None] * t2
    c = np.array([[np.sum(a1 * a1), np.sum(a1 * a2)], [np.sum(a1 * a2), np.sum(a2 * a2)]])
    tmp = d - (b0 + b1)[:, None] * p0 - (b2 + b3)[:, None] * p3
    xv = np.array([np.sum(a1 * tmp), np.sum(a2 * tmp)])
    det = c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0]
    seg = np.linalg.norm(p3 - p0)
    alpha1 = alpha2 = 0.0
    if abs(det) > 1e-12:
        alpha1 = (xv[0] * c[1, 1] - xv[1] * c[0, 1]) / det
        alpha2 = (c[0, 0] * xv[1] - c[1, 0] * xv[0]) / det
    eps = 1e-6 * max(seg, 1e-6)
    if alpha1 < eps or alpha2 < eps or alpha1 > 3 * seg or alpha2 > 3 * seg:
        alpha1 = alpha2 = seg / 3.0
    return np.array([p0, p0 + alpha1 * t1, p3 + alpha2 * t2, p3])


def _reparam(c: np.ndarray, d: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One Newton step per point on |B(u) - d|^2."""
    q = _bez(c, u)
    q1c = 3 * (c[1:] - c[:-1])
    q2c = 2 * (q1c[1:] - q1c[:-1])
    uu = u[:, None]
    q1 = (1 - uu) ** 2 * q1c[0] + 2 * uu * (1 - uu) * q1c[1] + uu**2 * q1c[2]
    q2 = (1 - uu) * q2c[0] + uu * q2c[1]
    num = ((q - d) * q1).sum(1)
    den = (q1 * q1).sum(1) + ((q - d) * q2).sum(1)
    step = np.where(np.abs(den) > 1e-12, num / np.where(np.abs(den) > 1e-12, den, 1), 0.0)
    nu = np.clip(u - step, 0, 1)
    nu[0], nu[-1] = 0.0, 1.0
    return np.maximum.accumulate(nu)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else np.array([1.0, 0.0])


def fit_cubics(d: np.ndarray, t1: np.ndarray, t2: np.ndarray, tol: float, depth: int = 0) -> list[np.ndarray]:
    """Schneider's recursive fit of an open polyline d; max point distance <= tol."""
    if len(d) == 2 or np.linalg.norm(d[-1] - d[0]) < 1e-9 and len(d) < 4:
        seg = np.linalg.norm(d[-1] - d[0]) / 3
        return [np.array([d[0], d[0] + seg * t1, d[-1] + seg * t2, d[-1]])]
    u = _chord_param(d)
    c = _generate(d, u, t1, t2)
    for _ in range(6):
        err = np.linalg.norm(_bez(c, u) - d, axis=1)
        if err.max() <= tol:
            return [c]
        if err.max() > 6 * tol:
            break
        u = _reparam(c, d, u)
        c = _generate(d, u, t1, t2)
    err = np.linalg.norm(_bez(c, u) - d, axis=1)
    if err.max() <= tol or depth > 40 or len(d) < 3:
        return [c]
    k = int(np.clip(np.argmax(err[1:-1]) + 1, 1, len(d) - 2))
    tc = _unit(d[k - 1] - d[k + 1])
    return fit_cubics(d[: k + 1], t1, tc, tol, depth + 1) + fit_cubics(d[k:], -tc, t2, tol, depth + 1)


def _end_tangent(d: np.ndarray, reach: float = 2.5) -> np.ndarray:
    """Unit tangent leaving d[0] into the run, from points within ``reach`` px."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(d, axis=0), axis=1))])
    k = int(np.clip(np.searchsorted(s, reach), 1, len(d) - 1))
    return _unit(d[1 : k + 1].mean(0) - d[0])


def smooth_run(d: np.ndarray, window: int = 2, passes: int = 2, closed: bool = False) -> np.ndarray:
    """Moving average that removes the pixel staircase; open runs keep their end points (corners)."""
    out = d.astype(np.float64).copy()
    n = len(d)
    if n < 2 * window + 3:
        return out
    for _ in range(passes):
        if closed:
            acc = sum(np.roll(out, k, axis=0) for k in range(-window, window + 1))
            out = acc / (2 * window + 1)
            continue
        cs = np.concatenate([np.zeros((1, 2)), np.cumsum(out, axis=0)])
        i = np.arange(n)
        w = np.minimum(np.minimum(i, n - 1 - i), window)  # shrink the window near the ends
        out = (cs[i + w + 1] - cs[i - w]) / (2 * w + 1)[:, None]
    return out


def _side_line(pts: np.ndarray, i: int, step: int, reach: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line (centroid, unit direction away from corner i) of the contour beside it."""
    n = len(pts)
    idx, arc, k = [], 0.0, 1
    while k < n // 2 and arc < reach:
        arc += float(np.linalg.norm(pts[(i + step * k) % n] - pts[(i + step * (k - 1)) % n]))
        idx.append((i + step * k) % n)
        k += 1
    q = pts[idx[1:]] if len(idx) > 2 else pts[idx]
    c = q.mean(0)
    _, _, vt = np.linalg.svd(q - c)
    d = vt[0]
    if np.dot(d, q[-1] - q[0]) < 0:
        d = -d
    return c, d


def _corner_fit(pts: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corner position (intersection of the side lines when close) and its two outgoing tangents."""
    c1, d1 = _side_line(pts, i, +1)
    c2, d2 = _side_line(pts, i, -1)
    p = pts[i]
    a = np.array([d1, -d2]).T
    if abs(np.linalg.det(a)) > 1e-3:
        s = np.linalg.solve(a, c2 - c1)
        x = c1 + s[0] * d1
        if np.linalg.norm(x - p) < 2.5:
            p = x
    return p, d1, d2


def trace_contour(pts: np.ndarray, tol: float = 0.5, corner_angle: float = 70.0) -> np.ndarray:
    """Closed cubic chain [S, 4, 2] fitted to one closed contour (staircase smoothed first)."""
    n = len(pts)
    corners = find_corners(pts, corner_angle)
    if not corners:
        pts = smooth_run(pts, closed=True)
    if corners:
        starts, smooth_at = corners, False
    else:  # a smooth loop: four splits with central tangents
        starts, smooth_at = [int(round(i * n / 4)) % n for i in range(4)], True
    starts = sorted(set(starts))
    fits = {} if smooth_at else {i: _corner_fit(pts, i) for i in starts}
    out: list[np.ndarray] = []
    for k, a in enumerate(starts):
        b = starts[(k + 1) % len(starts)]
        idx = np.arange(a, b + 1) if b > a else np.concatenate([np.arange(a, n), np.arange(0, b + 1)])
        d = pts[idx] if smooth_at else smooth_run(pts[idx])
        if len(d) < 2:
            continue
        if smooth_at:
            t1 = _unit(pts[(a + 1) % n] - pts[(a - 1) % n])
            t2 = -_unit(pts[(b + 1) % n] - pts[(b - 1) % n])
        else:
            d = d.copy()
            d[0], t1 = fits[a][0], fits[a][1]
            d[-1], t2 = fits[b][0], fits[b][2]
        out.extend(fit_cubics(d, t1, t2, tol))
    return np.stack(out)


def trace_mask(mask: np.ndarray, tol: float = 0.5, corner_angle: float = 70.0,
               min_area: float = 2.0) -> list[np.ndarray]:
    """Cubic chains [S, 4, 2] (pixels) of every outer boundary and hole of a binary mask."""
    return [trace_contour(c, tol, corner_angle) for c in contours(mask, min_area) if len(c) >= 3]


def chains_mask(chains: list[np.ndarray], width: int, height: int) -> np.ndarray:
    """Evenodd fill of traced chains at pixel centres (what the traced path renders as)."""
    if not chains:
        return np.zeros((height, width), bool)
    cub = np.concatenate(chains)
    spans, at = [], 0
    for c in chains:
        spans.append((at, len(c)))
        at += len(c)
    return fill_polygons(flatten(cub, spans, 0.05), width, height, "evenodd")


def chains_to_path(chains: list[np.ndarray], to_user: np.ndarray, fill: np.ndarray,
                   path_id: str | None = None) -> Path:
    """A closed evenodd Scene path from cubic chains, mapped to user units by ``to_user`` (3x3)."""
    import torch  # noqa: PLC0415

    pts, segs = [], []
    for ch in chains:
        p = np.concatenate([ch[:, 0:3].reshape(-1, 2)])  # P0 c1 c2 per segment; last wraps
        pts.append(apply_affine(to_user, p))
        segs.append(len(ch))
    arr = np.concatenate(pts) if pts else np.zeros((0, 2))
    return Path(points=torch.tensor(arr, dtype=torch.float32), segments=segs, closed=[True] * len(segs),
                fill=torch.tensor(np.asarray(fill, np.float32)), fill_rule="evenodd", id=path_id,
                attrs={"data-source": "traced"})
