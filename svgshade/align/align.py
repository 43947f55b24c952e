"""``align``: the exemplar's paths moved onto the customized image, plus traced new paths.

Pipeline (paper, stage 2): exemplar segments from the ID pass; flat components of the image;
descriptors for both; dual-softmax matching; per matched path, coherent point drift of the
path's convex hull onto the target region's convex hull (the best of CPD, a bounding-box
similarity and a plain centroid shift by overlap with the region is kept); unmatched components
traced; layer order from occlusion.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import cv2
import numpy as np
import torch

from ..errors import InputError
from ..scene import Path, Scene
from .components import ComponentOptions, Components, border_pixels, find_components, to_lab
from .cpd import bbox_similarity, cpd, is_degenerate
from .features import Features, get_features
from .geometry import mask_iou, outline_points, path_mask, pixel_affine
from .layers import layer_order
from .matching import DEFAULT_TEMPERATURE, DEFAULT_THRESHOLD, match
from .report import AlignReport, Match
from .segments import exemplar_segments
from .trace import chains_to_path, trace_mask


@dataclass
class AlignOptions:
    size: int = 224  # working resolution (long side), as the released code
    backend: str = "auto"  # exemplar ID pass: auto (shader, else reference), shader, reference, polygon
    temperature: float = DEFAULT_TEMPERATURE
    threshold: float = DEFAULT_THRESHOLD
    registration: str = "similarity"  # or "affine" (the paper); similarity is the released code's
    colors: str = "exemplar"  # matched paths keep the exemplar fill, or "image": the region's colour
    trace_tolerance: float = 0.5  # px at the working resolution
    min_visible: int = 4  # exemplar paths with fewer visible pixels cannot be matched
    share_components: bool = True  # a path may take its best component even if another path won it
    in_place: bool = True  # first reuse paths whose visible segment is still there in its colour
    min_fit: float = 0.6  # a descriptor match whose moved segment fits its region worse is dropped
    refine: int = 2  # a fitting move is polished by a local search from this many best candidates
    refine_rescue: float = 0.85  # ... and one that does not fit is taken when polished it fits this well
    keep_hidden: bool = True  # paths hidden in the exemplar move with the matched path covering them
    in_place_cover: float = 0.5  # a path is in place if one component covers this share of it
    in_place_delta_e: float = 18.0  # ... and has its colour within this Delta E (after calibration)
    calibrate: bool = True  # fit the image's global colour shift before the colour tests
    keep_agree: float = 0.6  # a path whose visible pixels agree this much in place stays there
    keep_agree_unmatched: float = 0.85  # ... this much when no descriptor match supports it either
    agree_delta_e: float = 30.0  # a pixel agrees when its image colour is within this Delta E
    agree_reach: int = 1  # ... anywhere within this many pixels of where it lands
    accept_agree: float = 0.8  # a moved path whose moved pixels agree less is dropped
    occluded_floor: float = 0.6  # ... unless they agree this much and pass once those landing on
    # other foreground (what a part over it may hide) are left out
    max_spill: float = 0.5  # a reused path whose surroundings show its colour more is a reshaped part
    soft_spill: float = 0.2  # ... or more than this while its own pixels agree less than
    soft_spill_agree: float = 0.95  # ... this share
    container_share: float = 0.5  # a moved part must keep this share inside its reused container
    spill_fit: float = 0.85  # ... unless its moved segment and its region coincide this well (IoU)
    recolor_iou: float = 0.8  # paths tiling one image component this well stay in place, recoloured
    recolor_cover: float = 0.85  # ... each with at least this share of its visible pixels inside it
    min_edges: float = 0.2  # a path left in place must show this share of its outline on steady parts
    min_edge_samples: int = 20  # ... when it has at least this many outline samples there
    follow_container: bool = True  # a part left out may move with the reused part that holds it
    follow_agree: float = 0.95  # ... when this share of its pixels agrees there (no match of its own)
    follow_min_visible: int = 50  # ... and it shows at least this many pixels
    group_tolerance: float = 0.04  # ... or with two reused parts held alike that moved alike (share of frame)
    claim_cover: float = 0.5  # a claimed component its reused paths cover less is traced as well
    components: ComponentOptions = field(default_factory=ComponentOptions)


def _working_size(scene: Scene, size: int) -> tuple[int, int]:
    _, _, vw, vh = scene.canvas.view_box
    if not (vw > 0 and vh > 0) or not np.isfinite([vw, vh]).all():
        raise InputError(f"exemplar has an empty or invalid viewBox {scene.canvas.view_box}")
    if vw >= vh:
        return size, max(8, int(round(size * vh / vw)))
    return max(8, int(round(size * vw / vh))), size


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


def _warp(mask: np.ndarray, m: np.ndarray) -> np.ndarray:
    """A mask moved by a 3x3 pixel-space affine (nearest neighbour)."""
    h, w = mask.shape
    out = cv2.warpAffine(mask.astype(np.uint8), m[:2].astype(np.float64), (w, h), flags=cv2.INTER_NEAREST)
    return out.astype(bool)


def _fit_score(moved: np.ndarray, region: np.ndarray, bg: np.ndarray) -> float:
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
                    f = _fit_score(_warp(visible, compose(t)), region, bg)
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
        f = _fit_score(_warp(visible, m), region, bg)
        scored.append((f, name, m))
        if f > best[2] + (margin if best[0] == "identity" and np.isfinite(best[2]) else 1e-9):
            best = (name, m, f)
    # a move that already fits is polished: the candidates above are coarse (integer shift, bbox
    # scale, CPD of hulls), so a part scaled or turned a little lands a few px off its region and
    # fails the IoU test of the evaluation although it is the right part; a match that does not
    # fit yet is not helped over the threshold (on wrong components that was half the gain) unless
    # its polished move fits almost exactly (``rescue``)
    if refine and not shared and best[0] != "identity":
        fits = best[2] >= refine_min
        for f0, name, m in sorted([r for r in scored if r[1] != "identity"], key=lambda r: -r[0])[:refine]:
            m2, f2 = refine_fit(visible, region, bg, m, f0)
            if f2 > best[2] + 1e-9 and (fits or f2 >= rescue):
                best = (f"{name}+refined", m2, f2)
    return best[1], best[0], float(best[2]), path_mask(path, width, height, best[1] @ a)


def _trace_mask_for(comps: Components, i: int) -> np.ndarray:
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


def _spills(opt: AlignOptions, spill: float, agree: float) -> bool:
    """Whether a placed part's colour spill says the image's part is a reshaped relative."""
    return spill > opt.max_spill or (spill > opt.soft_spill and agree < opt.soft_spill_agree)


def _share_inside(mask: np.ndarray, there: np.ndarray) -> float:
    """Share of ``mask`` inside ``there`` (0 for an empty mask)."""
    return float((mask & there).sum()) / max(float(mask.sum()), 1.0)


def _same_motion(m1: np.ndarray, m2: np.ndarray, width: int, height: int, tol: float) -> bool:
    """Whether two pixel-space transforms move the frame's corners to within ``tol`` of its size."""
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1]], np.float64).T
    return float(np.abs((m1 - m2) @ corners)[:2].max()) <= tol * max(width, height)


def owned_components(mask: np.ndarray, colour: np.ndarray, comps: Components, delta_e: float) -> list[int]:
    """Components of about ``colour`` (Lab) that ``mask`` covers at least half of: the regions a
    part reused without a descriptor match stands for, so they are not traced a second time."""
    lab = comps.labels[mask]
    cnt = np.bincount(lab[lab >= 0], minlength=comps.n)
    return [int(c) for c in np.nonzero(cnt >= 0.5 * np.maximum(comps.area, 1))[0]
            if np.linalg.norm(comps.lab[c] - colour) < delta_e]


def container(p: int, full: Callable[[int], np.ndarray], min_cover: float = 0.9) -> int | None:
    """The smallest earlier path whose shape holds ``min_cover`` of path ``p``'s (a pupil's eye, an
    eye's face), or None."""
    mp = full(p)
    n = float(mp.sum())
    if n == 0:
        return None
    best, best_area = None, np.inf
    for j in range(p - 1, -1, -1):
        mj = full(j)
        area = float(mj.sum())
        if area < best_area and float((mj & mp).sum()) >= min_cover * n:
            best, best_area = j, area
    return best


def colour_calibration(ex_rgb: np.ndarray, img_rgb: np.ndarray, mask: np.ndarray,
                       delta_e: float = 35.0, min_pixels: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel gain and offset taking the exemplar's colours to the image's (img ≈ g·ex + o).

    Generators (and the degraded evaluation targets) shift the whole palette a little; fitted on
    the pixels that already roughly agree where they stand (trimmed least squares), the map lets
    the colour tests stay tight without flagging every slightly shifted part. Identity when too
    few pixels agree; gains are clamped to [0.7, 1.3] and offsets to ±0.2.
    """
    ex_lab, img_lab = to_lab(ex_rgb), to_lab(img_rgb)
    sel = mask & (np.linalg.norm(ex_lab - img_lab, axis=-1) < delta_e)
    x, y = ex_rgb[sel].astype(np.float64), img_rgb[sel].astype(np.float64)
    g, o = np.ones(3), np.zeros(3)
    if len(x) < min_pixels:
        return g, o
    keep = np.ones(len(x), bool)
    for _ in range(3):
        for c in range(3):
            xc, yc = x[keep, c], y[keep, c]
            var = float(((xc - xc.mean()) ** 2).mean())
            g[c] = float(((xc - xc.mean()) * (yc - yc.mean())).mean()) / var if var > 1e-4 else 1.0
            g[c] = float(np.clip(g[c], 0.7, 1.3))
            o[c] = float(np.clip((yc - g[c] * xc).mean(), -0.2, 0.2))
        res = np.linalg.norm(y - (x * g + o), axis=1)
        keep = res <= np.quantile(res, 0.8)
    return g, o


def _landing(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
             delta_e: float, reach: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per visible pixel moved by ``m_px``: whether it agrees, whether it lands on the frame, and
    where it lands (x, y; valid where on the frame)."""
    ys, xs = np.nonzero(visible)
    h, w = visible.shape
    tx = np.rint(m_px[0, 0] * xs + m_px[0, 1] * ys + m_px[0, 2]).astype(np.int64)
    ty = np.rint(m_px[1, 0] * xs + m_px[1, 1] * ys + m_px[1, 2]).astype(np.int64)
    ok = (tx >= 0) & (tx < w) & (ty >= 0) & (ty < h)
    col = seg_lab[ys[ok], xs[ok]]
    hit = np.zeros(len(ys), bool)
    sub = np.zeros(int(ok.sum()), bool)
    r = int(reach)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            qx, qy = np.clip(tx[ok] + dx, 0, w - 1), np.clip(ty[ok] + dy, 0, h - 1)
            sub |= np.linalg.norm(col - img_lab[qy, qx], axis=-1) < delta_e
    hit[ok] = sub
    return hit, ok, tx, ty


def colour_agreement(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
                     delta_e: float, reach: int = 1) -> float:
    """Share of a path's visible pixels that, moved by ``m_px``, land on the image in their colour.

    Per pixel, so gradients and partial occlusion count for what they are; a pixel agrees when
    the image has its colour within ``reach`` px of where it lands (blur and resampling shift thin
    outlines by a pixel); pixels moved off the frame disagree. This is the evidence for "leave it
    where it is" against "move it".
    """
    if not visible.any():
        return 0.0
    hit, _, _, _ = _landing(visible, seg_lab, img_lab, m_px, delta_e, reach)
    return float(hit.mean())


def occluded_share(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
                   fg: np.ndarray, delta_e: float, reach: int = 1) -> float:
    """Share of a path's moved visible pixels that disagree but land on other foreground: what a
    part drawn over it (a hat over a face, a helmet over hair) would hide, as against pixels that
    land on background, where the image plainly says the path is not."""
    if not visible.any():
        return 0.0
    hit, ok, tx, ty = _landing(visible, seg_lab, img_lab, m_px, delta_e, reach)
    on_fg = np.zeros(len(hit), bool)
    on_fg[ok] = fg[ty[ok], tx[ok]]
    return float((~hit & on_fg).mean())


def colour_spill(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
                 delta_e: float, full: np.ndarray | None = None, ring: int = 2) -> float:
    """Share of a ``ring``-px band around the moved visible segment where the image has the path's
    colour but the (equally moved) exemplar does not: the image's part is larger or shaped
    differently there, so the path is a reshaped relative rather than the same part."""
    if not visible.any():
        return 0.0
    h, w = visible.shape
    m2 = m_px[:2].astype(np.float64)
    mv = cv2.warpAffine(visible.astype(np.uint8), m2, (w, h), flags=cv2.INTER_NEAREST).astype(bool)
    if not mv.any():
        return 0.0
    ex = cv2.warpAffine(np.ascontiguousarray(seg_lab, np.float32), m2, (w, h), flags=cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_REPLICATE)
    k = np.ones((2 * ring + 1, 2 * ring + 1), np.uint8)
    band = cv2.dilate(mv.astype(np.uint8), k).astype(bool) & ~mv
    if full is not None:  # the path's own hidden part showing is no spill: only outside its shape
        band &= ~full
    if not band.any():
        return 0.0
    colour = seg_lab[visible].mean(0)
    img_like = np.linalg.norm(img_lab[band] - colour, axis=-1) < delta_e
    ex_like = np.linalg.norm(ex[band] - colour, axis=-1) < delta_e
    return float((img_like & ~ex_like).sum()) / float(band.sum())


def edge_support(ids: np.ndarray, p: int, seg_lab: np.ndarray, img_lab: np.ndarray, steady: np.ndarray,
                 min_contrast: float = 10.0, step: int = 2, min_step: float = 0.25) -> tuple[float, int]:
    """Share of path ``p``'s outline against unchanged parts beneath it that the image still shows
    where ``p`` stands, and the number of outline samples.

    Colour agreement cannot tell a part from what lies under it when the palette gives both one
    colour (a hand of skin colour over a face of that skin): the pixels agree either way. The
    outline can: at each visible pixel of ``p`` whose neighbour ``step`` px away is an earlier path
    that still shows where it stood (``steady``), of clearly other colour in the exemplar (Delta E
    > ``min_contrast``), the image must show at least ``min_step`` of that step, in its direction
    (a quarter: a translucent lens over an eye weakens its outline, a vanished part leaves none).
    Neighbours that changed (a body turned black under its black outlines) say nothing.
    """
    h, w = ids.shape
    num = den = 0
    for dy, dx in ((0, step), (step, 0), (0, -step), (-step, 0)):
        sl_here = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
        sl_there = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
        here, there = ids[sl_here], ids[sl_there]
        sel = (here == p) & (there >= 0) & (there < p)
        sel[sel] = steady[there[sel]]
        if not sel.any():
            continue
        e = seg_lab[sl_here][sel] - seg_lab[sl_there][sel]
        n2 = (e * e).sum(-1)
        strong = n2 > min_contrast ** 2
        i = img_lab[sl_here][sel][strong] - img_lab[sl_there][sel][strong]
        r = (i * e[strong]).sum(-1) / n2[strong]
        num += int((r > min_step).sum())
        den += int(strong.sum())
    return (num / den if den else 1.0), den


def path_key(path: Path, index: int) -> str:
    """The name a reused exemplar path goes by (its id, or ``p<index>`` when it has none)."""
    return path.id or f"p{index}"


def _moved(path: Path, index: int, m_user: np.ndarray) -> Path:
    """Copy of an exemplar path moved by a user-space affine, with its id and provenance."""
    q = copy.copy(path)
    pts = path.points.detach().cpu().numpy().astype(np.float64)
    q.points = torch.tensor(pts @ m_user[:2, :2].T + m_user[:2, 2], dtype=torch.float32)
    q.attrs = dict(path.attrs)
    q.id = path_key(path, index)
    q.attrs["data-source"] = f"exemplar:{q.id}"
    q.fill = None if path.fill is None else path.fill.detach().clone()
    if path.stroke is not None:
        q.stroke = copy.copy(path.stroke)
        k = float(np.sqrt(abs(np.linalg.det(m_user[:2, :2]))))
        q.stroke.color = path.stroke.color.detach().clone()
        q.stroke.width = path.stroke.width.detach().clone() * k
    return q


def align(exemplar: Scene, image: np.ndarray, *, features: str | Features = "weightfree",
          dino_model: str | None = None, dino_stride: int | None = None,
          options: AlignOptions | None = None, **overrides: object) -> tuple[Scene, AlignReport]:
    """Initial customized Scene for ``image`` (H, W, 3 or 4) from the ``exemplar`` Scene.

    ``overrides`` set fields of :class:`AlignOptions` by name (size, backend, temperature, ...).
    """
    if not isinstance(exemplar, Scene):
        raise InputError(f"exemplar must be a Scene, got {type(exemplar).__name__}")
    opt = copy.deepcopy(options) if options is not None else AlignOptions()
    for k, v in overrides.items():
        if not hasattr(opt, k):
            raise InputError(f"unknown alignment option {k!r}")
        setattr(opt, k, v)
    if opt.registration not in ("similarity", "affine"):
        raise InputError(f"registration must be 'similarity' or 'affine', got {opt.registration!r}")
    if opt.colors not in ("exemplar", "image"):
        raise InputError(f"colors must be 'exemplar' or 'image', got {opt.colors!r}")
    if not (isinstance(opt.size, int) and 16 <= opt.size <= 4096):
        raise InputError(f"working size must be an integer in 16..4096, got {opt.size!r}")
    if opt.temperature <= 0:
        raise InputError("temperature must be positive")
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    W, H = _working_size(exemplar, opt.size)
    a = pixel_affine(exemplar, W, H)
    a_inv = np.linalg.inv(a)

    t = time.perf_counter()
    comps = find_components(image, W, H, opt.components)
    timings["components"] = time.perf_counter() - t
    t = time.perf_counter()
    segs = exemplar_segments(exemplar, W, H, opt.backend)
    timings["segments"] = time.perf_counter() - t
    warnings: list[str] = []
    n_paths = len(exemplar.paths)
    vis = np.bincount(segs.ids[segs.ids >= 0].ravel(), minlength=n_paths)[:n_paths]
    valid = np.zeros(n_paths, bool)
    valid[segs.filled] = True
    valid &= vis >= opt.min_visible
    if n_paths == 0:
        warnings.append("exemplar has no paths: every image region is traced")
    elif not segs.filled:
        warnings.append("exemplar paths draw nothing (no fill, no stroke): every region is traced")

    t = time.perf_counter()
    feats = get_features(features, **({"model_dir": dino_model, "stride": dino_stride}
                                      if features == "dino" else {}))
    if valid.any():
        pdesc = feats.describe(segs.image, segs.ids, n_paths, segs.ids >= 0)
        cdesc = feats.describe(comps.image, comps.labels, comps.n, comps.fg)
    else:
        pdesc, cdesc = np.zeros((n_paths, 1)), np.zeros((comps.n, 1))
    timings["features"] = time.perf_counter() - t
    seg_rgb = segs.image
    if opt.calibrate and valid.any():
        gain, offset = colour_calibration(segs.image, comps.image, (segs.ids >= 0) & comps.fg)
        seg_rgb = np.clip(segs.image * gain + offset, 0.0, 1.0).astype(np.float32)
    seg_lab = to_lab(seg_rgb)
    regions: dict[int, list[int]] = {p: [] for p in range(n_paths)}
    shared: set[int] = set()
    placed: set[int] = set()
    recolored: set[int] = set()
    if opt.in_place and comps.n:  # still where it was, in its colour: reuse it as it is
        for p in np.nonzero(valid)[0]:
            c = in_place(segs.ids == p, seg_lab, comps, opt.in_place_cover, opt.in_place_delta_e)
            if c >= 0:
                regions[int(p)] = [c]
                shared.add(int(p))
                placed.add(int(p))
    if opt.in_place and comps.n and opt.recolor_iou > 0:
        for p, cs in recolored_in_place(segs.ids, valid & ~np.isin(np.arange(n_paths), list(placed)),
                                        comps, opt.recolor_cover, opt.recolor_iou,
                                        opt.in_place_delta_e, seg_lab):
            regions[p] = cs
            shared.add(p)
            placed.add(p)
            recolored.add(p)
    taken = {c for p in placed for c in regions[p]}
    cidx = np.array([c for c in range(comps.n) if c not in taken], np.int64)
    rest = valid.copy()
    rest[list(placed)] = False
    t = time.perf_counter()
    mres = match(pdesc, cdesc[cidx], temperature=opt.temperature, threshold=opt.threshold, valid_paths=rest)
    timings["matching"] = time.perf_counter() - t
    prob = np.zeros((n_paths, comps.n))
    prob[:, cidx] = mres.probability
    for k, p in enumerate(mres.assignment):
        if p >= 0:
            regions[int(p)].append(int(cidx[k]))
    # many-to-one: a path left without a component takes its own best one when that pair passes the
    # threshold too (one image component standing for several same-coloured exemplar paths)
    if opt.share_components and len(cidx):
        for p in np.nonzero(rest)[0]:
            p = int(p)
            if regions[p]:
                continue
            c = int(np.argmax(prob[p]))
            if prob[p, c] >= opt.threshold:
                regions[p] = [c]
                shared.add(p)

    # registration of every matched path; a match whose moved path does not fit is dropped
    t = time.perf_counter()
    bg = ~comps.fg
    img_lab = to_lab(comps.image)
    agree_at = partial(colour_agreement, seg_lab=seg_lab, img_lab=img_lab, delta_e=opt.agree_delta_e,
                       reach=opt.agree_reach)
    items: list[dict] = []
    matches: list[Match] = []
    agree_in_place = [0.0] * n_paths
    why: dict[int, str] = {}  # why each exemplar path left out was left out
    full = functools.cache(lambda j: path_mask(exemplar.paths[j], W, H, a))
    parent = functools.cache(lambda j: container(j, full, min_cover=0.9))  # what holds path j
    for p in range(n_paths):
        cs = regions[p]
        visible = segs.ids == p
        path = exemplar.paths[p]
        agree_in = (agree_at(visible, m_px=np.eye(3))
                    if valid[p] else 0.0)
        agree_in_place[p] = agree_in
        m_px, method, fit = None, "", 0.0
        if cs:
            region = np.isin(comps.labels, cs)
            m_px, method, fit, _ = register(path, visible, region, bg, a, W, H, opt.registration,
                                            shared=p in shared, refine=opt.refine,
                                            refine_min=opt.min_fit, rescue=opt.refine_rescue)
            if p in placed:
                method = f"{'recolored' if p in recolored else 'in-place'}:{method}"
            elif fit < opt.min_fit:
                m_px, why[p] = None, f"fit {fit:.2f} < min_fit"
            if m_px is not None and not np.allclose(m_px, np.eye(3)):
                agree_mv = agree_at(visible, m_px=m_px)
                if agree_in >= opt.keep_agree and agree_in >= agree_mv:
                    m_px, method = np.eye(3), "kept:" + method  # moving fits the image no better
                elif agree_mv < opt.accept_agree and not (
                        agree_mv >= opt.occluded_floor
                        and agree_mv >= opt.accept_agree * (1.0 - occluded_share(
                            visible, seg_lab, img_lab, m_px, comps.fg, opt.agree_delta_e,
                            opt.agree_reach))):
                    # too many pixels disagree, and not because something now covers them: of the
                    # pixels not landing on other foreground, accept_agree must agree
                    m_px, why[p] = None, f"moved agreement {agree_mv:.2f} < accept_agree"
        if m_px is not None and p in placed and p not in recolored and agree_in < opt.keep_agree:
            m_px = None  # its colour is there on average, but most of its pixels disagree
            why[p] = f"in place, but agreement {agree_in:.2f} < keep_agree"
        if m_px is None and valid[p] and agree_in >= opt.keep_agree:
            # no (acceptable) match, but the image still shows the path where it stands
            cs = owned_components(visible, seg_lab[visible].mean(0), comps, opt.in_place_delta_e)
            supported = bool(cs) and float(prob[p, cs].max()) >= opt.threshold
            if supported or agree_in >= opt.keep_agree_unmatched:
                m_px, method, fit = np.eye(3), "kept", agree_in
        if m_px is None:
            regions[p] = []
            if valid[p]:
                why.setdefault(p, "no match" if not cs else "no acceptable placement")
            continue
        pm = path_mask(path, W, H, m_px @ a)
        spill = colour_spill(visible, seg_lab, img_lab, m_px, opt.agree_delta_e, pm)
        agree_final = agree_at(visible, m_px=m_px)
        reshaped = _spills(opt, spill, agree_final)
        fits_own = bool(cs) and mask_iou(_warp(visible, m_px), np.isin(comps.labels, cs)) >= opt.spill_fit
        if reshaped and not fits_own:
            regions[p] = []  # the image's part has another shape there: trace it instead
            why[p] = f"reshaped: spill {spill:.2f}, agreement {agree_final:.2f}"
            continue
        edges = 1.0
        if opt.min_edges > 0 and p not in recolored and np.allclose(m_px, np.eye(3)):
            edges, n_edges = edge_support(segs.ids, p, seg_lab, img_lab,
                                          np.array(agree_in_place) >= opt.keep_agree)
            if n_edges >= opt.min_edge_samples and edges < opt.min_edges:
                regions[p] = []  # its colour is there, its outline is not: what lies beneath shows
                why[p] = f"outline gone: {edges:.2f} of {n_edges} edge samples"
                continue
        regions[p] = cs
        m_user = a_inv @ m_px @ a
        q = _moved(path, p, m_user)
        if (opt.colors == "image" or p in recolored) and path.fill is not None and cs:
            # a recoloured part's exemplar colour is known to be gone: it takes the region's
            rgb = np.average(comps.rgb[cs], axis=0, weights=comps.area[cs])
            q.fill = torch.tensor([*rgb, float(path.fill[3])], dtype=torch.float32)
            q.fill_paint = None
        items.append(dict(path=q, mask=pm, owners=cs, fixed=p, px=m_px))
        score = 1.0 if p in placed else (float(prob[p, cs].max()) if cs else 0.0)
        matches.append(Match(path_index=p, path_id=q.id, components=cs, score=score,
                             transform=m_user.tolist(), method=method, fit=float(fit),
                             agree=agree_final,
                             spill=spill, edges=edges))
    if opt.container_share > 0:  # a part that leaves the part it sat in (reused, or still shown) strayed
        by_index = {it["fixed"]: k for k, it in enumerate(items)}
        for k in range(len(items)):
            it, p = items[k], items[k]["fixed"]
            if np.allclose(it["px"], np.eye(3)):
                continue
            q_idx = parent(p)
            if q_idx is None:
                continue
            if q_idx in by_index and items[by_index[q_idx]] is not None:
                there = items[by_index[q_idx]]["mask"]
            elif agree_in_place[q_idx] >= opt.keep_agree:
                there = full(q_idx)  # not reused, but the image still shows it where it was
            else:
                continue
            moved = it["mask"]
            inside = _share_inside(moved, there)
            if inside >= opt.container_share:
                continue
            if agree_in_place[p] >= opt.keep_agree:
                q = _moved(exemplar.paths[p], p, np.eye(3))
                items[k] = dict(path=q, mask=full(p), owners=it["owners"], fixed=p, px=np.eye(3))
                matches[k] = dataclasses.replace(matches[k], transform=np.eye(3).tolist(),
                                          method="kept:astray-" + matches[k].method,
                                          agree=agree_in_place[p])
            else:
                items[k] = matches[k] = None
                regions[p] = []
                why[p] = f"strayed from path {q_idx}: {inside:.2f} inside"
        items = [it for it in items if it is not None]
        matches = [m for m in matches if m is not None]
    if opt.follow_container:  # a part left out moves with the part that holds it, or with a group
        # of reused parts that moved alike (a face's nose and mouth scaled onto a smaller head)
        by_index = {it["fixed"]: it for it in items}
        moved = [it for it in items if not np.allclose(it["px"], np.eye(3))]
        groups = []  # (motion, what holds the parts that share it) for motions two parts share
        for it in moved:
            alike = [o for o in moved if _same_motion(it["px"], o["px"], W, H, opt.group_tolerance)]
            if len(alike) >= 2:
                groups.append((it["px"], {parent(o["fixed"]) for o in alike} - {None}))
        for p in range(n_paths):
            if p in by_index or not valid[p]:
                continue
            q_idx = parent(p)
            while q_idx is not None and q_idx not in by_index:
                q_idx = parent(q_idx)
            held = by_index[q_idx] if q_idx is not None else None
            cands = ([] if held is None else [held["px"]]) + [
                m for m, holders in groups if parent(p) in holders or p in holders]  # siblings, holder
            cands = [m for m in cands if not np.allclose(m, np.eye(3))]  # in place was tried
            visible = segs.ids == p
            if not cands or visible.sum() < opt.follow_min_visible:
                continue
            agrees = [agree_at(visible, m_px=m) for m in cands]
            k = int(np.argmax(agrees))
            m_px, agree_mv = cands[k], agrees[k]
            if agree_mv < opt.follow_agree:
                continue
            pm = path_mask(exemplar.paths[p], W, H, m_px @ a)
            spill = colour_spill(visible, seg_lab, img_lab, m_px, opt.agree_delta_e, pm)
            if _spills(opt, spill, agree_mv):
                continue
            if held is not None and _share_inside(pm, held["mask"]) < opt.container_share:
                continue
            owners = owned_components(_warp(visible, m_px), seg_lab[visible].mean(0), comps,
                                      opt.in_place_delta_e)
            m_user = a_inv @ m_px @ a
            q = _moved(exemplar.paths[p], p, m_user)
            it = dict(path=q, mask=pm, owners=owners, fixed=p, px=m_px)
            items.append(it)
            by_index[p] = it
            regions[p] = owners
            why.pop(p, None)
            how = f"with-container:{q_idx}" if held is not None and k == 0 else "with-group"
            matches.append(Match(path_index=p, path_id=q.id, components=owners, score=0.0,
                                 transform=m_user.tolist(), method=how, fit=0.0, agree=agree_mv,
                                 spill=spill))
    # hidden undercoats and faint overlays: a path the ID pass shows nowhere moves with the matched
    # path covering it, or stays in place when the exemplar's render over its whole shape (where
    # it shows through, translucent shadows included) still agrees with the image
    if opt.keep_hidden:
        by_index = {it["fixed"]: it for it in items}
        for p in range(n_paths):
            if p in by_index or vis[p] >= opt.min_visible or p not in segs.filled:
                continue
            shape = full(p)
            over = segs.ids[shape]
            over = over[over > p]
            q_idx = int(np.bincount(over).argmax()) if over.size else -1
            if q_idx in by_index:
                m_px, method = by_index[q_idx]["px"], f"hidden-under:{q_idx}"
            elif shape.sum() >= opt.min_visible and agree_at(shape, m_px=np.eye(3)) >= opt.keep_agree:
                m_px, method = np.eye(3), "kept-hidden"
            else:
                continue
            m_user = a_inv @ m_px @ a
            q = _moved(exemplar.paths[p], p, m_user)
            items.append(dict(path=q, mask=path_mask(exemplar.paths[p], W, H, m_px @ a), owners=[],
                              fixed=p, px=m_px))
            matches.append(Match(path_index=p, path_id=q.id, components=[], score=0.0,
                                 transform=m_user.tolist(), method=method, fit=0.0))
    timings["registration"] = time.perf_counter() - t

    # new paths for unmatched components
    t = time.perf_counter()
    used_ids = {p.id for p in exemplar.paths if p.id} | {f"p{i}" for i in range(n_paths)}
    traced: list[int] = []
    k = 0
    claimed = {c for cs in regions.values() for c in cs}
    if opt.claim_cover > 0:  # a component its claimants barely cover (inner ears kept on a head
        # whose own path was dropped) would vanish from the output: trace it, beneath them
        union: dict[int, np.ndarray] = {}
        for it in items:
            for c in it["owners"]:
                union[c] = union[c] | it["mask"] if c in union else it["mask"]
        claimed = {c for c in claimed if c in union
                   and (union[c] & (comps.labels == c)).sum() >= opt.claim_cover * comps.area[c]}
    for c in range(comps.n):
        if c in claimed:
            continue
        mk = _trace_mask_for(comps, c)
        chains = trace_mask(mk, tol=opt.trace_tolerance)
        if not chains:
            continue
        while f"traced{k}" in used_ids:
            k += 1
        pid = f"traced{k}"
        used_ids.add(pid)
        path = chains_to_path(chains, a_inv, np.array([*comps.rgb[c], 1.0]), pid)
        items.append(dict(path=path, mask=mk, owners=[c], fixed=None))
        traced.append(c)
    timings["tracing"] = time.perf_counter() - t

    t = time.perf_counter()
    order, dropped = layer_order([it["mask"] for it in items], [it["owners"] for it in items],
                                 comps.labels, [it["fixed"] for it in items])
    timings["layers"] = time.perf_counter() - t
    out = Scene(canvas=copy.deepcopy(exemplar.canvas), paths=[items[i]["path"] for i in order],
                warnings=list(exemplar.warnings))
    timings["total"] = time.perf_counter() - t_start
    matched = {m.path_index for m in matches}
    report = AlignReport(
        size=(W, H), features=getattr(feats, "name", str(features)), temperature=opt.temperature,
        threshold=opt.threshold, backend=segs.backend, matches=matches, traced=traced,
        unmatched_paths=[i for i in range(n_paths) if i not in matched], n_components=comps.n,
        left_out={i: why.get(i, "draws nothing" if i not in segs.filled else
                             f"{int(vis[i])} visible px < min_visible" if not valid[i] else "no match")
                  for i in range(n_paths) if i not in matched},
        order=[p.id or "" for p in out.paths], cycles_broken=dropped, timings=timings, warnings=warnings,
        agree_in_place=agree_in_place, exemplar_image=segs.image, exemplar_ids=segs.ids,
        image=comps.image, labels=comps.labels)
    return out, report
