"""Differentiable curvature variation: the Smooth metric's ``v_path`` as a loss term.

Same sampling and terms as :func:`svgshade.metrics.path_curvature_variation` (16 samples per
cubic, uniform in t; ``|κ_{i+1} − κ_i| · e_i``; divided by the path's segment count), in torch so
that the optimizer can penalize the roughness it adds when it bends reused shapes or refits
traced ones. The terms are scale invariant, so no canvas normalization is needed. Coincident
samples (zero-length handles) are dropped with a mask computed without gradient, as the metric
merges them; their angle would be undefined.

:class:`CurvatureVariation` does the whole scene in a few tensor operations (the topology is
indexed once; the masks, which depend on the current points, are rebuilt each call in numpy):
per path and per subpath, a loop of small torch operations was the larger part of the loss and a
third of the backward time on a 22-path emoji (tools/bench_customize.py: loss 11.9 -> 6.3 ms,
backward 19.8 -> 13.3 ms per iteration).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..scene import Path, Scene

_EDGE_EPS = 1e-9
_SAMPLES = 16


def _bernstein(dtype: torch.dtype) -> torch.Tensor:
    t = torch.arange(_SAMPLES, dtype=dtype) / _SAMPLES
    return torch.stack([(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3], dim=1)


class CurvatureVariation:
    """Per-path curvature variation of any points with ``reference``'s topology.

    Each subpath is sampled as in the metric (16 samples per cubic; an open subpath adds its end
    point unless that end is within 1e-6 of the canvas from its start, which makes it closed);
    edges shorter than 1e-9 are dropped; each kept edge pair gives a turning angle θ and
    κ = 2θ / (e_prev + e), each consecutive κ pair one term |Δκ| · e. A path's value is the sum of
    its terms over the segments of the subpaths that have terms."""

    def __init__(self, reference: Scene | Sequence[Path], size: float | None = None) -> None:
        paths = list(reference.paths) if isinstance(reference, Scene) else list(reference)
        if size is None:
            if not isinstance(reference, Scene):
                raise TypeError("size is needed when reference is a list of paths")
            size = float(max(reference.canvas.view_box[2], reference.canvas.view_box[3]))
        self.size = float(size)
        self.n_paths = len(paths)
        cubics: list[torch.Tensor] = []
        self._subpaths: list[tuple[int, int, np.ndarray, int, int]] = []  # path, count, samples, start, end
        point_at = cubic_at = 0
        for k, path in enumerate(paths):
            idx, spans = path.cubic_index(close_open=False)
            if idx.numel():
                cubics.append(idx + point_at)
            for (first, count, is_open), off in zip(spans, path.subpath_offsets(), strict=True):
                if count == 0:
                    continue
                g = cubic_at + first
                samples = np.arange(g * _SAMPLES, (g + count) * _SAMPLES)
                end = int(idx[first + count - 1, 3]) + point_at if is_open else -1
                self._subpaths.append((k, count, samples, off + point_at, end))
            point_at += int(path.points.shape[0])
            cubic_at += int(idx.shape[0])
        self._cubics = torch.cat(cubics) if cubics else torch.zeros((0, 4), dtype=torch.long)
        self._n_samples = cubic_at * _SAMPLES

    def per_path(self, points: Sequence[torch.Tensor]) -> tuple[torch.Tensor, np.ndarray]:
        """(value per path [P], which paths have any term [P] bool)."""
        pts = list(points)
        if len(pts) != self.n_paths:
            raise ValueError(f"{len(pts)} point tensors for {self.n_paths} paths")
        allp = torch.cat(pts) if pts else torch.zeros((0, 2))
        out = allp.new_zeros((self.n_paths,))
        valid = np.zeros(self.n_paths, bool)
        if not self._subpaths:
            return out, valid
        dev = allp.device
        basis = _bernstein(allp.dtype).to(dev)
        verts = torch.einsum("nk,skd->snd", basis, allp[self._cubics.to(dev)]).reshape(-1, 2)
        ends = [e for *_, e in self._subpaths if e >= 0]
        if ends:
            verts = torch.cat([verts, allp[torch.tensor(ends, dtype=torch.long, device=dev)]])
        vd = verts.detach().cpu().double().numpy()
        pd = allp.detach().cpu().double().numpy()
        edge_a, edge_b, ang_p, ang_c, term_i, term_j, term_e, term_path = ([] for _ in range(8))
        segments = np.zeros(self.n_paths)
        n_edges = n_kappa = 0
        end_slot = self._n_samples
        for k, count, samples, start, end in self._subpaths:
            closed = end < 0
            ring = samples
            if not closed:
                if np.linalg.norm(pd[end] - pd[start]) / self.size <= 1e-6:
                    closed = True
                else:
                    ring = np.append(samples, end_slot)
                end_slot += 1
            a, b = (ring, np.roll(ring, -1)) if closed else (ring[:-1], ring[1:])
            keep = np.linalg.norm(vd[b] - vd[a], axis=1) > _EDGE_EPS
            a, b = a[keep], b[keep]
            m = len(a)
            if m < 3:
                continue
            g = n_edges + np.arange(m)
            if closed:  # every edge has a predecessor (cyclic), every κ a successor
                ang_p.append(np.roll(g, 1))
                ang_c.append(g)
                kk = n_kappa + np.arange(m)
                term_i.append(np.roll(kk, -1))
                term_j.append(kk)
                term_e.append(g)
                n_kappa += m
            else:  # κ at the m − 1 inner vertices, m − 2 terms
                ang_p.append(g[:-1])
                ang_c.append(g[1:])
                kk = n_kappa + np.arange(m - 1)
                term_i.append(kk[1:])
                term_j.append(kk[:-1])
                term_e.append(g[1:-1])
                n_kappa += m - 1
            term_path.append(np.full(len(term_e[-1]), k))
            edge_a.append(a)
            edge_b.append(b)
            n_edges += m
            segments[k] += count
            valid[k] = True
        if not edge_a:
            return out, valid

        def cat(xs: list[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.concatenate(xs).astype(np.int64)).to(dev)

        d = verts[cat(edge_b)] - verts[cat(edge_a)]
        e = torch.sqrt((d * d).sum(dim=1) + 1e-30)
        ip, ic = cat(ang_p), cat(ang_c)
        dp, dc = d[ip], d[ic]
        theta = torch.atan2(dp[:, 0] * dc[:, 1] - dp[:, 1] * dc[:, 0], (dp * dc).sum(dim=1))
        kappa = 2.0 * theta / (e[ip] + e[ic])
        terms = (kappa[cat(term_i)] - kappa[cat(term_j)]).abs() * e[cat(term_e)]
        out = out.index_add(0, cat(term_path), terms)
        seg = torch.from_numpy(np.maximum(segments, 1.0)).to(device=dev, dtype=out.dtype)
        return out / seg, valid

    def __call__(self, points: Sequence[torch.Tensor]) -> torch.Tensor:
        """Mean over the paths that have terms (0 when none has)."""
        values, valid = self.per_path(points)
        if not valid.any():
            return values.new_zeros(())
        return values[torch.from_numpy(valid).to(values.device)].mean()


def path_variation(path: Path, points: torch.Tensor | None = None, size: float = 1.0) -> torch.Tensor | None:
    """The path's curvature variation per segment (differentiable in ``points``), or None.

    ``size`` is the canvas' longer viewBox side: an open subpath ending within 1e-6 of it from its
    start counts as closed, as in the metric."""
    values, valid = CurvatureVariation([path], size).per_path([path.points if points is None else points])
    return values[0] if valid[0] else None


def curvature_variation(scene_or_points: Scene | Sequence[torch.Tensor], reference: Scene) -> torch.Tensor:
    """Mean over paths of ``path_variation`` (the quantity Smooth = 1 / (1 + ·) is built on).

    ``reference`` supplies the topology; points may come from another Scene of it or a list.
    Build one :class:`CurvatureVariation` instead when calling this in a loop.
    """
    if isinstance(scene_or_points, Scene):
        points = [p.points for p in scene_or_points.paths]
    else:
        points = list(scene_or_points)
    return CurvatureVariation(reference)(points)
