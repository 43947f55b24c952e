"""Follow phase: parts that belong with the parts holding them.

After acceptance, three passes in order: a moved part that left the part it sat in (a pupil
outside its eye) goes back or goes; a part left out moves with the reused part that holds it, or
with a group of reused parts that moved alike (a face's nose and mouth scaled onto a smaller
head), or, with ``follow_any``, with any reused part that moved; a path the ID pass shows
nowhere (an undercoat, a faint overlay) moves with the reused path covering it, or stays where
the exemplar's render over its whole shape still agrees.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..geometry import path_mask
from .accept import spills
from .evidence import colour_spill
from .frame import Draft, Frame
from .register import warp_mask
from .report import Match
from .reuse import Placed, moved_path, owned_components


def share_inside(mask: np.ndarray, there: np.ndarray) -> float:
    """Share of ``mask`` inside ``there`` (0 for an empty mask)."""
    return float((mask & there).sum()) / max(float(mask.sum()), 1.0)


def same_motion(m1: np.ndarray, m2: np.ndarray, width: int, height: int, tol: float) -> bool:
    """Whether two pixel-space transforms move the frame's corners to within ``tol`` of its size."""
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1]], np.float64).T
    return float(np.abs((m1 - m2) @ corners)[:2].max()) <= tol * max(width, height)


def recall_strays(frame: Frame, draft: Draft) -> None:
    """A moved part must keep ``container_share`` inside its container where that stands (reused,
    or still shown in place); one that does not is put back when the image shows it in place, else
    dropped. In exemplar order, so a part sees its container's final placement."""
    if frame.opt.follow.container_share <= 0:
        return
    share, keep_agree = frame.opt.follow.container_share, frame.opt.accept.keep_agree
    items: list[Placed | None] = list(draft.items)
    by_index = {it.source: k for k, it in enumerate(draft.items)}
    for k in range(len(items)):
        it = items[k]
        p = it.source
        if not it.moved:
            continue
        q_idx = frame.parent(p)
        if q_idx is None:
            continue
        if q_idx in by_index and items[by_index[q_idx]] is not None:
            there = items[by_index[q_idx]].mask
        elif draft.agree_in_place[q_idx] >= keep_agree:
            there = frame.full(q_idx)  # not reused, but the image still shows it where it was
        else:
            continue
        inside = share_inside(it.mask, there)
        if inside >= share:
            continue
        if draft.agree_in_place[p] >= keep_agree:
            match = dataclasses.replace(it.match, transform=np.eye(3).tolist(),
                                        method="kept:astray-" + it.match.method,
                                        agree=draft.agree_in_place[p])
            items[k] = Placed(path=moved_path(frame.exemplar.paths[p], p, np.eye(3)), mask=frame.full(p),
                              owners=it.owners, source=p, px=np.eye(3), match=match)
        else:
            items[k] = None
            draft.regions[p] = []
            draft.why[p] = f"strayed from path {q_idx}: {inside:.2f} inside"
    draft.items = [it for it in items if it is not None]


def _motion_groups(frame: Frame, draft: Draft) -> list[tuple[np.ndarray, set[int]]]:
    """(motion, what holds the parts that share it) for every motion two moved parts share."""
    moved = [it for it in draft.items if it.moved]
    groups = []
    for it in moved:
        alike = [o for o in moved if same_motion(it.px, o.px, frame.width, frame.height,
                                                 frame.opt.follow.group_tolerance)]
        if len(alike) >= 2:
            groups.append((it.px, {frame.parent(o.source) for o in alike} - {None}))
    return groups


def follow_containers(frame: Frame, draft: Draft) -> None:
    """A matchable part left out moves with its nearest reused container, or with a motion group
    its container (or itself) holds, when its pixels agree there (``follow_agree``), it spills no
    colour and it stays inside that container."""
    opt = frame.opt.follow
    if not opt.follow_container:
        return
    by_index = draft.reused()
    groups = _motion_groups(frame, draft)
    for p in range(frame.n_paths):
        if p in by_index or not frame.valid[p]:
            continue
        q_idx = frame.parent(p)
        while q_idx is not None and q_idx not in by_index:
            q_idx = frame.parent(q_idx)
        held = by_index[q_idx] if q_idx is not None else None
        cands = ([] if held is None else [(held.px, f"with-container:{q_idx}")]) + [
            (m, "with-group") for m, holders in groups if frame.parent(p) in holders or p in holders]
        if opt.follow_any:  # any reused part's motion: parts that moved together, held or not
            cands += [(it.px, f"with-part:{it.source}") for it in by_index.values() if it.moved]
        cands = [(m, how) for m, how in cands if not np.allclose(m, np.eye(3))]  # in place was tried
        visible = frame.visible(p)
        if not cands or visible.sum() < opt.follow_min_visible:
            continue
        agrees = [frame.agree_at(visible, m_px=m) for m, _ in cands]
        k = int(np.argmax(agrees))
        (m_px, how), agree_mv = cands[k], agrees[k]
        if agree_mv < opt.follow_agree:
            continue
        pm = path_mask(frame.exemplar.paths[p], frame.width, frame.height, m_px @ frame.a)
        spill = colour_spill(visible, frame.seg_lab, frame.img_lab, m_px, frame.opt.accept.agree_delta_e, pm)
        if spills(frame.opt.accept, spill, agree_mv):
            continue
        if held is not None and share_inside(pm, held.mask) < opt.container_share:
            continue
        owners = owned_components(warp_mask(visible, m_px), frame.seg_lab[visible].mean(0), frame.comps,
                                  frame.opt.keep.in_place_delta_e)
        m_user = frame.user(m_px)
        q = moved_path(frame.exemplar.paths[p], p, m_user)
        match = Match(path_index=p, path_id=q.id, components=owners, score=0.0, transform=m_user.tolist(),
                      method=how, fit=0.0, agree=agree_mv, spill=spill)
        it = Placed(path=q, mask=pm, owners=owners, source=p, px=m_px, match=match)
        draft.items.append(it)
        by_index[p] = it
        draft.regions[p] = owners
        draft.why.pop(p, None)


def keep_hidden(frame: Frame, draft: Draft) -> None:
    """Hidden undercoats and faint overlays: a path the ID pass shows nowhere moves with the reused
    path covering most of it, or stays in place when the exemplar's render over its whole shape
    (where it shows through, translucent shadows included) still agrees with the image."""
    if not frame.opt.follow.keep_hidden:
        return
    min_visible, keep_agree, segs = frame.opt.min_visible, frame.opt.accept.keep_agree, frame.segs
    by_index = draft.reused()
    for p in range(frame.n_paths):
        if p in by_index or frame.vis[p] >= min_visible or p not in segs.filled:
            continue
        shape = frame.full(p)
        over = segs.ids[shape]
        over = over[over > p]
        q_idx = int(np.bincount(over).argmax()) if over.size else -1
        if q_idx in by_index:
            m_px, method = by_index[q_idx].px, f"hidden-under:{q_idx}"
        elif shape.sum() >= min_visible and frame.agree_at(shape, m_px=np.eye(3)) >= keep_agree:
            m_px, method = np.eye(3), "kept-hidden"
        else:
            continue
        m_user = frame.user(m_px)
        q = moved_path(frame.exemplar.paths[p], p, m_user)
        match = Match(path_index=p, path_id=q.id, components=[], score=0.0, transform=m_user.tolist(),
                      method=method, fit=0.0)
        draft.items.append(Placed(path=q, mask=path_mask(frame.exemplar.paths[p], frame.width, frame.height,
                                                         m_px @ frame.a),
                                  owners=[], source=p, px=m_px, match=match))
