"""Exemplar segments: the visible region of each exemplar path, from the rasterizer's ID pass.

A path's visible region is what later paths do not cover. The ID pass gives it directly (the
topmost path with coverage > 0.5 per pixel). ``backend="auto"`` uses the GLSL shader backend when
a context can be made, else the numpy reference twin; ``"polygon"`` is this package's own exact
scanline fill (fills only, solid colours), used when the rasterizer is not importable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..backends import AUTO, POLYGON, candidates, check_backend
from ..errors import RenderError
from ..geometry import fill_mask, pixel_affine, stroke_mask
from ..scene import Path, Scene


@dataclass
class Segments:
    """Per-pixel owner of the exemplar render and what each path looks like there."""

    ids: np.ndarray  # [H, W] int64, index of the topmost filled path, -1 none
    image: np.ndarray  # [H, W, 3] float RGB of the exemplar composited on white
    filled: list[int]  # indices of paths that draw something (fill or stroke): the matchable ones
    backend: str  # backend that actually ran

    def mask(self, i: int) -> np.ndarray:
        return self.ids == i

    def visible_area(self) -> np.ndarray:
        return np.bincount(self.ids[self.ids >= 0].ravel(), minlength=0)


def paint_rgba(path: Path) -> np.ndarray:
    """Straight RGBA of a path's fill; gradients give their mean stop colour."""
    if path.fill_paint is not None and path.fill_paint.stops:
        c = np.mean([s.color for s in path.fill_paint.as_floats().stops], axis=0)
        a = float(path.fill[3]) if path.fill is not None else 1.0
        return np.array([c[0], c[1], c[2], c[3] * a])
    if path.fill is None:
        return np.zeros(4)
    return path.fill.detach().cpu().numpy().astype(np.float64)


def _polygon(scene: Scene, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    m = pixel_affine(scene, width, height)
    ids = np.full((height, width), -1, np.int64)
    img = np.ones((height, width, 3))
    for i, p in enumerate(scene.paths):
        layers = []
        if p.fill is not None or p.fill_paint is not None:
            layers.append((fill_mask(p, width, height, m), paint_rgba(p)))
        if p.stroke is not None:
            layers.append((stroke_mask(p, width, height, m), p.stroke.color.detach().cpu().numpy()))
        for mk, c in layers:
            if c[3] <= 0:
                continue
            img[mk] = c[3] * c[:3] + (1 - c[3]) * img[mk]
            if c[3] > 0.5:
                ids[mk] = i
    return ids, img


def _to_rgb(out: object) -> np.ndarray:
    arr = out.detach().cpu().numpy() if hasattr(out, "detach") else np.asarray(out)
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[0] in (3, 4) and arr.shape[-1] not in (3, 4):
        arr = np.moveaxis(arr, 0, -1)
    if arr.shape[-1] == 4:  # straight RGBA: over white
        return np.clip(arr[..., :3] * arr[..., 3:4] + (1.0 - arr[..., 3:4]), 0, 1)
    return np.clip(arr[..., :3], 0, 1)


def _raster(scene: Scene, width: int, height: int, backend: str) -> tuple[np.ndarray, np.ndarray, str]:
    import torch  # noqa: PLC0415

    import svgshade.raster.render as rr  # noqa: PLC0415 - optional dependency inside the package

    last: Exception | None = None
    for b in candidates(backend):
        try:
            ids, _vis = rr.render_ids(scene, width, height, backend=b)
            with torch.no_grad():
                img = _to_rgb(rr.render(scene, width, height, background=(1.0, 1.0, 1.0), backend=b))
            ids = ids.detach().cpu().numpy() if hasattr(ids, "detach") else np.asarray(ids)
            return ids.astype(np.int64), img, b
        except (RenderError, RuntimeError, ImportError, ValueError, IndexError) as exc:
            last = exc
    raise RenderError(f"no render backend could draw the exemplar: {last}")


def exemplar_segments(scene: Scene, width: int, height: int, backend: str = "auto") -> Segments:
    """Visible region of every exemplar path at the working resolution."""
    check_backend(backend, also=(AUTO, POLYGON))
    filled = [i for i, p in enumerate(scene.paths)
              if p.fill is not None or p.fill_paint is not None or p.stroke is not None]
    if backend == POLYGON or not scene.paths:
        ids, img = _polygon(scene, width, height)
        used = "polygon"
    else:
        try:
            ids, img, used = _raster(scene, width, height, backend)
        except ImportError:
            if backend != "auto":
                raise RenderError("svgshade.raster is not available; use backend='polygon'") from None
            ids, img = _polygon(scene, width, height)
            used = "polygon"
    return Segments(ids=ids, image=img, filled=filled, backend=used)


def downsample(ids: np.ndarray, n: int, grid: tuple[int, int]) -> np.ndarray:
    """Share of each feature-grid cell covered by each label: [n, gh, gw] (area pooling)."""
    import cv2  # noqa: PLC0415

    gh, gw = grid
    out = np.zeros((n, gh, gw), np.float32)
    for i in range(n):
        m = (ids == i).astype(np.float32)
        if m.any():
            out[i] = cv2.resize(m, (gw, gh), interpolation=cv2.INTER_AREA)
    return out
