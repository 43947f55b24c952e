"""Differentiable curvature variation: the Smooth metric's ``v_path`` as a loss term.

Same sampling and terms as :func:`svgshade.metrics.path_curvature_variation` (16 samples per
cubic, uniform in t; ``|κ_{i+1} − κ_i| · e_i``; divided by the path's segment count), in torch so
that the optimizer can penalize the roughness it adds when it bends reused shapes or refits
traced ones. The terms are scale invariant, so no canvas normalization is needed. Coincident
samples (zero-length handles) are dropped with a mask computed without gradient, as the metric
merges them; their angle would be undefined.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from ..scene import Path, Scene

_EDGE_EPS = 1e-9
_SAMPLES = 16


def _bernstein(dtype: torch.dtype) -> torch.Tensor:
    t = torch.arange(_SAMPLES, dtype=dtype) / _SAMPLES
    return torch.stack([(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3], dim=1)


def _terms(verts: torch.Tensor, closed: bool) -> torch.Tensor:
    """|κ_{i+1} − κ_i| · e_i over one sampled outline (torch twin of the metric's terms)."""
    ring = torch.cat([verts, verts[:1]]) if closed else verts
    d = ring[1:] - ring[:-1]
    with torch.no_grad():
        keep = d.norm(dim=1) > _EDGE_EPS
    d = d[keep]
    if len(d) < 3:
        return d.new_zeros((0,))
    e = torch.sqrt((d * d).sum(dim=1) + 1e-30)
    if closed:
        dp, ep = torch.roll(d, 1, dims=0), torch.roll(e, 1)
        theta = torch.atan2(dp[:, 0] * d[:, 1] - dp[:, 1] * d[:, 0], (dp * d).sum(dim=1))
        kappa = 2.0 * theta / (ep + e)
        return (torch.roll(kappa, -1) - kappa).abs() * e
    dp, dn = d[:-1], d[1:]
    theta = torch.atan2(dp[:, 0] * dn[:, 1] - dp[:, 1] * dn[:, 0], (dp * dn).sum(dim=1))
    kappa = 2.0 * theta / (e[:-1] + e[1:])
    return (kappa[1:] - kappa[:-1]).abs() * e[1:-1]


def path_variation(path: Path, points: torch.Tensor | None = None, size: float = 1.0) -> torch.Tensor | None:
    """The path's curvature variation per segment (differentiable in ``points``), or None.

    ``size`` is the canvas' longer viewBox side: an open subpath ending within 1e-6 of it from its
    start counts as closed, as in the metric."""
    pts = path.points if points is None else points
    idx, spans = path.cubic_index(close_open=False)
    if idx.numel() == 0:
        return None
    cubics = pts[idx]  # [S, 4, 2]
    basis = _bernstein(pts.dtype)
    total: torch.Tensor | None = None
    segments = 0
    for (first, count, is_open), off in zip(spans, path.subpath_offsets(), strict=True):
        if count == 0:
            continue
        seg = cubics[first:first + count]
        verts = torch.einsum("nk,skd->snd", basis, seg).reshape(-1, 2)
        closed = not is_open
        if is_open:
            end = seg[-1, 3]
            if float((end - pts[off]).detach().norm()) / size <= 1e-6:
                closed = True
            else:
                verts = torch.cat([verts, end[None]])
        terms = _terms(verts, closed)
        if len(terms):
            s = terms.sum()
            total = s if total is None else total + s
            segments += count
    return total / segments if total is not None and segments else None


def curvature_variation(scene_or_points: Scene | Sequence[torch.Tensor], reference: Scene) -> torch.Tensor:
    """Mean over paths of ``path_variation`` (the quantity Smooth = 1 / (1 + ·) is built on).

    ``reference`` supplies the topology; points may come from another Scene of it or a list.
    """
    if isinstance(scene_or_points, Scene):
        points = [p.points for p in scene_or_points.paths]
    else:
        points = list(scene_or_points)
    size = float(max(reference.canvas.view_box[2], reference.canvas.view_box[3]))
    values = [v for p, q in zip(reference.paths, points, strict=True)
              if (v := path_variation(p, q, size)) is not None]
    if not values:
        return points[0].new_zeros(()) if points else torch.zeros(())
    return torch.stack(values).mean()
