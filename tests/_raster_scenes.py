"""Scene builders shared by the tests (polygons, rectangles, circles, random curvy paths)."""

from __future__ import annotations

import math

import numpy as np
import torch

from svgshade.scene import Canvas, Layer, Mask, Path, Scene, Stroke

K = 0.5522847498  # cubic circle constant


def poly_points(pts, dtype=torch.float64) -> torch.Tensor:
    """Closed polygon as exact straight cubics (handles at 1/3, 2/3)."""
    p = torch.tensor(pts, dtype=dtype)
    out = []
    for i in range(len(p)):
        a, b = p[i], p[(i + 1) % len(p)]
        out += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
    return torch.stack(out)


def circle_points(cx: float, cy: float, r: float, dtype=torch.float64, reverse: bool = False) -> torch.Tensor:
    """Closed 4-cubic circle (the usual kappa approximation)."""
    pts = []
    for i in range(4):
        a0 = i * math.pi / 2
        a1 = a0 + math.pi / 2
        p0 = (cx + r * math.cos(a0), cy + r * math.sin(a0))
        t0 = (-math.sin(a0), math.cos(a0))
        p3 = (cx + r * math.cos(a1), cy + r * math.sin(a1))
        t1 = (-math.sin(a1), math.cos(a1))
        pts += [p0, (p0[0] + K * r * t0[0], p0[1] + K * r * t0[1]),
                (p3[0] - K * r * t1[0], p3[1] - K * r * t1[1])]
    t = torch.tensor(pts, dtype=dtype)
    if reverse:
        t = torch.cat([t[:1], t[1:].flip(0)])
    return t


def fill_path(points: torch.Tensor, color, rule: str = "nonzero", segments=None, closed=None, **kw) -> Path:
    n = points.shape[0] // 3
    return Path(points=points, segments=segments or [n], closed=closed or [True],
                fill=torch.tensor(color, dtype=points.dtype), fill_rule=rule, **kw)


def rect_path(x0: float, y0: float, w: float, h: float, color, **kw) -> Path:
    """Axis-aligned rectangle as four straight float32 cubics; ``color`` RGB, RGBA or None (no fill)."""
    pts = poly_points([(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)], dtype=torch.float32)
    fill = None if color is None else torch.tensor([*color, 1.0][:4] if len(color) == 3 else color,
                                                   dtype=torch.float32)
    return Path(points=pts, segments=[4], closed=[True], fill=fill, **kw)


def scene(paths, w: float = 64, h: float = 64, view_box=None) -> Scene:
    return Scene(Canvas(w, h, view_box or (0, 0, w, h)), list(paths))


def random_scene(seed: int, n: int, size: int, strokes: bool = True, dtype=torch.float64) -> Scene:
    """n closed blobs of 4-6 cubic segments around random centres, random colours, some stroked."""
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        segs = int(rng.integers(4, 7))
        c = rng.uniform(0.2 * size, 0.8 * size, 2)
        r = rng.uniform(0.1 * size, 0.3 * size)
        ang = np.sort(rng.uniform(0, 2 * np.pi, 3 * segs))
        rad = r * rng.uniform(0.6, 1.2, 3 * segs)
        pts = np.stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)], 1)
        col = [*rng.uniform(0, 1, 3), rng.uniform(0.5, 0.95)]
        p = Path(points=torch.tensor(pts, dtype=dtype), segments=[segs], closed=[True],
                 fill=torch.tensor(col, dtype=dtype), fill_rule="evenodd" if i % 3 == 2 else "nonzero")
        if strokes and i % 2 == 1:
            p.stroke = Stroke(color=torch.tensor([*rng.uniform(0, 1, 3), 0.9], dtype=dtype),
                              width=torch.tensor(float(rng.uniform(1.5, 4)), dtype=dtype),
                              linecap="round")
        paths.append(p)
    return scene(paths, size, size)


def random_layered_scene(seed: int, n: int, size: int, modes) -> Scene:
    """A random float32 scene with nested layers (random opacity, blend from ``modes``,
    isolation) and random masks (luminance / alpha, regions, masks of masks, layers inside)."""
    rng = np.random.default_rng(seed)
    sc = random_scene(seed, n, size, strokes=True, dtype=torch.float32)
    layers: list[Layer] = []

    def mask(depth: int) -> Mask:
        k = int(rng.integers(1, 4))
        ms = random_scene(seed * 7 + depth, k, size, strokes=False, dtype=torch.float32).paths
        m = Mask(paths=ms, kind="alpha" if rng.random() < 0.4 else "luminance")
        if rng.random() < 0.5:
            x, y = rng.uniform(0, size / 3, 2)
            w, h = rng.uniform(size / 3, size, 2)
            m.region = (float(x), float(y), float(w), float(h))
            m.transform = (1.0, 0.0, 0.2, 1.0, -3.0, 1.0) if rng.random() < 0.5 else m.transform
        if len(ms) >= 2 and rng.random() < 0.5:
            m.layers = [Layer(0, 2, opacity=float(rng.uniform(0.3, 1)), blend=str(rng.choice(modes)))]
        if depth < 1 and rng.random() < 0.4:
            m.mask = mask(depth + 1)
        return m

    def split(lo: int, hi: int, depth: int) -> None:
        p = lo
        while p < hi and depth < 3:
            a = int(rng.integers(p, hi))
            b = int(rng.integers(a + 1, hi + 1))
            la = Layer(a, b, opacity=float(rng.choice([1.0, rng.uniform(0.2, 0.9)])),
                       blend=str(rng.choice(modes)), isolate=bool(rng.random() < 0.3))
            if rng.random() < 0.4:
                la.mask = mask(0)
            layers.append(la)
            split(a, b, depth + 1)
            p = b + int(rng.integers(0, 2))

    split(0, n, 0)
    sc.layers = layers
    return sc
