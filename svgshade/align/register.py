"""Register phase: the best pixel-space move of each matched path onto its image region.

Candidates are coarse (identity, the best integer shift, a centroid shift, a bounding-box
similarity, CPD of the convex hulls); the one whose moved visible segment fits the region best
wins and, when it already fits, a pattern search polishes it (:func:`refine_fit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import outline_points, path_mask
from ..scene import Path
from .cpd import bbox_similarity, cpd, is_degenerate
from .frame import Draft, Frame


def hull_points(points: np.ndarray, n: int = 64) -> np.ndarray:
    """n points spread evenly along the convex hull of a point set."""
    if len(points) < 3:
        return np.asarray(points, np.float64)
    hull = cv2.convexHull(np.asarray(points, np.float32)).reshape(-1, 2).astype(np.float64)
    if len(hull) < 3:
        return hull
    closed = np.vstack([hull, hull[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    u = np.linspace(0, s[-1], n, endpoint=False)
    return np.stack([np.interp(u, s, closed[:, 0]), np.interp(u, s, closed[:, 1])], 1)


def mask_points(mask: np.ndarray) -> np.ndarray:
    """Pixel-corner points of a mask's outer boundary (so that its hull is the true pixel hull)."""
    cnts, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cnts:
        return np.zeros((0, 2))
    c = np.vstack(cnts).reshape(-1, 2).astype(np.float64)
    off = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float64)
    return (c[:, None, :] + off[None]).reshape(-1, 2)


def _translate(d: np.ndarray) -> np.ndarray:
    m = np.eye(3)
    m[:2, 2] = d
    return m


def warp_mask(mask: np.ndarray, m: np.ndarray) -> np.ndarray:
    """A mask moved by a 3x3 pixel-space affine (nearest neighbour)."""
    h, w = mask.shape
    out = cv2.warpAffine(mask.astype(np.uint8), m[:2].astype(np.float64), (w, h), flags=cv2.INTER_NEAREST)
    return out.astype(bool)


def fit_score(moved: np.ndarray, region: np.ndarray, bg: np.ndarray) -> float:
    """IoU of the moved visible segment with the region, where landing on background costs double."""
    inter = float((moved & region).sum())
    return (inter - float((moved & bg).sum())) / max(float((moved | region).sum()), 1.0)


def best_shift(visible: np.ndarray, region: np.ndarray, bg: np.ndarray, reach: int = 32) -> np.ndarray:
    """Integer translation of the visible segment that best covers the region (template matching)."""
    ys, xs = np.nonzero(visible)
    if len(ys) == 0:
        return np.eye(3)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    tmpl = visible[y0:y1, x0:x1].astype(np.float32)
    gain = region.astype(np.float32) - 2.0 * bg.astype(np.float32)  # other foreground: neutral
    pad = np.pad(gain, reach, constant_values=-2.0)
    win = pad[y0:y1 + 2 * reach, x0:x1 + 2 * reach]
    res = cv2.matchTemplate(win, tmpl, cv2.TM_CCORR)
    ry, rx = np.unravel_index(int(np.argmax(res)), res.shape)
    return _translate(np.array([rx - reach, ry - reach], np.float64))


def refine_fit(visible: np.ndarray, region: np.ndarray, bg: np.ndarray, m0: np.ndarray, f0: float,
               steps: tuple[float, float, float] = (4.0, 0.15, 0.15),
               rounds: int = 4) -> tuple[np.ndarray, float]:
    """Pattern search over a similarity composed after ``m0`` (shift, rotation, log scale about the
    moved segment's centroid) for the best fit; each round halves the steps."""
    ys, xs = np.nonzero(visible)
    if len(ys) == 0:
        return m0, f0
    c = (m0 @ np.array([xs.mean(), ys.mean(), 1.0]))[:2]

    def compose(q: np.ndarray) -> np.ndarray:
        dx, dy, th, ls = q
        k = float(np.exp(ls))
        r = np.array([[k * np.cos(th), -k * np.sin(th)], [k * np.sin(th), k * np.cos(th)]])
        m = np.eye(3)
        m[:2, :2] = r
        m[:2, 2] = c + np.array([dx, dy]) - r @ c
        return m @ m0

    q, best = np.zeros(4), f0
    step = np.array([steps[0], steps[0], steps[1], steps[2]])
    for _ in range(rounds):
        improved, sweeps = True, 0
        while improved and sweeps < 25:  # bounded: each sweep is 8 warps
            improved, sweeps = False, sweeps + 1
            for i in range(4):
                for sgn in (1.0, -1.0):
                    t = q.copy()
                    t[i] += sgn * step[i]
                    f = fit_score(warp_mask(visible, compose(t)), region, bg)
                    if f > best + 1e-9:
                        q, best, improved = t, f, True
        step = step / 2
    return compose(q), best


def register(path: Path, visible: np.ndarray, region: np.ndarray, bg: np.ndarray, a: np.ndarray,
             width: int, height: int, mode: str,
             shared: bool = False, refine: int = 2,
             refine_min: float = 0.6, rescue: float = 0.85) -> tuple[np.ndarray, str, float, np.ndarray]:
    """Best pixel-space transform of ``path`` onto ``region``: (3x3, method, fit, moved mask).

    Candidates: identity, the best integer shift, a centroid shift, a bounding-box similarity and
    CPD of the path's convex hull onto the region's; the one whose moved visible segment fits the
    region best wins. A region shared with other paths (one component standing for several
    exemplar paths) only allows identity and shifts: its hull says nothing about this path. A
    winning move that fits at least ``refine_min`` is then polished (:func:`refine_fit`) from the
    ``refine`` best moving candidates; one that fits less only when polished it fits ``rescue``.
    """
    src = outline_points(path, a, 256)
    dst_all = mask_points(region)
    if len(src) < 2 or len(dst_all) < 2:
        return np.eye(3), "identity", 0.0, path_mask(path, width, height, a)
    y = hull_points(src)
    x = hull_points(dst_all)
    t0 = _translate(x.mean(0) - y.mean(0))
    cands: list[tuple[str, np.ndarray]] = [("identity", np.eye(3)),
                                           ("shift", best_shift(visible, region, bg))]
    if not shared:
        cands += [("translation", t0), ("bbox", bbox_similarity(y, x))]
        if not (is_degenerate(x) or is_degenerate(y)):
            y0 = y + t0[:2, 2]
            res = cpd(x, y0, mode=mode)
            if np.isfinite(res.matrix).all() and abs(np.linalg.det(res.matrix[:2, :2])) > 1e-6:
                cands.append((f"cpd-{mode}", res.matrix @ t0))
    margin = 0.05 if shared else 0.02  # moving must pay: ties and near-ties stay where they are
    best = ("identity", np.eye(3), -np.inf)
    scored = []
    for name, m in cands:
        f = fit_score(warp_mask(visible, m), region, bg)
        scored.append((f, name, m))
        if f > best[2] + (margin if best[0] == "identity" and np.isfinite(best[2]) else 1e-9):
            best = (name, m, f)
    # a move that already fits is polished: the candidates above are coarse (integer shift, bbox
    # scale, CPD of hulls), so a part scaled or turned a little lands a few px off its region and
    # fails the IoU test of the evaluation although it is the right part; a match that does not
    # fit yet is not helped over the threshold (it would as often be a wrong component: see
    # docs/alignment.md, sixth round) unless its polished move fits almost exactly (``rescue``)
    if refine and not shared and best[0] != "identity":
        fits = best[2] >= refine_min
        for f0, name, m in sorted([r for r in scored if r[1] != "identity"], key=lambda r: -r[0])[:refine]:
            m2, f2 = refine_fit(visible, region, bg, m, f0)
            if f2 > best[2] + 1e-9 and (fits or f2 >= rescue):
                best = (f"{name}+refined", m2, f2)
    return best[1], best[0], float(best[2]), path_mask(path, width, height, best[1] @ a)


@dataclass
class Move:
    """A matched path's registration: its pixel-space move (None: dropped), how, and how well."""

    px: np.ndarray | None
    method: str
    fit: float


def register_path(frame: Frame, draft: Draft, p: int, region: np.ndarray) -> tuple[np.ndarray, str, float]:
    """Path ``p``'s point-set move onto ``region``: (pixel move, method, fit)."""
    opt = frame.opt.register
    m_px, method, fit, _ = register(frame.exemplar.paths[p], frame.visible(p), region, frame.bg, frame.a,
                                    frame.width, frame.height, opt.registration,
                                    shared=p in draft.shared, refine=opt.refine,
                                    refine_min=opt.min_fit, rescue=opt.refine_rescue)
    return m_px, method, fit


def register_matches(frame: Frame, draft: Draft) -> dict[int, Move]:
    """The registration of every path that claims components; a descriptor match whose moved
    segment fits its region less than ``min_fit`` is dropped (paths kept in place never are)."""
    opt = frame.opt.register
    moves: dict[int, Move] = {}
    for p in range(frame.n_paths):
        cs = draft.regions[p]
        if not cs:
            continue
        region = np.isin(frame.comps.labels, cs)
        m_px, method, fit = register_path(frame, draft, p, region)
        if p in draft.placed:
            method = f"{'recolored' if p in draft.recolored else 'in-place'}:{method}"
        elif opt.render_register and not opt.render_match and region.any():
            m_px, method, fit = _by_rendering(frame, draft, p, region, m_px, method, fit)
        elif fit < opt.min_fit:
            m_px, draft.why[p] = None, f"fit {fit:.2f} < min_fit"
        moves[p] = Move(m_px, method, fit)
    return moves


def _by_rendering(frame: Frame, draft: Draft, p: int, region: np.ndarray, m_px: np.ndarray, method: str,
                  fit: float) -> tuple[np.ndarray | None, str, float]:
    """Registration by rendering (``render_register``). A point-set move that fits its region
    (``min_fit``) stays as it is, unless ``render_replace``: then it stays where the descriptor
    match is confident and its render scores within ``render_margin`` of the best rendered move
    (or ``render_agree`` outright). Otherwise the best rendered move is taken, or none
    (unmatched, with its reason) when it scores under ``render_min``."""
    from .render_register import register_by_rendering, stays  # noqa: PLC0415 - only when asked for

    opt = frame.opt.register
    if fit >= opt.min_fit and not opt.render_replace:
        return m_px, method, fit
    if fit < opt.min_fit and frame.agree_at(frame.visible(p), np.eye(3)) >= frame.opt.accept.keep_agree:
        # the image still shows it where it stands (recoloured a little, say): the keep rules
        # decide, a look-alike region elsewhere must not take it
        draft.why[p] = f"fit {fit:.2f} < min_fit"
        return None, method, fit
    prob = float(draft.prob[p, draft.regions[p]].max())
    confident = prob >= opt.render_confident and fit >= opt.min_fit
    # a fitting point-set move whose render agrees is not searched (the common case, and cheap)
    j_best, m_best, j_point = register_by_rendering(frame, p, region, m_px,
                                                    skip_at=opt.render_agree if fit >= opt.min_fit else None)
    if fit >= opt.min_fit and j_point >= opt.render_agree and j_best == j_point:
        return m_px, f"{method}|render {j_point:.2f}", fit
    if confident and j_point >= j_best - opt.render_margin:
        return m_px, f"{method}|render {j_point:.2f}", fit
    if j_best >= opt.render_min:
        if stays(frame, p, region, m_best, opt.render_margin):
            return np.eye(3), "render:identity", j_best
        return m_best, "render", j_best
    draft.why[p] = f"render score {j_best:.2f} < render_min"
    return None, "render", j_best
