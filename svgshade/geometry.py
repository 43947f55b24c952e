"""Scene geometry in working-resolution pixels: cubics, flattening and an exact scanline fill.

Alignment (moved and traced paths), reclaim (left-out paths against traced ones) and the
evaluation tools (ground-truth shapes) all need binary masks of paths at a working resolution. A
numpy scanline fill at pixel centres is exact for polygons, needs no OpenGL context and is fast
enough to score candidate transforms, so it lives at package level beside the Scene it reads.
"""

from __future__ import annotations

import numpy as np

from .scene import Path, Scene


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (0 when both are empty)."""
    u = float((a | b).sum())
    return float((a & b).sum()) / u if u else 0.0


def pixel_affine(scene: Scene, width: int, height: int) -> np.ndarray:
    """3x3 matrix mapping the scene's user units to working pixels (viewBox stretched to W x H)."""
    mx, my, vw, vh = scene.canvas.view_box
    sx, sy = width / float(vw), height / float(vh)
    return np.array([[sx, 0.0, -mx * sx], [0.0, sy, -my * sy], [0.0, 0.0, 1.0]])


def apply_affine(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a 3x3 affine matrix to [N, 2] points."""
    pts = np.asarray(pts, dtype=np.float64)
    return pts @ m[:2, :2].T + m[:2, 2]


def path_cubics(path: Path, m: np.ndarray | None = None) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Control points [S, 4, 2] of every fill segment (open subpaths closed) and (first, count) spans."""
    pts = path.points.detach().cpu().numpy().astype(np.float64)
    if m is not None:
        pts = apply_affine(m, pts)
    if pts.shape[0] == 0:
        return np.zeros((0, 4, 2)), []
    idx, spans = path.cubic_index(close_open=True)
    idx = idx.numpy()
    if idx.size == 0:
        return np.zeros((0, 4, 2)), []
    out = np.zeros((idx.shape[0], 4, 2))
    for k in range(4):
        out[:, k] = pts[np.maximum(idx[:, k], 0)]
    line = idx[:, 1] < 0
    if line.any():  # straight closing segment: handles at 1/3 and 2/3
        out[line, 1] = out[line, 0] + (out[line, 3] - out[line, 0]) / 3.0
        out[line, 2] = out[line, 0] + 2.0 * (out[line, 3] - out[line, 0]) / 3.0
    return out, [(a, n) for a, n, _ in spans]


def bezier(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of cubics c [S, 4, 2] at parameters t [T] -> [S, T, 2]."""
    t = np.asarray(t, dtype=np.float64)[None, :, None]
    u = 1.0 - t
    return (u**3 * c[:, None, 0] + 3 * u * u * t * c[:, None, 1] + 3 * u * t * t * c[:, None, 2]
            + t**3 * c[:, None, 3])


def flatten(cubics: np.ndarray, spans: list[tuple[int, int]], tol: float = 0.1) -> list[np.ndarray]:
    """One closed polyline [N, 2] per subpath, chord error <= tol (Wang's bound, as the rasterizer)."""
    polys: list[np.ndarray] = []
    for first, count in spans:
        chunks = []
        for c in cubics[first:first + count]:
            m = max(np.linalg.norm(c[0] - 2 * c[1] + c[2]), np.linalg.norm(c[1] - 2 * c[2] + c[3]))
            n = int(np.clip(np.ceil(np.sqrt(0.75 * m / tol)), 1, 256))
            chunks.append(bezier(c[None], np.arange(n) / n)[0])
        if chunks:
            polys.append(np.vstack(chunks))
    return polys


def fill_polygons(polys: list[np.ndarray], width: int, height: int, rule: str = "nonzero") -> np.ndarray:
    """Boolean mask of pixel centres inside closed polylines (nonzero or evenodd winding)."""
    diff = np.zeros((height, width + 1), dtype=np.int32)
    for p in polys:
        if len(p) < 2:
            continue
        a, b = p, np.roll(p, -1, axis=0)
        y0, y1 = a[:, 1], b[:, 1]
        keep = y0 != y1
        a, b, y0, y1 = a[keep], b[keep], y0[keep], y1[keep]
        if len(a) == 0:
            continue
        d = np.where(y1 > y0, 1, -1).astype(np.int32)
        ymin, ymax = np.minimum(y0, y1), np.maximum(y0, y1)
        r0 = np.clip(np.ceil(ymin - 0.5), 0, height).astype(np.int64)
        r1 = np.clip(np.ceil(ymax - 0.5), 0, height).astype(np.int64)
        cnt = r1 - r0
        ok = cnt > 0
        if not ok.any():
            continue
        a, b, d, r0, cnt = a[ok], b[ok], d[ok], r0[ok], cnt[ok]
        e = np.repeat(np.arange(len(a)), cnt)
        rows = r0[e] + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        yc = rows + 0.5
        t = (yc - a[e, 1]) / (b[e, 1] - a[e, 1])
        xc = a[e, 0] + t * (b[e, 0] - a[e, 0])
        col = np.clip(np.floor(xc - 0.5) + 1, 0, width).astype(np.int64)
        np.add.at(diff, (rows, col), d[e])
    wind = np.cumsum(diff[:, :width], axis=1)
    if rule == "evenodd":
        return (wind % 2) != 0
    return wind != 0


def fill_mask(path: Path, width: int, height: int, m: np.ndarray) -> np.ndarray:
    """Fill mask of one path at the working resolution (its fill rule)."""
    cubics, spans = path_cubics(path, m)
    if len(cubics) == 0:
        return np.zeros((height, width), bool)
    return fill_polygons(flatten(cubics, spans), width, height, path.fill_rule)


def stroke_mask(path: Path, width: int, height: int, m: np.ndarray) -> np.ndarray:
    """Approximate stroke mask: the flattened outline drawn with the stroke's width (round joins)."""
    import cv2  # noqa: PLC0415

    out = np.zeros((height, width), np.uint8)
    if path.stroke is None or path.points.shape[0] == 0:
        return out.astype(bool)
    k = float(np.sqrt(abs(np.linalg.det(m[:2, :2]))))
    w = max(1, int(round(float(path.stroke.width) * k)))
    pts = apply_affine(m, path.points.detach().cpu().numpy())
    idx, spans = path.cubic_index(close_open=False)
    idx = idx.numpy()
    for first, count, is_open in spans:
        if count == 0:
            continue
        c = pts[idx[first:first + count]]
        poly = flatten(c, [(0, count)], 0.2)[0]
        poly = np.vstack([poly, c[-1, 3][None]])
        sh = 4  # fixed-point sub-pixel precision of cv2.polylines
        cv2.polylines(out, [np.round((poly - 0.5) * (1 << sh)).astype(np.int32)], not is_open, 1, w,
                      cv2.LINE_8, sh)
    return out.astype(bool)


def path_mask(path: Path, width: int, height: int, m: np.ndarray) -> np.ndarray:
    """What a path covers at the working resolution: its fill (if any) and its stroke (if any)."""
    out = fill_mask(path, width, height, m) if (path.fill is not None or path.fill_paint is not None) \
        else np.zeros((height, width), bool)
    if path.stroke is not None:
        out |= stroke_mask(path, width, height, m)
    return out


def outline_points(path: Path, m: np.ndarray, n: int = 256) -> np.ndarray:
    """About n points sampled along the path's outline by arc length (all subpaths), pixels."""
    cubics, spans = path_cubics(path, m)
    if len(cubics) == 0:
        return np.zeros((0, 2))
    dense = bezier(cubics, np.linspace(0, 1, 17))  # [S, 17, 2]
    seglen = np.linalg.norm(np.diff(dense, axis=1), axis=-1).sum(1)
    total = seglen.sum()
    if total <= 0:
        return dense[:, 0]
    out = []
    for c, length in zip(cubics, seglen, strict=True):
        k = max(1, int(round(n * length / total)))
        out.append(bezier(c[None], np.arange(k) / k)[0])
    return np.vstack(out)


def transform_path_points(path: Path, m: np.ndarray) -> np.ndarray:
    """The path's control points mapped through the 3x3 affine m (float32 numpy)."""
    return apply_affine(m, path.points.detach().cpu().numpy()).astype(np.float32)
