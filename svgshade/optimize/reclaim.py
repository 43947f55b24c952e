"""Exemplar paths the alignment left out, taken back where a free optimization carries them.

The alignment drops a match whose registration does not fit (a head redrawn smaller on a body, a
face half under a new hat, a hand reshaped a little) and traces the image region instead, so the
output loses that exemplar path. Optimizing the exemplar itself towards the image (the "no
alignment" run) often carries such a path onto its region by the image gradient alone, because
there no traced path explains the region for it. Each left-out path's exemplar shape is moved by
the similarity closest to where the free run took its control points (not the free run's bent
shape: the main optimization then starts from a path that is still the exemplar's, and its
Procrustes term holds it there). Where that covers a traced path's region (IoU >= ``min_iou``)
in the traced path's colour (Delta E <= ``max_delta_e``, the free run's fill against it), it
replaces the traced path, one to one, at its place in the layer order.

Measured in docs/optimization.md ("Reclaiming left-out paths").
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from ..align import path_key
from ..geometry import mask_iou, path_mask, pixel_affine
from ..lab import fill_lab
from ..scene import Path, Scene


@dataclass
class ReclaimConfig:
    """``customize``'s reclaim step: off by default (it keeps more exemplar paths but costs some
    smoothness and shape similarity, and one more optimization: docs/optimization.md)."""

    enabled: bool = False
    min_iou: float = 0.5  # of the placed exemplar shape with the traced path it replaces
    max_delta_e: float = 20.0  # between the free run's fill and the traced path's
    iterations: int | None = None  # of the free run (None: the main run's)
    size: int | None = None  # working size of the free run (None: the main run's)


@dataclass
class Reclaim:
    exemplar_index: int
    path_id: str
    replaced: str  # id of the traced path it stands for now
    iou: float  # of its placed exemplar shape with that traced path
    delta_e: float  # between their fills


def similarity_onto(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``src`` moved by the similarity (rotation, uniform scale, shift) closest to ``dst`` in
    least squares (Umeyama): the exemplar shape where the free run took its path."""
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    u, sv, vt = np.linalg.svd(b.T @ a / len(a))
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    r = u @ d @ vt
    k = float((sv * np.diag(d)).sum() / max((a * a).sum() / len(a), 1e-12))
    return (src - ms) @ (k * r).T + md


def left_out(aligned: Scene, exemplar: Scene) -> list[int]:
    """Exemplar paths with a plain fill that the aligned Scene does not reuse."""
    reused = {(p.attrs or {}).get("data-source", "")[len("exemplar:"):] for p in aligned.paths
              if (p.attrs or {}).get("data-source", "").startswith("exemplar:")}
    return [i for i, p in enumerate(exemplar.paths)
            if path_key(p, i) not in reused and fill_lab(p) is not None]


def traced(aligned: Scene) -> list[int]:
    return [k for k, p in enumerate(aligned.paths)
            if (p.attrs or {}).get("data-source") == "traced" and fill_lab(p) is not None]


def reclaim(aligned: Scene, free: Scene, exemplar: Scene, *, width: int, height: int,
            min_iou: float = ReclaimConfig.min_iou,
            max_delta_e: float = ReclaimConfig.max_delta_e) -> tuple[Scene, list[Reclaim]]:
    """(new initial Scene, what was reclaimed).

    ``free``: the exemplar optimized towards the image (same paths, same order). Masks are
    compared at ``width`` x ``height`` (the working size).
    """
    if len(free.paths) != len(exemplar.paths):
        raise ValueError(f"free run has {len(free.paths)} paths, the exemplar {len(exemplar.paths)}")
    a_al, a_fr = pixel_affine(aligned, width, height), pixel_affine(free, width, height)
    tr = traced(aligned)
    t_masks = {k: path_mask(aligned.paths[k], width, height, a_al) for k in tr}
    t_lab = {k: fill_lab(aligned.paths[k]) for k in tr}
    cands = []
    placed: dict[int, Path] = {}
    for e in left_out(aligned, exemplar) if tr else []:
        lab = fill_lab(free.paths[e])
        if lab is None:
            continue
        q = copy.deepcopy(free.paths[e])  # the exemplar shape, rigidly where the free run took it
        src = exemplar.paths[e].points.detach().cpu().numpy().astype(np.float64)
        dst = q.points.detach().cpu().numpy().astype(np.float64)
        q.points = torch.tensor(similarity_onto(src, dst), dtype=q.points.dtype)
        m = path_mask(q, width, height, a_fr)
        if not m.any():
            continue
        placed[e] = q
        for k in tr:
            de = float(np.linalg.norm(lab - t_lab[k]))
            if de <= max_delta_e:
                iou = mask_iou(m, t_masks[k])
                if iou >= min_iou:
                    cands.append((iou, -de, e, k))
    merged = aligned.clone()
    out: list[Reclaim] = []
    done_e: set[int] = set()
    done_k: set[int] = set()
    for iou, neg_de, e, k in sorted(cands, reverse=True):  # best overlap first, one to one
        if e in done_e or k in done_k:
            continue
        done_e.add(e)
        done_k.add(k)
        src = exemplar.paths[e]
        q = placed[e]
        q.id = path_key(src, e)
        q.attrs = dict(src.attrs or {})
        q.attrs["data-source"] = f"exemplar:{q.id}"
        q.attrs["data-reclaimed"] = aligned.paths[k].id or ""
        merged.paths[k] = q
        out.append(Reclaim(exemplar_index=e, path_id=q.id, replaced=aligned.paths[k].id or "",
                           iou=float(iou), delta_e=float(-neg_de)))
    return merged, out
