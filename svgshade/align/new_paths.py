"""Trace phase: new paths for the image components no reused path stands for.

A component is claimed by the paths placed on it; one its claimants barely cover (inner ears kept
on a head whose own path was dropped) would vanish from the output, so it is traced as well,
beneath them (the layer order puts it there).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..foreground import border_pixels
from .components import Components
from .frame import Draft, Frame
from .reuse import Placed
from .trace import chains_to_path, trace_mask


def fill_foreground_holes(comps: Components, i: int) -> np.ndarray:
    """Component mask with holes filled where the hole is other foreground (it will sit on top)."""
    m = comps.labels == i
    ys, xs = np.nonzero(m)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    sub = m[y0:y1, x0:x1]
    holes = (~sub).astype(np.uint8)
    cnt, cc = cv2.connectedComponents(np.pad(holes, 1, constant_values=1), connectivity=4)
    cc = cc[1:-1, 1:-1]
    outside = set(np.unique(border_pixels(cc)).tolist())
    fgsub = comps.fg[y0:y1, x0:x1]
    out = sub.copy()
    for k in range(1, cnt):
        if k in outside:
            continue
        h = cc == k
        if h.any() and fgsub[h].mean() > 0.5:
            out |= h
    full = np.zeros_like(m)
    full[y0:y1, x0:x1] = out
    return full


def owner_shapes(draft: Draft) -> dict[int, np.ndarray]:
    """Each component some placed path stands for -> the union of those paths' placed shapes."""
    union: dict[int, np.ndarray] = {}
    for it in draft.items:
        for c in it.owners:
            union[c] = union[c] | it.mask if c in union else it.mask
    return union


def claimed_components(frame: Frame, draft: Draft, union: dict[int, np.ndarray] | None = None) -> set[int]:
    """Components some placed path stands for and, with ``claim_cover``, covers enough of
    (``union``: :func:`owner_shapes`, when the caller has it)."""
    comps, cover = frame.comps, frame.opt.trace.claim_cover
    claimed = {c for cs in draft.regions.values() for c in cs}
    if cover > 0:
        union = owner_shapes(draft) if union is None else union
        claimed = {c for c in claimed if c in union
                   and (union[c] & (comps.labels == c)).sum() >= cover * comps.area[c]}
    return claimed


def trace_unclaimed(frame: Frame, draft: Draft) -> None:
    """Trace every unclaimed component into a new path named ``traced<k>`` (a name no exemplar
    path has or would be given)."""
    comps = frame.comps
    used_ids = {p.id for p in frame.exemplar.paths if p.id} | {f"p{i}" for i in range(frame.n_paths)}
    k = 0
    claimed = claimed_components(frame, draft)
    for c in range(comps.n):
        if c in claimed:
            continue
        mk = fill_foreground_holes(comps, c)
        chains = trace_mask(mk, tol=frame.opt.trace.trace_tolerance)
        if not chains:
            continue
        while f"traced{k}" in used_ids:
            k += 1
        pid = f"traced{k}"
        used_ids.add(pid)
        path = chains_to_path(chains, frame.a_inv, np.array([*comps.rgb[c], 1.0]), pid)
        draft.items.append(Placed(path=path, mask=mk, owners=[c], source=None))
        draft.traced.append(c)
