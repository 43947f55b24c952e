"""Differentiable curvature variation: the Smooth metric's ``v_path`` as a loss term.

Same sampling and terms as :func:`svgshade.metrics.path_curvature_variation` (16 samples per
cubic, uniform in t; ``|κ_{i+1} − κ_i| · e_i``; divided by the path's segment count), in torch so
that the optimizer can penalize the roughness it adds when it bends reused shapes or refits
traced ones. The terms are scale invariant, so no canvas normalization is needed. Coincident
samples (zero-length handles) are dropped with a mask computed without gradient, as the metric
merges them; their angle would be undefined.

:class:`CurvatureVariation` does the whole scene in a few tensor operations (the topology is
indexed once; the masks, which depend on the current points, are tested each call in one numpy
pass, and the index tensors built from them are rebuilt only when they change, which an
optimization almost never makes them do: 2.6 -> 1.1 ms per forward on a 22-path emoji):
per path and per subpath, a loop of small torch operations was the larger part of the loss and a
third of the backward time on a 22-path emoji (tools/bench_customize.py: loss 11.9 -> 6.3 ms,
backward 19.8 -> 13.3 ms per iteration).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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
        self._ends = torch.tensor([e for *_, e in self._subpaths if e >= 0], dtype=torch.long)
        # every subpath's candidate edges (sample i to i + 1); only the last one's end depends on
        # whether an open subpath counts as closed now: its start, or its end point's slot
        a_, b_closed, b_open, sub, last = [], [], [], [], []
        end_slot = self._n_samples
        for j, (_k, _count, samples, _start, end) in enumerate(self._subpaths):
            a_.append(samples)
            b_closed.append(np.roll(samples, -1))
            bo = np.roll(samples, -1)
            if end >= 0:
                bo[-1] = end_slot
                end_slot += 1
            b_open.append(bo)
            sub.append(np.full(len(samples), j))
            la = np.zeros(len(samples), bool)
            la[-1] = True
            last.append(la)

        def cat(xs: list[np.ndarray], dt: type) -> np.ndarray:
            return np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt)

        self._edge_a, self._edge_b_closed = cat(a_, np.int64), cat(b_closed, np.int64)
        self._edge_b_open, self._edge_sub = cat(b_open, np.int64), cat(sub, np.int64)
        self._edge_last = cat(last, bool)
        self._edge_off = np.concatenate([[0], np.cumsum([len(x) for x in a_], dtype=np.int64)])
        self._cache: tuple[tuple[bytes, bytes, str], tuple[Any, ...] | None] | None = None

    def per_path(self, points: Sequence[torch.Tensor]) -> tuple[torch.Tensor, np.ndarray]:
        """(value per path [P], which paths have any term [P] bool)."""
        pts = list(points)
        if len(pts) != self.n_paths:
            raise ValueError(f"{len(pts)} point tensors for {self.n_paths} paths")
        allp = torch.cat(pts) if pts else torch.zeros((0, 2))
        out = allp.new_zeros((self.n_paths,))
        if not self._subpaths:
            return out, np.zeros(self.n_paths, bool)
        dev = allp.device
        basis = _bernstein(allp.dtype).to(dev)
        verts = torch.einsum("nk,skd->snd", basis, allp[self._cubics.to(dev)]).reshape(-1, 2)
        if self._ends.numel():
            verts = torch.cat([verts, allp[self._ends.to(dev)]])
        vd = verts.detach().cpu().double().numpy()
        pd = allp.detach().cpu().double().numpy()
        ix = self._indices(vd, pd, dev)
        if ix is None:
            return out, np.zeros(self.n_paths, bool)
        edge_a, edge_b, ip, ic, term_i, term_j, term_e, term_path, seg, valid = ix
        d = verts[edge_b] - verts[edge_a]
        e = torch.sqrt((d * d).sum(dim=1) + 1e-30)
        dp, dc = d[ip], d[ic]
        theta = torch.atan2(dp[:, 0] * dc[:, 1] - dp[:, 1] * dc[:, 0], (dp * dc).sum(dim=1))
        kappa = 2.0 * theta / (e[ip] + e[ic])
        terms = (kappa[term_i] - kappa[term_j]).abs() * e[term_e]
        out = out.index_add(0, term_path, terms)
        return out / seg.to(device=dev, dtype=out.dtype), valid.copy()

    def _indices(self, vd: np.ndarray, pd: np.ndarray, dev: torch.device) -> tuple[Any, ...] | None:
        """The index tensors of the kept edges, angles and terms (None: no path has terms).

        Why cached: they change only when an open subpath closes or opens, or an edge shrinks
        under 1e-9, which an optimization almost never does; so the per-subpath loop that builds
        them runs once and later calls only test those two conditions, vectorized (the same
        values as the loop computes, so the same indices: bit-identical results)."""
        closed = self._closed_now(pd)
        b = np.where(closed[self._edge_sub] | ~self._edge_last, self._edge_b_closed, self._edge_b_open)
        keep = np.linalg.norm(vd[b] - vd[self._edge_a], axis=1) > _EDGE_EPS
        key = (closed.tobytes(), keep.tobytes(), str(dev))
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, self._build(closed, b, keep, dev))
        return self._cache[1]

    def _closed_now(self, pd: np.ndarray) -> np.ndarray:
        """Per subpath: closed, or open with its end within 1e-6 of the canvas from its start."""
        closed = np.array([end < 0 for *_, end in self._subpaths], bool)
        for j in np.flatnonzero(~closed):
            _, _, _, start, end = self._subpaths[j]
            closed[j] = bool(np.linalg.norm(pd[end] - pd[start]) / self.size <= 1e-6)
        return closed

    def _build(self, closed_now: np.ndarray, edge_b_now: np.ndarray, keep_all: np.ndarray,
               dev: torch.device) -> tuple[Any, ...] | None:
        """The index tensors for these closed flags, edge ends (``_edge_b_closed`` or
        ``_edge_b_open`` per subpath, as ``_indices`` chose) and kept edges."""
        edge_a, edge_b, ang_p, ang_c, term_i, term_j, term_e, term_path = ([] for _ in range(8))
        segments = np.zeros(self.n_paths)
        valid = np.zeros(self.n_paths, bool)
        n_edges = n_kappa = 0
        for j, (k, count, *_rest) in enumerate(self._subpaths):
            closed = bool(closed_now[j])
            sl = slice(self._edge_off[j], self._edge_off[j + 1])
            keep = keep_all[sl]
            a, b = self._edge_a[sl][keep], edge_b_now[sl][keep]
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
            return None

        def cat(xs: list[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.concatenate(xs).astype(np.int64)).to(dev)

        seg = torch.from_numpy(np.maximum(segments, 1.0))
        return (cat(edge_a), cat(edge_b), cat(ang_p), cat(ang_c), cat(term_i),
                cat(term_j), cat(term_e), cat(term_path), seg, valid)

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
