"""Local Procrustes loss: keeps every small run of control points close to a similar copy of itself.

For each control point, its window is the ``window`` (default 4) consecutive control points of its
subpath starting there, cyclic on closed subpaths (one window per point) and sliding on open ones.
``ProDist`` between the initial window X and the current one Y is the residual after the best 2D
similarity (rotation, uniform scale, translation) taking X onto Y, in closed form: with both windows
centred and read as complex numbers, the optimal map is ``a = Σ conj(x)·y / Σ|x|²`` and

    residual = Σ|y|² − |Σ conj(x)·y|² / Σ|x|²,   ProDist = sqrt(residual + 1e-8)

(the released code's SVD route gives the same number; the 1e-8 keeps the gradient finite at 0).
The loss sums ProDist over all windows of all paths (the paper's formula) or, with
``reduction="mean"``, averages it as the released code does; the optimizer defaults to the mean
because the released code's λ and 300× pyramid loss are balanced for it. Every window is gathered
from one concatenated point tensor, so the whole loss is a handful of vector ops whatever the
number of paths.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch

from ..scene import Scene


def window_index(spans: Sequence[tuple[int, bool]], window: int = 4) -> torch.Tensor:
    """Indices ``[Nw, window]`` into the concatenation of subpaths given as (point count, closed)."""
    rows: list[torch.Tensor] = []
    at = 0
    for count, closed in spans:
        base = torch.arange(window)
        if closed:
            starts = torch.arange(count)
            rows.append(at + (starts[:, None] + base[None, :]) % count)
        elif count >= window:
            starts = torch.arange(count - window + 1)
            rows.append(at + starts[:, None] + base[None, :])
        at += count
    if not rows:
        return torch.zeros((0, window), dtype=torch.long)
    return torch.cat(rows)


def scene_spans(scene: Scene) -> list[tuple[int, bool]]:
    """(point count, closed) of every subpath of every path, in scene order."""
    spans: list[tuple[int, bool]] = []
    for p in scene.paths:
        for n, c in zip(p.segments, p.closed, strict=True):
            spans.append((3 * n + (0 if c else 1), c))
    return spans


def procrustes_distances(x: torch.Tensor, y: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """ProDist per window for windows ``x`` (reference) and ``y`` (current), both ``[Nw, k, 2]``."""
    xc = x - x.mean(dim=1, keepdim=True)
    yc = y - y.mean(dim=1, keepdim=True)
    sxx = (xc * xc).sum(dim=(1, 2))
    syy = (yc * yc).sum(dim=(1, 2))
    dot = (xc * yc).sum(dim=(1, 2))
    cross = (xc[..., 0] * yc[..., 1] - xc[..., 1] * yc[..., 0]).sum(dim=1)
    residual = syy - (dot * dot + cross * cross) / (sxx + 1e-12)
    return torch.sqrt(residual.clamp_min(0.0) + eps)


class LocalProcrustes:
    """The loss for one Scene's topology, against that Scene's current points as reference.

    ``scale`` multiplies coordinates first (user units → working pixels) so that the loss and
    λ mean the same thing whatever the viewBox.
    """

    def __init__(
        self,
        reference: Scene,
        *,
        window: int = 4,
        scale: float = 1.0,
        reduction: Literal["sum", "mean"] = "sum",
        path_weights: Sequence[float] | None = None,
    ):
        self.window = window
        self.scale = float(scale)
        self.reduction = reduction
        self.index = window_index(scene_spans(reference), window)
        self.weights: torch.Tensor | None = None
        if path_weights is not None:
            if len(path_weights) != len(reference.paths):
                raise ValueError(f"{len(path_weights)} path weights for {len(reference.paths)} paths")
            per_window: list[float] = []
            for p, wgt in zip(reference.paths, path_weights, strict=True):
                spans = [(3 * n + (0 if c else 1), c) for n, c in zip(p.segments, p.closed, strict=True)]
                per_window += [float(wgt)] * len(window_index(spans, window))
            self.weights = torch.tensor(per_window, dtype=torch.float64)
        ref = self._concat([p.points for p in reference.paths]).detach()
        self.reference_windows = ref[self.index] if len(self.index) else ref.new_zeros((0, window, 2))

    def _concat(self, points: Sequence[torch.Tensor]) -> torch.Tensor:
        if not points:
            return torch.zeros((0, 2))
        return torch.cat(list(points)) * self.scale

    def distances(self, scene_or_points: Scene | Sequence[torch.Tensor]) -> torch.Tensor:
        """ProDist of every window, ``[Nw]``."""
        pts = scene_or_points.paths if isinstance(scene_or_points, Scene) else None
        points = [p.points for p in pts] if pts is not None else list(scene_or_points)  # type: ignore[arg-type]
        cur = self._concat(points)
        if len(self.index) == 0:
            return cur.new_zeros((0,))
        ref = self.reference_windows.to(cur.dtype)
        return procrustes_distances(ref, cur[self.index])

    def __call__(self, scene_or_points: Scene | Sequence[torch.Tensor]) -> torch.Tensor:
        d = self.distances(scene_or_points)
        if len(d) == 0:
            return d.sum()
        if self.weights is not None:
            # per-path weights scale each window; the mean still divides by the window count so
            # that weight 1 everywhere is the plain loss
            d = d * self.weights.to(d.dtype)
        return d.sum() if self.reduction == "sum" else d.mean()
