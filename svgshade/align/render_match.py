"""Match by rendering (``render_match``, opt-in): which component a path moved onto, by its renders.

The descriptor match (dual softmax of weight-free features) takes the component whose colour,
position, layout, area, shape and neighbours look most like the path's. A part that moved, turned
or scaled changes most of those features, and the winner is then a look-alike (another blob of its
colour) or nothing: on the emoji pairs most missed counterparts are such missing or wrong matches,
not bad registrations (``tools/eval_alignment.py --census``). Here the descriptor only proposes.
For every path not kept in place whose match did not fit (``min_fit``), or fits but whose render
does not agree (``render_agree``), the candidates are its descriptor region and the components of
its colour (within ``render_delta_e``) the descriptor ranks highest, ``render_candidates`` in all.
Registration by rendering (:mod:`.render_register`) scores each: the coarse grid of rotations ×
scales rendered once for all of them, every shift by correlation, then a pattern search on the two
best (seeded with the moves of the parts the path holds, too); the pixels of paths kept in place
are out of the target (a moved hand need not cover the other hand it merged with). The best move
is taken when it scores ``render_min`` or more, beats the point-set move by ``render_margin``, lies
on another component than a fitting descriptor match (there the point-set move stays), and keeps
the parts the path holds inside it; components go one to one, best score first. A path the image
still shows where it stands (``keep_agree``) is left to the keep rules. What it places still goes
through the accept phase's tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import path_mask
from .follow import share_inside
from .frame import Draft, Frame
from .register import Move
from .render_register import (
    Evidence,
    SearchOptions,
    _seeds,
    centre_box,
    coarse,
    path_evidence,
    refine_seeds,
    score_moves,
    stays,
    templates,
)

COARSE_SLACK = 0.15  # measured: refining raised the coarse grid's best score by at most ~0.1


@dataclass
class Proposal:
    """A path's best rendered placement on one candidate region."""

    score: float
    components: list[int]
    move: np.ndarray
    coarse: float = 0.0  # the coarse grid's best score on that region


def candidates(frame: Frame, draft: Draft, p: int) -> list[list[int]]:
    """The regions path ``p`` may have moved onto: its descriptor region, then the components of its
    colour (within ``render_delta_e``) the descriptor ranks highest, ``render_candidates`` in all."""
    opt, comps = frame.opt.register, frame.comps
    vis = frame.visible(p)
    colour = frame.seg_lab[vis].mean(0)
    near = np.linalg.norm(comps.lab - colour, axis=1) < opt.render_delta_e
    ranked = [int(c) for c in np.argsort(-draft.sim[p]) if near[c]] if draft.sim is not None else []
    out = [sorted(draft.regions[p])] if draft.regions[p] else []
    for c in ranked:
        if len(out) >= opt.render_candidates:
            break
        if [c] not in out:
            out.append([c])
    return out


def explained(ev: Evidence, mask: np.ndarray) -> Evidence:
    """The evidence with the pixels of ``mask`` (what paths kept in place already draw) out of the
    target: the path need not cover them (a moved hand on the component it merged into with the
    other hand, kept in place); covering them still costs as any pixel off the target does."""
    return Evidence(good=ev.good, bad=ev.bad, target=ev.target * (~mask).astype(np.float32))


def propose(frame: Frame, draft: Draft, p: int, regions: list[list[int]], sopt: SearchOptions,
            here: np.ndarray, seeds: list[np.ndarray]) -> list[Proposal]:
    """Path ``p``'s best rendered move on each of the (at most two) regions whose coarse placements
    score best, best first: one render of the coarse grid for all regions; regions whose coarse
    score is more than ``COARSE_SLACK`` under ``render_min`` are not refined (refining gains less).
    ``here``: the pixels paths kept in place draw (:func:`explained`); ``seeds``: moves refined
    too (the moves of the parts it holds)."""
    opt = frame.opt.register
    path = frame.exemplar.paths[p]
    backend = frame.segs.backend
    tpl = templates(path, frame.a, backend, sopt)
    scored = []
    for cs in regions:
        region = np.isin(frame.comps.labels, cs)
        ev = explained(path_evidence(frame, p, region, opt.render_delta_e), here)
        ranked = coarse(path, frame.a, ev, centre_box(path, frame.a, region), backend, sopt, tpl)
        best = max((rk[0][0] for rk in ranked if rk), default=0.0)
        scored.append((best, cs, ev, ranked))
    scored.sort(key=lambda r: -r[0])
    out = []
    affine = opt.registration == "affine" or opt.render_affine
    for j0, cs, ev, ranked in scored[:2]:
        if j0 < opt.render_min - COARSE_SLACK:
            break
        _, m = refine_seeds(path, frame.a, ev, _seeds(ranked, sopt) + seeds, backend, sopt, affine)
        out.append(Proposal(float(score_moves(path, frame.a, ev, [m], backend)[0]), cs, m, j0))
    return sorted(out, key=lambda r: -r.score)


def _held(frame: Frame, draft: Draft, moves: dict[int, Move], p: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(placed mask, pixel move) of the parts path ``p`` holds (:meth:`Frame.parent`) that stay
    where they stand or whose descriptor match fits: where ``p`` goes, they must stay inside."""
    out = []
    for q in range(p + 1, frame.n_paths):
        if frame.parent(q) != p:
            continue
        mv = moves.get(q)
        if q in draft.placed:
            out.append((frame.full(q), np.eye(3)))
        elif mv is not None and mv.px is not None and mv.fit >= frame.opt.register.min_fit:
            moved = path_mask(frame.exemplar.paths[q], frame.width, frame.height, mv.px @ frame.a)
            out.append((moved, mv.px))
    return out


def holds(frame: Frame, p: int, m: np.ndarray, held: list[tuple[np.ndarray, np.ndarray]]) -> bool:
    """Whether path ``p`` moved by ``m`` keeps every part of ``held`` ``container_share`` inside."""
    if not held:
        return True
    pm = path_mask(frame.exemplar.paths[p], frame.width, frame.height, m @ frame.a)
    return all(share_inside(mask, pm) >= frame.opt.follow.container_share for mask, _ in held)


def match_by_rendering(frame: Frame, draft: Draft, moves: dict[int, Move]) -> dict[int, Move]:
    """The registered ``moves`` with each unplaced path's match decided by rendering (see the module
    docstring); ``draft.regions`` follows. Paths kept in place are left as they are."""
    opt = frame.opt.register
    sopt = SearchOptions()
    backend = frame.segs.backend
    here = np.isin(frame.segs.ids, list(draft.placed))
    proposals: dict[int, list[Proposal]] = {}
    for p in np.nonzero(frame.valid)[0]:
        p = int(p)
        mv = moves.get(p)
        if p in draft.placed:
            continue
        fits = mv is not None and mv.px is not None and mv.fit >= opt.min_fit
        j_point = 0.0
        if fits:  # a descriptor match whose point-set move fits stands when its render agrees
            ev = explained(path_evidence(frame, p, np.isin(frame.comps.labels, draft.regions[p]),
                                         opt.render_delta_e), here)
            j_point = float(score_moves(frame.exemplar.paths[p], frame.a, ev, [mv.px], backend)[0])
            if j_point >= opt.render_agree:
                continue
        elif frame.agree_at(frame.visible(p), np.eye(3)) >= frame.opt.accept.keep_agree:
            continue  # the image still shows it where it stands: the keep rules decide
        regions = candidates(frame, draft, p)
        if regions:
            held = _held(frame, draft, moves, p)
            seeds = [m for _, m in held if not np.allclose(m, np.eye(3))]
            floor = max(opt.render_min, j_point + opt.render_margin)  # it must beat the point-set move
            own = set(draft.regions[p]) if fits else set()  # on its own component, the point-set move stays
            props = [r for r in propose(frame, draft, p, regions, sopt, here, seeds)
                     if r.score >= floor and holds(frame, p, r.move, held) and not own & set(r.components)]
            if props:
                proposals[p] = props
    # one to one with the descriptor matches that stand (paths kept in place do not count: their
    # pixels are out of the target already)
    taken = {c for p, mv in moves.items() if mv.px is not None and p not in draft.placed
             and p not in proposals for c in draft.regions[p]}
    out = dict(moves)
    order = sorted(proposals, key=lambda p: -max((r.score for r in proposals[p]), default=0.0))
    for p in order:
        pick = next((r for r in proposals[p] if not taken & set(r.components)), None)
        if pick is None:
            continue  # the old decision stands (a fit under min_fit is still dropped there)
        region = np.isin(frame.comps.labels, pick.components)
        taken |= set(pick.components)
        draft.regions[p] = list(pick.components)
        draft.shared.discard(p)
        draft.why.pop(p, None)
        if stays(frame, p, region, pick.move, opt.render_margin):
            out[p] = Move(np.eye(3), "render:identity", pick.score)
        else:
            out[p] = Move(pick.move, "render-match", pick.score)
    return out
