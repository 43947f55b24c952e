"""Registration by rendering: a matched path's move chosen by comparing its renders with the image.

Point-set registration (``register.py``) moves a path's convex hull onto its region's; when the
region is partly hidden by a new occluder, or the part turned or scaled inside a same-coloured
neighbour, the hulls disagree and acceptance rules have to sort out the result. Here the
candidate moves are judged on what they would draw: the moved path's coverage, from the
project's rasterizer (``svgshade.render_batch``, many candidates in one pass), is compared with
the image's colour evidence:

* *good* pixels: the image shows the path's (calibrated) colour there;
* *neutral* pixels: the image shows the colour of a path drawn above it in the exemplar, a
  possible occluder, so the path may lie beneath unseen;
* *bad* pixels: anything else (background, colours of parts below): the path would show there
  and the image says it does not.

The score is an IoU of the coverage with the target (its region's pixels of its colour), neutral
pixels left out: ``J = target covered / (good + bad + target not covered)`` (coverage-weighted
sums; good pixels outside the region count against it, as bad ones do, but only half: they are
not in the numerator either way). The search is coarse to fine: a
grid of rotations and scales about the path's centroid rendered once each, every integer shift
of each scored at once by correlation (``cv2.matchTemplate``); then a pattern search over a
similarity and then an affine move from the best few, every round's neighbours rendered in one
batch. A best score under the caller's floor means no placement: the path is reported
unmatched rather than mis-placed.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch

from ..geometry import path_mask, transform_path_points
from ..scene import Canvas, Path, Scene

if TYPE_CHECKING:
    from .frame import Frame


@dataclass
class Evidence:
    """Per-pixel weights at the working resolution (float32 [H, W] each)."""

    good: np.ndarray  # the image shows the path's colour
    bad: np.ndarray  # it would show there, and the image shows something else
    target: np.ndarray  # the pixels it should cover (its region's, of its colour)

    @property
    def n_target(self) -> float:
        return float(self.target.sum())


def colour_evidence(img_lab: np.ndarray, fg: np.ndarray, colour: np.ndarray, occluders: list[np.ndarray],
                    target: np.ndarray, delta_e: float) -> Evidence:
    """Good / bad / target maps for a path of Lab ``colour`` whose possible occluders have the Lab
    colours ``occluders`` (paths drawn above it); ``target`` its region (bool)."""
    d_own = np.linalg.norm(img_lab - colour, axis=-1)
    good = d_own < delta_e
    neutral = np.zeros_like(good)
    for c in occluders:
        neutral |= np.linalg.norm(img_lab - c, axis=-1) < delta_e
    neutral &= ~good & fg
    bad = ~good & ~neutral
    return Evidence(good=good.astype(np.float32), bad=bad.astype(np.float32),
                    target=(target & good).astype(np.float32))


def _crop(a: np.ndarray, x0: int, y0: int, w: int, h: int, fill: float) -> np.ndarray:
    """``a[y0:y0+h, x0:x0+w]``, padded with ``fill`` where the window leaves the frame."""
    out = np.full((h, w), fill, np.float32)
    hh, ww = a.shape
    xs, ys = max(x0, 0), max(y0, 0)
    xe, ye = min(x0 + w, ww), min(y0 + h, hh)
    if xe > xs and ye > ys:
        out[ys - y0:ye - y0, xs - x0:xe - x0] = a[ys:ye, xs:xe]
    return out


def _white(path: Path) -> Path:
    """The path as pure coverage: opaque white fill (and stroke), no paint."""
    q = copy.copy(path)
    if path.fill is not None or path.fill_paint is not None:
        q.fill = torch.ones(4)
    q.fill_paint = None
    if path.stroke is not None:
        q.stroke = copy.copy(path.stroke)
        q.stroke.color = torch.ones(4)
        q.stroke.paint = None
    return q


def _moved(path: Path, m: np.ndarray) -> Path:
    """The coverage path with its points mapped by the 3x3 ``m`` (stroke widths by sqrt|det|)."""
    q = _white(path)
    q.points = torch.tensor(transform_path_points(path, m), dtype=torch.float32)
    if q.stroke is not None:
        q.stroke.width = path.stroke.width.detach().clone() * float(np.sqrt(abs(np.linalg.det(m[:2, :2]))))
    return q


def _translate(x: float, y: float) -> np.ndarray:
    m = np.eye(3)
    m[:2, 2] = (x, y)
    return m


def coverages(path: Path, a: np.ndarray, moves: list[np.ndarray], x0: int, y0: int, w: int, h: int,
              backend: str) -> np.ndarray:
    """[B, h, w] coverage of ``path`` (user units; ``a`` user -> working px) moved by each pixel-space
    move, in the window at (x0, y0). One rasterizer pass: the B moved copies are tiles of one scene
    (one pack, one dispatch; tiles far enough apart that no copy reaches a neighbour's window), and
    its premultiplied alpha is the coverage. ``polygon`` (no rasterizer): exact polygon masks."""
    win = _translate(-x0, -y0)
    if backend not in ("shader", "reference"):
        return np.stack([path_mask(path, w, h, win @ m @ a).astype(np.float32) for m in moves])
    from ..raster.batch import premultiplied  # noqa: PLC0415 - the rasterizer is optional here

    over = 0.0  # how far any copy reaches out of its window
    for m in moves:
        lo, hi = _extent(path, a, win @ m)
        over = max(over, -lo[0], -lo[1], hi[0] - w, hi[1] - h)
    gap = int(np.ceil(2 * max(over, 0.0))) + 2
    cols = max(1, min(len(moves), 4096 // (w + gap)))
    rows = -(-len(moves) // cols)
    big_w, big_h = cols * (w + gap), rows * (h + gap)
    if big_h > 16384:  # too many for one canvas: halves
        half = len(moves) // 2
        return np.concatenate([coverages(path, a, moves[:half], x0, y0, w, h, backend),
                               coverages(path, a, moves[half:], x0, y0, w, h, backend)])
    copies, g0 = [], gap // 2
    for k, m in enumerate(moves):
        off = _translate((k % cols) * (w + gap) + g0, (k // cols) * (h + gap) + g0)
        copies.append(_moved(path, off @ win @ m @ a))
    canvas = Canvas(width=float(big_w), height=float(big_h), view_box=(0.0, 0.0, float(big_w), float(big_h)))
    with torch.no_grad():
        alpha = premultiplied(Scene(canvas=canvas, paths=copies), big_w, big_h, backend)[..., 3].numpy()
    return np.stack([alpha[(k // cols) * (h + gap) + g0:(k // cols) * (h + gap) + g0 + h,
                           (k % cols) * (w + gap) + g0:(k % cols) * (w + gap) + g0 + w]
                     for k in range(len(moves))]).astype(np.float32)


def window_score(cov: np.ndarray, ev: Evidence, x0: int, y0: int) -> np.ndarray:
    """J of each coverage [B, h, w] in the window at (x0, y0)."""
    _, h, w = cov.shape
    g = _crop(ev.good, x0, y0, w, h, 0.0)
    b = _crop(ev.bad, x0, y0, w, h, 1.0)  # outside the frame: nothing of the path may show
    t = _crop(ev.target, x0, y0, w, h, 0.0)
    good = (cov * g).sum((1, 2))
    bad = (cov * b).sum((1, 2))
    hit = (cov * t).sum((1, 2))
    return hit / np.maximum(good + bad + ev.n_target - hit, 1.0)


def _similarity(c: np.ndarray, theta: float, scale: float) -> np.ndarray:
    r = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]]) * scale
    m = np.eye(3)
    m[:2, :2] = r
    m[:2, 2] = c - r @ c
    return m


@dataclass
class SearchOptions:
    """The search's grid and steps (pixel units at the working resolution)."""

    angles: tuple[float, ...] = tuple(np.deg2rad([-40, -25, -12, 0, 12, 25, 40]))
    scales: tuple[float, ...] = (0.6, 0.72, 0.85, 1.0, 1.18, 1.4, 1.65)
    seeds: int = 2  # best coarse placements refined (from the sharp and from the blurred scores)
    keep_seeds: int = 4  # ... of which this many go on past the first step size
    coarse_side: int = 48  # the coarse grid's templates are at most this many px across
    fine_side: int = 96  # ... and the refined candidates
    rounds: int = 3  # pattern-search step sizes of the similarity stage (halved each time)
    step: tuple[float, float, float] = (2.0, 0.1, 0.08)  # shift px (coarse px), angle rad, log scale
    affine_step: float = 0.04  # shear / anisotropic scale step of the affine stage


def _extent(path: Path, a: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = transform_path_points(path, m @ a)
    grow = (float(path.stroke.width) * float(np.sqrt(abs(np.linalg.det((m @ a)[:2, :2])))) / 2
            if path.stroke is not None else 0.0) + 1.0
    return pts.min(0) - grow, pts.max(0) + grow


def _scaled(ev: Evidence, f: float, sigma: float = 0.0) -> Evidence:
    """The evidence at ``f`` times the working resolution (area averages), blurred by ``sigma``
    px of that resolution: a wide basin for a coarse step (a part of two small blobs far apart
    scores nothing a few degrees off), narrowed as the steps shrink."""
    maps = (ev.good, ev.bad, ev.target)
    if f < 1.0:
        h, w = ev.good.shape
        size = (max(int(round(w * f)), 1), max(int(round(h * f)), 1))
        maps = tuple(cv2.resize(x, size, interpolation=cv2.INTER_AREA) for x in maps)
    if sigma >= 0.5:
        maps = tuple(cv2.GaussianBlur(x, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE) for x in maps)
    return Evidence(*maps)


@dataclass
class Templates:
    """The coarse grid's renders of one path (one batch), reused for every target region."""

    tmpl: np.ndarray  # [B, side, side] coverage per grid rotation and scale
    moves: list[np.ndarray]  # ... their moves, in coarse px
    f: float  # coarse px per working px
    side: int
    tx: int  # the template window's corner, coarse px
    ty: int
    sigmas: tuple[float, ...]  # the evidence's blurs: sharp, and a quarter of the grid's step


def templates(path: Path, a: np.ndarray, backend: str, opt: SearchOptions) -> Templates:
    """Render the coarse grid of rotations and scales about the path's centroid once. Large
    paths are searched at a lower resolution (their template at most ``opt.coarse_side`` px)."""
    lo, hi = _extent(path, a, np.eye(3))
    diag = float(np.linalg.norm(hi - lo))
    f = min(1.0, opt.coarse_side / max(diag, 1.0))
    d = np.diag([f, f, 1.0])
    c = (lo + hi) / 2 * f
    side = int(np.ceil((diag * max(opt.scales) + 4) * f))
    tx, ty = int(np.floor(c[0] - side / 2)), int(np.floor(c[1] - side / 2))  # the template's corner
    grid = [(th, s) for th in opt.angles for s in opt.scales]
    moves = [_similarity(c, th, s) for th, s in grid]  # in coarse pixels
    tmpl = coverages(path, d @ a, moves, tx, ty, side, side, backend)
    # half the grid's largest step, as a displacement at the path's rim, in coarse px
    spacing = max(np.max(np.diff(sorted(opt.angles)), initial=0.0),
                  np.max(np.diff(np.log(sorted(opt.scales))), initial=0.0))
    return Templates(tmpl, moves, f, side, tx, ty, tuple(sorted({0.0, 0.25 * spacing * diag * f})))


def coarse(path: Path, a: np.ndarray, ev: Evidence, centre_box: tuple[float, float, float, float],
           backend: str, opt: SearchOptions,
           tpl: Templates | None = None) -> list[list[tuple[float, np.ndarray]]]:
    """(J, move) of the best integer shift for every grid rotation and scale about the path's
    centroid that keeps its centre inside ``centre_box`` (x0, y0, x1, y1), best first; scored on
    the sharp evidence and on evidence blurred by a quarter of the grid's step (two lists).
    ``tpl``: the grid's renders (:func:`templates`), when already made for another region."""
    t = tpl if tpl is not None else templates(path, a, backend, opt)
    return [sorted(_shifts(t.tmpl, t.moves, _scaled(ev, t.f, sigma), centre_box, t.f, t.side, t.tx, t.ty),
                   key=lambda r: -r[0]) for sigma in t.sigmas]  # sharp, and blurred for a wide basin


def _shifts(tmpl: np.ndarray, moves: list[np.ndarray], evf: Evidence, centre_box: tuple[float, ...],
            f: float, side: int, tx: int, ty: int) -> list[tuple[float, np.ndarray]]:
    """(J, move in working px) of each template's best integer shift (correlation)."""
    # window: the template's corner ranges so that its centre stays inside centre_box
    bx0, by0 = int(np.floor(centre_box[0] * f - side / 2)), int(np.floor(centre_box[1] * f - side / 2))
    bw = int(np.ceil((centre_box[2] - centre_box[0]) * f)) + side + 1
    bh = int(np.ceil((centre_box[3] - centre_box[1]) * f)) + side + 1
    g = _crop(evf.good, bx0, by0, bw, bh, 0.0)
    b = _crop(evf.bad, bx0, by0, bw, bh, 1.0)
    t = _crop(evf.target, bx0, by0, bw, bh, 0.0)
    n_target = float(evf.target.sum())
    d, d_inv = np.diag([f, f, 1.0]), np.diag([1 / f, 1 / f, 1.0])
    out = []
    for k, m in enumerate(moves):
        tk = tmpl[k]
        if tk.sum() < 1:
            continue
        good = cv2.matchTemplate(g, tk, cv2.TM_CCORR)
        bad = cv2.matchTemplate(b, tk, cv2.TM_CCORR)
        hit = cv2.matchTemplate(t, tk, cv2.TM_CCORR)
        j = hit / np.maximum(good + bad + n_target - hit, 1.0)
        yy, xx = np.unravel_index(int(np.argmax(j)), j.shape)
        out.append((float(j[yy, xx]), d_inv @ _translate(bx0 + xx - tx, by0 + yy - ty) @ m @ d))
    return out


def _compose(q: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The move of parameters q = (dx, dy, angle, log scale, shear, log aspect) about ``c``."""
    dx, dy, th, ls, sh, la = q
    k = float(np.exp(ls))
    r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) * k
    aff = np.array([[np.exp(la / 2), sh], [0.0, np.exp(-la / 2)]])
    lin = r @ aff
    m = np.eye(3)
    m[:2, :2] = lin
    m[:2, 2] = c + np.array([dx, dy]) - lin @ c
    return m


def refine(path: Path, a: np.ndarray, ev: Evidence, seeds: list[np.ndarray], backend: str,
           opt: SearchOptions, affine: bool = True) -> tuple[float, np.ndarray]:
    """Pattern search from every seed at once (each round's neighbours of every seed rendered in
    one batch): a similarity, then (``affine``) shear and aspect as well. (best J, its move).
    Large paths are refined at a lower resolution (at most ``opt.fine_side`` px across)."""
    boxes = [_extent(path, a, m) for m in seeds]
    lo = np.min([b[0] for b in boxes], 0)
    hi = np.max([b[1] for b in boxes], 0)
    span = float(np.max([np.linalg.norm(b[1] - b[0]) for b in boxes]))
    f = min(1.0, opt.fine_side / max(span, 1.0))
    d, d_inv = np.diag([f, f, 1.0]), np.diag([1 / f, 1 / f, 1.0])
    blurred: dict[float, Evidence] = {}
    pad = 0.3 * float(np.max(hi - lo)) + 4 * opt.step[0] + 2
    x0, y0 = int(np.floor((lo[0] - pad) * f)), int(np.floor((lo[1] - pad) * f))
    w, h = int(np.ceil((hi[0] - lo[0] + 2 * pad) * f)), int(np.ceil((hi[1] - lo[1] + 2 * pad) * f))
    centres = [(b[0] + b[1]) / 2 for b in boxes]

    def scores(moves: list[np.ndarray], sigma: float = 0.0) -> np.ndarray:
        if sigma not in blurred:
            blurred[sigma] = _scaled(ev, f, sigma)
        cov = coverages(path, d @ a, [d @ m @ d_inv for m in moves], x0, y0, w, h, backend)
        return window_score(cov, blurred[sigma], x0, y0)

    radius = span / 2 * f  # the rim's distance from the centre, in the refinement's px
    state = [np.zeros(6) for _ in seeds]
    best: list[float] = []
    levels = [(4, k) for k in range(opt.rounds)] + ([(6, opt.rounds - 1)] if affine else [])
    sigma = None
    for n_par, level in levels:
        step = np.array([opt.step[0] / f, opt.step[0] / f, opt.step[1], opt.step[2],
                         opt.affine_step, opt.affine_step]) / 2 ** level
        # blur by half of what the step moves the rim; the last similarity level is sharp
        new_sigma = 0.0 if level == opt.rounds - 1 else 0.5 * float(max(step[0] * f, step[2] * radius,
                                                                       step[3] * radius))
        if new_sigma != sigma:
            if best and len(best) > opt.keep_seeds and level >= 1:  # only the best few go on
                keep = np.argsort(best)[::-1][:opt.keep_seeds]
                state, seeds, centres = ([v[i] for i in keep] for v in (state, seeds, centres))
            sigma = new_sigma
            here = [_compose(q, centres[i]) @ seeds[i] for i, q in enumerate(state)]
            best = [float(v) for v in scores(here, sigma)]
        for _ in range(2):  # each step size twice
            cands, owner = [], []
            for i, q in enumerate(state):
                for k in range(n_par):
                    for sgn in (1.0, -1.0):
                        t = q.copy()
                        t[k] += sgn * step[k]
                        cands.append(t)
                        owner.append(i)
            js = scores([_compose(t, centres[i]) @ seeds[i] for t, i in zip(cands, owner, strict=True)],
                        sigma)
            moved = False
            for t, i, j in zip(cands, owner, js, strict=True):
                if j > best[i] + 1e-6:
                    best[i], state[i], moved = float(j), t, True
            if not moved:
                break
    k = int(np.argmax(best))
    return best[k], _compose(state[k], centres[k]) @ seeds[k]


def search(path: Path, a: np.ndarray, ev: Evidence, centre_box: tuple[float, float, float, float],
           backend: str, extra: list[np.ndarray] = (), opt: SearchOptions | None = None,
           affine: bool = True, tpl: Templates | None = None) -> tuple[float, np.ndarray]:
    """The best move of ``path`` by its renders' agreement with ``ev``: the coarse grid's best
    few placements and the ``extra`` seeds (e.g. the point-set registration's), refined.
    (J, pixel-space 3x3 move)."""
    opt = opt or SearchOptions()
    seeds = _seeds(coarse(path, a, ev, centre_box, backend, opt, tpl), opt) + list(extra)
    return refine_seeds(path, a, ev, seeds, backend, opt, affine)


def _seeds(ranked: list[list[tuple[float, np.ndarray]]], opt: SearchOptions) -> list[np.ndarray]:
    """The best ``opt.seeds`` placements of each coarse list, duplicates left out."""
    seeds: list[np.ndarray] = []
    for rk in ranked:
        for _, m in rk[:opt.seeds]:
            if not any(np.allclose(m, o, atol=1e-3) for o in seeds):
                seeds.append(m)
    return seeds


def refine_seeds(path: Path, a: np.ndarray, ev: Evidence, seeds: list[np.ndarray], backend: str,
                 opt: SearchOptions, affine: bool) -> tuple[float, np.ndarray]:
    """:func:`refine` from ``seeds``; (0, identity) without any."""
    if not seeds:
        return 0.0, np.eye(3)
    return refine(path, a, ev, seeds, backend, opt, affine=affine)


def score_moves(path: Path, a: np.ndarray, ev: Evidence, moves: list[np.ndarray], backend: str) -> np.ndarray:
    """J of given moves (one batched render)."""
    boxes = [_extent(path, a, m) for m in moves]
    lo = np.min([b[0] for b in boxes], 0)
    hi = np.max([b[1] for b in boxes], 0)
    x0, y0 = int(np.floor(lo[0])) - 1, int(np.floor(lo[1])) - 1
    w, h = int(np.ceil(hi[0] - lo[0])) + 3, int(np.ceil(hi[1] - lo[1])) + 3
    return window_score(coverages(path, a, moves, x0, y0, w, h, backend), ev, x0, y0)


def path_evidence(frame: Frame, p: int, region: np.ndarray, delta_e: float) -> Evidence:
    """The colour evidence for exemplar path ``p`` of a :class:`~svgshade.align.frame.Frame`: its
    calibrated colour, the colours of the paths drawn above it near it (its possible occluders;
    a part drawn over it in the exemplar may have moved too), ``region`` its target."""
    vis = frame.visible(p)
    colour = frame.seg_lab[vis].mean(0) if vis.any() else frame.seg_lab[frame.full(p)].mean(0)
    near = cv2.dilate(frame.full(p).astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    occluders = [frame.seg_lab[frame.visible(q)].mean(0) for q in range(p + 1, frame.n_paths)
                 if frame.vis[q] > 0 and (frame.full(q) & near).any()]
    return colour_evidence(frame.img_lab, frame.comps.fg, colour, occluders, region, delta_e)


def centre_box(path: Path, a: np.ndarray, region: np.ndarray, slack: float = 0.25) -> tuple[float, ...]:
    """Where the moved path's centre may go: the region's box grown by ``slack`` of the path's
    size on every side (its centre can sit off a region that an occluder cuts)."""
    ys, xs = np.nonzero(region)
    lo, hi = _extent(path, a, np.eye(3))
    g = slack * float(np.max(hi - lo))
    return (xs.min() - g, ys.min() - g, xs.max() + 1 + g, ys.max() + 1 + g)


def register_by_rendering(frame: Frame, p: int, region: np.ndarray, point_move: np.ndarray | None,
                          skip_at: float | None = None) -> tuple[float, np.ndarray, float]:
    """(J of the best rendered move, the move, J of ``point_move``) for path ``p`` onto
    ``region``, both scored at the working resolution by one batched render; when the point move
    alone scores ``skip_at`` or more, it is the answer and nothing is searched."""
    opt = frame.opt.register
    path = frame.exemplar.paths[p]
    ev = path_evidence(frame, p, region, opt.render_delta_e)
    backend = frame.segs.backend
    extra = [point_move] if point_move is not None else []
    if extra and skip_at is not None:
        j = float(score_moves(path, frame.a, ev, extra, backend)[0])
        if j >= skip_at:  # the point-set move's render already agrees: no search
            return j, point_move, j
    _, m = search(path, frame.a, ev, centre_box(path, frame.a, region), backend, extra=extra,
                  affine=opt.registration == "affine" or opt.render_affine)
    js = score_moves(path, frame.a, ev, [m] + extra, backend)
    return float(js[0]), m, float(js[1]) if extra else 0.0


def stays(frame: Frame, p: int, region: np.ndarray, m: np.ndarray, margin: float) -> bool:
    """Whether staying put explains the image as well as the move ``m`` does (within ``margin``),
    both scored with the target widened by the path's own colour where it stands: a match onto
    a look-alike (the other ear, a duplicate eye) must not take a part the image still shows in
    place."""
    opt = frame.opt.register
    path = frame.exemplar.paths[p]
    here = cv2.dilate(frame.full(p).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    ev = path_evidence(frame, p, region | here, opt.render_delta_e)
    j_move, j_stay = score_moves(path, frame.a, ev, [m, np.eye(3)], frame.segs.backend)
    return bool(j_stay >= j_move - margin)
