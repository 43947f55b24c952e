"""Keep-in-place phase: paths still where they stood, in their colour or recoloured, are reused as
they are before any descriptor match (their components are taken off the match).
"""

from __future__ import annotations

import numpy as np

from ..geometry import mask_iou
from .components import Components
from .frame import Draft, Frame


def in_place(visible: np.ndarray, seg_lab: np.ndarray, comps: Components, cover: float,
             delta_e: float) -> int:
    """The component covering most of a path's visible segment where it stands, if it covers at
    least ``cover`` of it and has the path's colour (Delta E below ``delta_e``); else -1."""
    lab = comps.labels[visible]
    lab = lab[lab >= 0]
    n = int(visible.sum())
    if lab.size == 0 or n == 0:
        return -1
    cnt = np.bincount(lab)
    c = int(cnt.argmax())
    if cnt[c] < cover * n:
        return -1
    colour = seg_lab[visible].mean(0)
    return c if float(np.linalg.norm(colour - comps.lab[c])) < delta_e else -1


def recolored_in_place(ids: np.ndarray, candidates: np.ndarray, comps: Components, cover: float,
                       min_iou: float, delta_e: float = 18.0,
                       seg_lab: np.ndarray | None = None) -> list[tuple[int, list[int]]]:
    """(path, components) pairs for paths that tile image components where they stand.

    A recoloured part keeps its shape and place but fails the colour test; when one or several
    exemplar segments (a recoloured body, head and tail that now merge into one black region) each
    lie almost wholly inside one component and together cover it, the shapes are the evidence.
    So it is when one segment is split into several components that each lie almost wholly
    inside it and together fill it, all of one colour (within ``delta_e`` of their mean: two
    recoloured legs of one path, apart in the image; not a body repainted in two colours) and,
    where ``seg_lab`` (the exemplar's Lab render) is given, not the path's own colour: a part of
    unchanged colour keeps it and goes through the descriptor match as before.
    """
    groups: dict[int, list[int]] = {}
    out: list[tuple[int, list[int]]] = []
    for p in np.nonzero(candidates)[0]:
        seg = ids == p
        lab = comps.labels[seg]
        lab = lab[lab >= 0]
        if lab.size == 0:
            continue
        cnt = np.bincount(lab, minlength=comps.n)
        c = int(cnt.argmax())
        if cnt[c] >= cover * seg.sum():
            groups.setdefault(c, []).append(int(p))
            continue
        pieces = np.nonzero(cnt >= cover * np.maximum(comps.area, 1))[0]
        one_colour = len(pieces) >= 2 and float(np.linalg.norm(
            comps.lab[pieces] - comps.lab[pieces].mean(0), axis=1).max()) < delta_e
        if one_colour and seg_lab is not None:
            one_colour = float(np.linalg.norm(seg_lab[seg].mean(0) - comps.lab[pieces].mean(0))) >= delta_e
        if one_colour and mask_iou(seg, np.isin(comps.labels, pieces)) >= min_iou:
            out.append((int(p), [int(q) for q in pieces]))
    for c, ps in sorted(groups.items()):
        if mask_iou(np.isin(ids, ps), comps.labels == c) >= min_iou:
            out += [(p, [c]) for p in ps]
    return sorted(out)


def keep_in_place(frame: Frame, draft: Draft) -> None:
    """Claim for each matchable path the component it still stands on, in its colour; then, of
    the rest, those that tile components where they stand although recoloured."""
    opt, comps, valid = frame.opt.keep, frame.comps, frame.valid
    if not (opt.in_place and comps.n):
        return
    for p in np.nonzero(valid)[0]:
        c = in_place(frame.visible(p), frame.seg_lab, comps, opt.in_place_cover, opt.in_place_delta_e)
        if c >= 0:
            draft.regions[int(p)] = [c]
            draft.shared.add(int(p))
            draft.placed.add(int(p))
    if opt.recolor_iou > 0:
        rest = valid & ~np.isin(np.arange(frame.n_paths), list(draft.placed))
        for p, cs in recolored_in_place(frame.segs.ids, rest, comps, opt.recolor_cover, opt.recolor_iou,
                                        opt.in_place_delta_e, frame.seg_lab):
            draft.regions[p] = cs
            draft.shared.add(p)
            draft.placed.add(p)
            draft.recolored.add(p)
