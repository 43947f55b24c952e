"""Residual phase: what the paths kept in place leave unexplained of their components is matched
on its own, and what the placed paths still leave unexplained at the end is traced.

A component is one flat colour region of the image; a path kept in place claims the component
it stands on. But one component often stands for several parts: a clock's hands meet at the
centre, a moved arm touches the body of its colour, a recoloured head merges with a body that
was already that colour. The part a kept path does not cover is then claimed by nobody, and the
exemplar path that moved there can never be matched to it. So each claimed component is cut
into what its kept paths explain (their whole shapes, where they stand, within ``reach`` pixels)
and the pieces left over, wide and large enough to be parts. The paths still without a component
are matched to those pieces; a piece that one of them takes, and that its move fits, becomes a
component of its own, registered and accepted like any other; every other piece goes back into
its component, so the first match's decisions hold.

After registration, :func:`split_leftovers` cuts each claimed component again, by where its
paths now stand: a large piece they leave (long hair where a short cut was kept) is a part of
its own that no path explains. It becomes a component, and the trace phase gives it a path,
instead of leaving the kept path to be stretched over it, or repainted, in the optimization.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from .components import relabelled
from .features import Features
from .frame import Draft, Frame
from .matching import match
from .new_paths import claimed_components, owner_shapes
from .register import register_path


def leftover_pieces(component: np.ndarray, explained: np.ndarray, reach: int, width: int,
                    min_px: int) -> list[np.ndarray]:
    """The pieces of ``component`` outside ``explained`` grown by ``reach`` px, opened by a disc
    ``width`` px across (a sliver along a kept path's edge, from blur or a pixel's shift, is not
    a part), each of at least ``min_px`` pixels."""
    grown = explained
    if reach > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1, 2 * reach + 1))
        grown = cv2.dilate(explained.astype(np.uint8), k) > 0
    rest = (component & ~grown).astype(np.uint8)
    if width > 1:
        rest = cv2.morphologyEx(rest, cv2.MORPH_OPEN,
                                cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (width, width)))
    if int(rest.sum()) < min_px:
        return []
    n, cc = cv2.connectedComponents(rest, connectivity=8)
    pieces = [cc == k for k in range(1, n)]
    return [m for m in pieces if int(m.sum()) >= min_px]


def match_residuals(frame: Frame, draft: Draft, feats: Features, pdesc: np.ndarray) -> tuple[Frame, Draft]:
    """The frame with the unexplained pieces that a path left without a match takes (by the same
    descriptors and dual softmax as the first match, against those pieces only) as components of
    their own; the draft widened to them. Pieces nobody takes stay in their component, so what
    the first match decided holds."""
    opt = frame.opt.keep
    comps = frame.comps
    waiting = frame.valid.copy()
    for p in range(frame.n_paths):
        if p in draft.placed or draft.regions[p]:
            waiting[p] = False
    if not (opt.residual_split and draft.placed and waiting.any()):
        return frame, draft
    owners: dict[int, list[int]] = {}
    for p in sorted(draft.placed):
        for c in draft.regions[p]:
            owners.setdefault(c, []).append(p)
    min_px = max(opt.residual_min_px, int(round(opt.residual_min_share * frame.width * frame.height)))
    labels = comps.labels.copy()
    parent: list[int] = []
    for c, ps in sorted(owners.items()):
        explained = np.zeros(labels.shape, bool)
        for p in ps:
            explained |= frame.full(p)
        for piece in leftover_pieces(comps.labels == c, explained, opt.residual_reach,
                                     opt.residual_width, min_px):
            labels[piece] = comps.n + len(parent)
            parent.append(c)
    if not parent:
        return frame, draft
    n_all = comps.n + len(parent)
    cdesc = feats.describe(comps.image, labels, n_all, comps.fg)[comps.n:]
    mopt = frame.opt.match
    res = match(pdesc, cdesc, temperature=mopt.temperature, threshold=mopt.threshold, valid_paths=waiting)
    # a piece is only kept apart for a path whose move fits it: else it stays in its component
    taken = [k for k in range(len(parent)) if res.assignment[k] >= 0
             and register_path(frame, draft, int(res.assignment[k]), labels == comps.n + k)[2]
             >= frame.opt.register.min_fit]
    if not taken:
        return frame, draft
    keep = np.full(n_all, -1, np.int64)  # old label -> new: the taken pieces after the components
    keep[: comps.n] = np.arange(comps.n)
    for j, k in enumerate(taken):
        keep[comps.n + k] = comps.n + j
    for k in range(len(parent)):
        if k not in taken:
            keep[comps.n + k] = parent[k]
    new_labels = np.where(labels >= 0, keep[np.maximum(labels, 0)], -1).astype(labels.dtype)
    new = relabelled(new_labels, comps.image, frame.img_lab, warnings=comps.warnings)
    n_new = new.n
    prob = np.zeros((frame.n_paths, n_new))
    prob[:, : comps.n] = draft.prob
    sim = np.zeros((frame.n_paths, n_new))
    sim[:, : comps.n] = draft.sim
    for j, k in enumerate(taken):
        prob[:, comps.n + j] = res.probability[:, k]
        sim[:, comps.n + j] = res.similarity[:, k]
        draft.regions[int(res.assignment[k])].append(comps.n + j)
        draft.pieces[comps.n + j] = parent[k]
    draft.prob, draft.sim = prob, sim
    return dataclasses.replace(frame, comps=new), draft


def split_leftovers(frame: Frame, draft: Draft) -> Frame:
    """The frame with each large piece of a claimed component that its placed paths (where they
    now stand) leave unexplained cut out as a component of its own, unclaimed, so that the trace
    phase traces it; ``draft.pieces`` records where each came from."""
    share = frame.opt.trace.leftover_share
    comps = frame.comps
    if share <= 0 or not draft.items:
        return frame
    kopt = frame.opt.keep
    min_px = max(kopt.residual_min_px, int(round(share * frame.width * frame.height)))
    explained = owner_shapes(draft)
    labels = comps.labels.copy()
    parent: list[int] = []
    seam = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * kopt.residual_reach + 3,) * 2)
    for c in sorted(claimed_components(frame, draft, explained) & explained.keys()):
        for piece in leftover_pieces(comps.labels == c, explained[c], kopt.residual_reach,
                                     kopt.residual_width, min_px):
            # the piece takes back the seam it was cut along: no gap to the path beside it
            grown = (cv2.dilate(piece.astype(np.uint8), seam) > 0) & (labels == c)
            labels[grown] = comps.n + len(parent)
            parent.append(c)
    if not parent:
        return frame
    new = relabelled(labels, comps.image, frame.img_lab, warnings=comps.warnings)
    for k, c in enumerate(parent):
        draft.pieces[comps.n + k] = c
    if draft.prob is not None:
        draft.prob = np.pad(draft.prob, ((0, 0), (0, len(parent))))
    if draft.sim is not None:
        draft.sim = np.pad(draft.sim, ((0, 0), (0, len(parent))))
    return dataclasses.replace(frame, comps=new)
