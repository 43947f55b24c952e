"""Accept phase: each registered (or kept) path is placed only where the image's pixels say so.

Per path, in exemplar order: a move whose pixels agree no better than staying put is undone; one
whose moved pixels disagree (and not because something now covers them) is dropped; a path kept
in place must agree there; a path with no acceptable move stays where it stood when the image
still shows it there. A placement whose surroundings show its colour (a reshaped relative) or, in
place, whose outline is gone (what lies beneath shows) is refused, and the image's part is traced
instead.
"""

from __future__ import annotations

import numpy as np
import torch

from ..geometry import mask_iou, path_mask
from .evidence import colour_spill, edge_support, occluded_share
from .frame import Draft, Frame
from .options import AcceptOptions
from .register import Move, warp_mask
from .report import Match
from .reuse import Placed, moved_path, owned_components


def spills(opt: AcceptOptions, spill: float, agree: float) -> bool:
    """Whether a placed part's colour spill says the image's part is a reshaped relative."""
    return spill > opt.max_spill or (spill > opt.soft_spill and agree < opt.soft_spill_agree)


def accept(frame: Frame, draft: Draft, moves: dict[int, Move]) -> None:
    """Place every path whose move (or place) the image supports, in exemplar order."""
    for p in range(frame.n_paths):
        draft.agree_in_place[p] = frame.agree_at(frame.visible(p), m_px=np.eye(3)) if frame.valid[p] else 0.0
    for p in range(frame.n_paths):
        mv = moves.get(p)
        m_px, method, fit = (mv.px, mv.method, mv.fit) if mv is not None else (None, "", 0.0)
        m_px, method, fit, cs = _weigh(frame, draft, p, m_px, method, fit, draft.regions[p])
        if m_px is None:
            draft.regions[p] = []
            if frame.valid[p]:
                draft.why.setdefault(p, "no match" if not cs else "no acceptable placement")
            continue
        _place(frame, draft, p, m_px, method, fit, cs)


def _weigh(frame: Frame, draft: Draft, p: int, m_px: np.ndarray | None, method: str, fit: float,
           cs: list[int]) -> tuple[np.ndarray | None, str, float, list[int]]:
    """Move, stay or drop: (move or None, method, fit, the components it stands for)."""
    opt = frame.opt.accept
    visible = frame.visible(p)
    agree_in = draft.agree_in_place[p]
    if m_px is not None and not np.allclose(m_px, np.eye(3)):
        agree_mv = frame.agree_at(visible, m_px=m_px)
        if agree_in >= opt.keep_agree and agree_in >= agree_mv:
            m_px, method = np.eye(3), "kept:" + method  # moving fits the image no better
        elif method == "render" and frame.opt.register.render_accepts:
            pass  # its rendered score (occluders left out) already says the image shows it there
        elif agree_mv < opt.accept_agree and not (
                agree_mv >= opt.occluded_floor
                and agree_mv >= opt.accept_agree * (1.0 - occluded_share(
                    visible, frame.seg_lab, frame.img_lab, m_px, frame.comps.fg, opt.agree_delta_e,
                    opt.agree_reach))):
            # too many pixels disagree, and not because something now covers them: of the
            # pixels not landing on other foreground, accept_agree must agree
            m_px, draft.why[p] = None, f"moved agreement {agree_mv:.2f} < accept_agree"
    if m_px is not None and p in draft.placed and p not in draft.recolored and agree_in < opt.keep_agree:
        m_px = None  # its colour is there on average, but most of its pixels disagree
        draft.why[p] = f"in place, but agreement {agree_in:.2f} < keep_agree"
    if m_px is None and frame.valid[p] and agree_in >= opt.keep_agree:
        # no (acceptable) match, but the image still shows the path where it stands
        cs = owned_components(visible, frame.seg_lab[visible].mean(0), frame.comps,
                              frame.opt.keep.in_place_delta_e)
        supported = bool(cs) and float(draft.prob[p, cs].max()) >= frame.opt.match.threshold
        if supported or agree_in >= opt.keep_agree_unmatched:
            m_px, method, fit = np.eye(3), "kept", agree_in
    return m_px, method, fit, cs


def _place(frame: Frame, draft: Draft, p: int, m_px: np.ndarray, method: str, fit: float,
           cs: list[int]) -> None:
    """Place path ``p`` moved by ``m_px`` unless its spill or its missing outline refuse it."""
    opt, comps = frame.opt.accept, frame.comps
    visible = frame.visible(p)
    path = frame.exemplar.paths[p]
    pm = path_mask(path, frame.width, frame.height, m_px @ frame.a)
    spill = colour_spill(visible, frame.seg_lab, frame.img_lab, m_px, opt.agree_delta_e, pm)
    agree_final = frame.agree_at(visible, m_px=m_px)
    reshaped = spills(opt, spill, agree_final)
    fits_own = bool(cs) and mask_iou(warp_mask(visible, m_px), np.isin(comps.labels, cs)) >= opt.spill_fit
    if reshaped and not fits_own:
        draft.regions[p] = []  # the image's part has another shape there: trace it instead
        draft.why[p] = f"reshaped: spill {spill:.2f}, agreement {agree_final:.2f}"
        return
    edges = 1.0
    if opt.min_edges > 0 and p not in draft.recolored and np.allclose(m_px, np.eye(3)):
        edges, n_edges = edge_support(frame.segs.ids, p, frame.seg_lab, frame.img_lab,
                                      np.array(draft.agree_in_place) >= opt.keep_agree)
        if n_edges >= opt.min_edge_samples and edges < opt.min_edges:
            draft.regions[p] = []  # its colour is there, its outline is not: what lies beneath shows
            draft.why[p] = f"outline gone: {edges:.2f} of {n_edges} edge samples"
            return
    draft.regions[p] = cs
    m_user = frame.user(m_px)
    q = moved_path(path, p, m_user)
    if (opt.colors == "image" or p in draft.recolored) and path.fill is not None and cs:
        # a recoloured part's exemplar colour is known to be gone: it takes the region's
        rgb = np.average(comps.rgb[cs], axis=0, weights=comps.area[cs])
        q.fill = torch.tensor([*rgb, float(path.fill[3])], dtype=torch.float32)
        q.fill_paint = None
    score = 1.0 if p in draft.placed else (float(draft.prob[p, cs].max()) if cs else 0.0)
    match = Match(path_index=p, path_id=q.id, components=cs, score=score, transform=m_user.tolist(),
                  method=method, fit=float(fit), agree=agree_final, spill=spill, edges=edges)
    draft.items.append(Placed(path=q, mask=pm, owners=cs, source=p, px=m_px, match=match))
