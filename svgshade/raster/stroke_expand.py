"""Stroke expansion: every stroke becomes a nonzero *fill* outline before coverage.

Why: a distance ramp (the old stroke items) has no miter or bevel geometry and is not exact
area; an outline filled with the fill stage's exact area coverage is both, and torch's autograd
through the expansion gives the gradients w.r.t. control points and stroke width.

How (the line-soup construction of Levien & Uguray, "GPU-friendly Stroke Expansion", 2024, written
here on a flattened centerline): each subpath is flattened to a polyline (Wang's bound with
``TOL`` plus an angle bound so that offset vertices stay within ``TOL`` of the true offset).
Every vertex emits a short list of offset points on each side: on the *outer* side the join
(miter point, bevel, miter-clip, or a round arc; interior vertices of one curve get the miter
point or, for sharp turns, an arc: the swept curve is round there); on the *inner* side the
intersection of the two offset lines where that is provably safe, otherwise the pivot
``A → p → B`` through the centerline point. Open subpaths get caps (butt, round, square). The
points of a subpath form one closed contour (open) or two (closed: left forward, right backward).

Why the winding is right: such a contour equals (as a sum of edge cycles) the union of one
rectangle per centerline segment and one outer wedge per vertex, all positively oriented, plus,
at inner-intersection vertices, a small triangle covered by both neighbouring rectangles
(guaranteed by the length condition ``len ≥ σ_v + σ_neighbour``, σ = h·max(|sin φ|, tan(|φ|/2)),
turns up to 170°). So the nonzero winding is ≥ 1 exactly on the stroke's area. The contours need
not be simple or disjoint; where a region of winding 2 meets the outline inside one pixel (a pivot
at a sharp inner turn, a stroke crossing itself) the accumulated coverage of that pixel is
overestimated, as for any self-overlapping fill (docs/strokes.md).

Dashes (``stroke-dasharray`` / ``stroke-dashoffset``) cut the flattened polyline by arc length
into open pieces (zero-length dashes become dots with round / square caps, oriented along the
path), each piece then stroked as above; on a closed subpath a dash that runs through the start
joins the last piece (no caps there), as Skia and resvg do.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from .arrayops import arrays_for
from .contract import (
    CAPS,
    ITEM_ALIASED,
    JOIN_BEVEL,
    JOIN_MITER_CLIP,
    JOIN_ROUND,
    JOINS,
    KIND_STROKE,
    SEG_STRAIGHT,
    TESS_TOL,
    aliased,
    stroke_transform,
)

TOL = TESS_TOL  # px: centerline chord error and offset error bound, as the tessellation's
MAX_FLAT = 256  # most lines per cubic
MAX_ARC = 512  # most lines per round join / cap arc
EPS_LEN = 1e-6  # px: shorter centerline edges are dropped (zero-length segments have no direction)
STRAIGHT = SEG_STRAIGHT  # seg_flags bit: a straight cubic, tessellated into one line
MAX_DASHES = 100_000
MEASURE_TOL = 0.5  # px: Skia's contour-measure tolerance (CHEAP_DIST_LIMIT / resolution scale)
X_MAX_TURN = np.deg2rad(170.0)  # sharper inner turns always take the pivot (the X point runs away)

# outer / inner emission kinds
_MITER, _BEVEL, _CLIP, _ARC, _PIVOT = 0, 1, 2, 3, 4


_force_ramp = 0


def enabled() -> bool:
    """Exact strokes unless ``SVGSHADE_STROKES=ramp`` (or :func:`ramp_strokes`) asks for the old
    distance-ramp stroke items (kept: the stages still implement them; they draw round joins,
    no dashes, and are faster for very many thin strokes)."""
    if _force_ramp:
        return False
    return os.environ.get("SVGSHADE_STROKES", "exact").strip().lower() != "ramp"


def shader_stage() -> bool:
    """Whether the shader backend's forward expands strokes on the GPU (``stroke_expand.comp``,
    the default) or takes the numpy twin's outline (``SVGSHADE_STROKE_STAGE=twin``: then
    ``render_array`` equals ``svgshade.render`` bit for bit on stroked scenes too)."""
    return os.environ.get("SVGSHADE_STROKE_STAGE", "shader").strip().lower() != "twin"


@contextlib.contextmanager
def ramp_strokes() -> Iterator[None]:
    """Within the block pack() emits distance-ramp stroke items (the stage tests use it)."""
    global _force_ramp
    _force_ramp += 1
    try:
        yield
    finally:
        _force_ramp -= 1


@dataclass
class Polylines:
    """Flattened, deduplicated centerlines: vertices of every polyline, concatenated."""

    P: Any  # [V, 2] pixel space (numpy, or torch: differentiable)
    start: np.ndarray  # [N] first vertex of each polyline
    count: np.ndarray  # [N] vertices
    closed: np.ndarray  # [N] bool
    vjoin: np.ndarray  # [V] bool: a segment boundary (the stroke's join applies), else smooth
    poly_src: np.ndarray  # [N] index of the stroke (caller's numbering)
    dot_dir: Any  # [N, 2] cap direction of one-vertex polylines (dots)
    tin: Any = None  # [V, 2] curve tangent arriving at a segment boundary / end
    tin_ok: np.ndarray | None = None  # [V] bool
    tout: Any = None  # [V, 2] curve tangent leaving a segment boundary / start
    tout_ok: np.ndarray | None = None
    vseg: np.ndarray | None = None  # [V] cubic each vertex lies on (dash measure)
    vpar: np.ndarray | None = None  # [V] its parameter t on that cubic
    cub_first: np.ndarray | None = None  # [N] first cubic of each polyline's subpath
    cub_count: np.ndarray | None = None  # [N] its cubics


def _arc_step(h: np.ndarray) -> np.ndarray:
    """Largest angle per arc chord with sagitta h(1 − cos(Δ/2)) ≤ TOL."""
    return 2.0 * np.arccos(np.clip(1.0 - TOL / np.maximum(h, 1e-30), -1.0, 1.0))


def _miter_step(h: np.ndarray) -> np.ndarray:
    """Largest turn whose miter point lies within TOL of the round offset: h(1/cos(φ/2) − 1) ≤ TOL."""
    return 2.0 * np.arccos(1.0 / (1.0 + TOL / np.maximum(h, 1e-30)))


def flatten_counts(c: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Lines per cubic [S]: Wang's bound (chord error ≤ TOL) and the control polygon's total turn
    over the miter step of the half width h (so interior offset vertices stay within TOL)."""
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        dd1 = np.linalg.norm(c[:, 0] - 2.0 * c[:, 1] + c[:, 2], axis=1)
        dd2 = np.linalg.norm(c[:, 1] - 2.0 * c[:, 2] + c[:, 3], axis=1)
        n = np.ceil(np.sqrt(0.75 * np.maximum(dd1, dd2) / TOL))
        legs = np.diff(c, axis=1)  # [S, 3, 2]
        ang = np.arctan2(legs[..., 1], legs[..., 0])
        ok = np.linalg.norm(legs, axis=2) > 1e-12
        turn = np.zeros(c.shape[0])
        for a, b in ((0, 1), (1, 2), (0, 2)):
            if (a, b) == (0, 2):  # skip a zero middle leg: turn from leg 0 to leg 2 directly
                m = ok[:, 0] & ~ok[:, 1] & ok[:, 2]
            else:
                m = ok[:, a] & ok[:, b]
            dphi = np.abs((ang[:, b] - ang[:, a] + np.pi) % (2 * np.pi) - np.pi)
            turn += np.where(m, dphi, 0.0)
        n = np.maximum(n, np.ceil(turn / _miter_step(h)))
    n = np.where(np.isfinite(n), n, 1.0)
    return np.clip(n, 1, MAX_FLAT).astype(np.int64)


def flatten(cubics: Any, spans: list[tuple[int, int, bool, int]], h_of_src: np.ndarray) -> Polylines:
    """Cubics [S, 4, 2] and subpath spans (first cubic, count, closed, stroke index) → polylines.

    Vertices are B(i/n) of each cubic, the subpath's end point for open ones; runs of vertices
    closer than EPS_LEN collapse to their first (a zero-length segment has no direction)."""
    xp = arrays_for(cubics)
    if not spans:
        z = xp.zeros((0, 2))
        e = np.zeros(0, np.int64)
        return Polylines(z, e, e, np.zeros(0, bool), np.zeros(0, bool), e, z, z, np.zeros(0, bool), z,
                         np.zeros(0, bool))
    sp = np.array(spans, np.int64).reshape(-1, 4)
    sp_first, sp_cnt, sp_closed, sp_src = sp[:, 0], sp[:, 1], sp[:, 2].astype(bool), sp[:, 3]
    n_sp = len(sp)
    cub_span = np.repeat(np.arange(n_sp), sp_cnt)
    lc = np.arange(len(cub_span)) - np.repeat(np.cumsum(sp_cnt) - sp_cnt, sp_cnt)  # cubic within span
    cub_idx = sp_first[cub_span] + lc
    cnp = xp.np(cubics)
    n = flatten_counts(cnp[cub_idx], h_of_src[sp_src[cub_span]])
    wrap = np.where(sp_closed[cub_span], cub_idx + sp_cnt[cub_span] - 1, -1)
    prev_cub = np.where(lc > 0, cub_idx - 1, wrap)
    # raw vertices: per cubic i = 0..n-1 (B(i/n)), plus the end point of open subpaths, in order
    r = np.repeat(np.arange(len(cub_idx)), n)
    i = np.arange(len(r)) - np.repeat(np.cumsum(n) - n, n)
    op = np.nonzero(~sp_closed)[0]
    seg = np.r_[cub_idx[r], sp_first[op] + sp_cnt[op] - 1]
    t = np.r_[i / n[r], np.ones(len(op))]
    vjoin = np.r_[i == 0, np.zeros(len(op), bool)]
    prev_seg = np.r_[np.where(i == 0, prev_cub[r], -1), sp_first[op] + sp_cnt[op] - 1]
    vpoly = np.r_[cub_span[r], op]
    order = np.lexsort((np.r_[np.arange(len(r)), np.full(len(op), len(r))], vpoly))
    seg, t, vjoin, prev_seg, vpoly = seg[order], t[order], vjoin[order], prev_seg[order], vpoly[order]
    closed = sp_closed
    poly_src = sp_src
    # forward values for the dedupe decision
    tt = xp.const(t)
    s = 1 - tt
    w = xp.stack([s * s * s, 3 * s * s * tt, 3 * s * tt * tt, tt * tt * tt], -1)
    P = xp.einsum("vk,vkd->vd", w, cubics[xp.ix(seg)])
    Pn = xp.np(P)
    keep = np.ones(len(seg), bool)
    same_poly = np.r_[False, vpoly[1:] == vpoly[:-1]]
    gap = np.r_[np.inf, np.linalg.norm(np.diff(Pn, axis=0), axis=1)]
    keep &= ~(same_poly & ~(gap > EPS_LEN))
    # closed: drop trailing vertices equal to the first vertex
    group = np.cumsum(keep) - 1  # kept vertex each raw vertex collapses into
    vjoin_k = np.zeros(int(keep.sum()), bool)
    np.logical_or.at(vjoin_k, group, vjoin)
    # curve tangents: arriving (end tangent of the previous cubic) at the first raw vertex of a
    # run, leaving (start tangent of the next cubic) at the last raw vertex of the run
    t_end, ok_end = _tangents(cnp, end=True)
    t_start, ok_start = _tangents(cnp, end=False)
    run_first = np.nonzero(keep)[0]
    run_last = np.r_[run_first[1:] - 1, len(keep) - 1]
    is_start = vjoin | (t == 0.0) & (seg >= 0)
    lv_prev = prev_seg[run_first]
    tin_ok = (lv_prev >= 0) & ok_end[np.maximum(lv_prev, 0)]
    so = seg[run_last]
    tout_ok = (t[run_last] == 0.0) & is_start[run_last] & ok_start[so]
    tin = xp.zeros((len(run_first), 2))
    tout = xp.zeros_like(tin)
    if tin_ok.any():
        m = np.nonzero(tin_ok)[0]
        tin = xp.put(tin, m, _tangent_vec(cubics, lv_prev[m], t_end[lv_prev[m]], True))
    if tout_ok.any():
        m = np.nonzero(tout_ok)[0]
        tout = xp.put(tout, m, _tangent_vec(cubics, so[m], t_start[so[m]], False))
    Pk, vpoly_k = P[xp.ix(np.nonzero(keep)[0])], vpoly[keep]
    vseg_k, vpar_k = seg[keep], t[keep]
    Pkn = Pn[keep]
    count = np.bincount(vpoly_k, minlength=len(spans)).astype(np.int64)
    start = np.r_[0, np.cumsum(count)[:-1]].astype(np.int64)
    # closed: the last vertex may repeat the first (a zero-length closing segment); after the
    # consecutive dedupe at most one does. The closing join then arrives from the cubic before it.
    drop_last = np.zeros(len(Pkn), bool)
    cand = np.nonzero(closed & (count > 1))[0]
    if len(cand):
        a_, k_ = start[cand], start[cand] + count[cand] - 1
        same = ~(np.linalg.norm(Pkn[k_] - Pkn[a_], axis=1) > EPS_LEN)
        a_, k_ = a_[same], k_[same]
        drop_last[k_] = True
        vjoin_k[a_] |= vjoin_k[k_]
        m = tin_ok[k_]
        if m.any():
            tin = xp.put(tin, a_[m], tin[xp.ix(k_[m])])
            tin_ok[a_[m]] = True
    if drop_last.any():
        sel = ~drop_last
        st_ = xp.ix(np.nonzero(sel)[0])
        Pk, vpoly_k, vjoin_k = Pk[st_], vpoly_k[sel], vjoin_k[sel]
        vseg_k, vpar_k = vseg_k[sel], vpar_k[sel]
        tin, tout, tin_ok, tout_ok = tin[st_], tout[st_], tin_ok[sel], tout_ok[sel]
        count = np.bincount(vpoly_k, minlength=len(spans)).astype(np.int64)
        start = np.r_[0, np.cumsum(count)[:-1]].astype(np.int64)
    # SVG: a zero-length subpath's square cap is aligned with the x axis
    dot_dir = xp.const(np.tile([1.0, 0.0], (len(spans), 1)))
    return Polylines(Pk, start, count, closed, vjoin_k, poly_src.astype(np.int64), dot_dir,
                     tin, tin_ok, tout, tout_ok, vseg_k, vpar_k, sp_first, sp_cnt)


def _tangents(c: np.ndarray, end: bool) -> tuple[np.ndarray, np.ndarray]:
    """Which control-point difference gives a cubic's start (end) tangent: 0, 1, 2 for
    P1−P0, P2−P0, P3−P0 (P3−P2, P3−P1, P3−P0), the first one longer than TOL (a handle shorter
    than that turns the curve within TOL of its end: renderers draw the cap and join along the
    curve beyond it, e.g. resvg's stroke/line-as-curve-1); ok False for a point-like cubic."""
    if end:
        cands = [c[:, 3] - c[:, 2], c[:, 3] - c[:, 1], c[:, 3] - c[:, 0]]
    else:
        cands = [c[:, 1] - c[:, 0], c[:, 2] - c[:, 0], c[:, 3] - c[:, 0]]
    which = np.full(c.shape[0], -1)
    for k in (2, 1, 0):
        nz = np.linalg.norm(cands[k], axis=1) > (TOL if k < 2 else EPS_LEN)
        which = np.where(nz, k, which)
    return np.maximum(which, 0), which >= 0


def _tangent_vec(cubics: Any, seg: np.ndarray, which: np.ndarray, end: bool) -> Any:
    """Unit tangents (differentiable) of cubics ``seg`` from the difference ``which``."""
    xp = arrays_for(cubics)
    c = cubics[xp.ix(seg)]
    rows = xp.ix(np.arange(len(seg)))
    if end:
        v = c[:, 3] - c[rows, xp.ix(2 - which)]
    else:
        v = c[rows, xp.ix(1 + which)] - c[:, 0]
    return v / xp.norm(v, 1, keepdims=True)


def dash_intervals(total: float, pattern: list[float], offset: float) -> list[tuple[float, float]] | None:
    """On-intervals [a, b] of ``stroke-dasharray`` over arc length [0, total] (an odd list is
    repeated; the offset shifts the pattern's start). None when there would be over MAX_DASHES."""
    if len(pattern) % 2:
        pattern = pattern * 2
    period = float(sum(pattern))
    if not period > 0 or not np.isfinite(period):
        return [(0.0, total)]
    if total / period * len(pattern) > MAX_DASHES:
        return None
    pos = -(offset % period)
    out = []
    i = 0
    while pos <= total:
        ln = pattern[i % len(pattern)]
        if i % 2 == 0 and (pos < total and pos + ln > 0.0 if ln > 0 else pos >= 0.0):
            out.append((max(pos, 0.0), min(pos + ln, total)))
        pos += ln
        i += 1
    return out


def _too_curvy(c: np.ndarray, tol: float) -> np.ndarray:
    """Skia's ``cubic_too_curvy``: an inner control point farther (L∞) than tol from the chord's thirds."""
    d1 = np.abs(c[:, 1] - (c[:, 0] + (c[:, 3] - c[:, 0]) / 3.0)).max(axis=1)
    d2 = np.abs(c[:, 2] - (c[:, 0] + (c[:, 3] - c[:, 0]) * (2.0 / 3.0))).max(axis=1)
    return (d1 > tol) | (d2 > tol)


def measure_knots(c: np.ndarray, tol: float = MEASURE_TOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skia's contour measure of cubics [S, 4, 2] (SkContourMeasure, tiny-skia's dash, so resvg's
    and Chromium's dash placement): halve each cubic while it is too curvy (and its t span over
    2^-20); a leaf counts its chord. Returns the knots (cubic, t, measured length cumulative over
    all cubics) sorted by cubic and t, a t = 0 knot first per cubic; within a leaf length is linear
    in t."""
    S = c.shape[0]
    tmax = 1 << 30
    P, cid = c, np.arange(S)
    t0, t1 = np.zeros(S, np.int64), np.full(S, tmax, np.int64)
    leaves = []
    while len(P):
        split = (((t1 - t0) >> 10) != 0) & _too_curvy(P, tol)
        leaf = ~split
        leaves.append((cid[leaf], t1[leaf], np.linalg.norm(P[leaf, 3] - P[leaf, 0], axis=1)))
        Q = P[split]
        ab, bc, cd = (Q[:, 0] + Q[:, 1]) / 2, (Q[:, 1] + Q[:, 2]) / 2, (Q[:, 2] + Q[:, 3]) / 2
        abc, bcd = (ab + bc) / 2, (bc + cd) / 2
        mid = (abc + bcd) / 2
        left = np.stack([Q[:, 0], ab, abc, mid], 1)
        right = np.stack([mid, bcd, cd, Q[:, 3]], 1)
        tm = (t0[split] + t1[split]) >> 1
        P = np.concatenate([left, right])
        cid = np.r_[cid[split], cid[split]]
        t0, t1 = np.r_[t0[split], tm], np.r_[tm, t1[split]]
    lc = np.concatenate([lf[0] for lf in leaves] + [np.arange(S)])
    lt = np.concatenate([lf[1] for lf in leaves] + [np.zeros(S, np.int64)])
    ld = np.concatenate([lf[2] for lf in leaves] + [np.zeros(S)])
    keep = (ld > 0) | (lt == 0)  # Skia skips zero chords: their t range joins the next segment
    lc, lt, ld = lc[keep], lt[keep], ld[keep]
    order = np.lexsort((lt, lc))
    return lc[order], lt[order] / tmax, np.cumsum(ld[order])


def _measure_at(cubics: Any, knots: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray) -> Any:
    """Measured length (differentiable in the control points under torch) at ``x`` = cubic + t: the
    knots' chords re-evaluated on the curve, interpolated linearly in t within a leaf."""
    kc, kt, _ = knots
    kx = kc + kt
    xp = arrays_for(cubics)
    s = 1 - xp.const(kt)
    tt = 1 - s
    w = xp.stack([s * s * s, 3 * s * s * tt, 3 * s * tt * tt, tt * tt * tt], -1)
    K = xp.einsum("kj,kjd->kd", w, cubics[xp.ix(kc)])
    ch = xp.norm(K[1:] - K[:-1], 1) * xp.const(kt[1:] > 0)
    fp = xp.cat([xp.zeros((1,)), xp.cumsum(ch)])
    j = np.clip(np.searchsorted(kx, x, side="left"), 1, len(kx) - 1)
    span = kx[j] - kx[j - 1]
    f = np.clip((x - kx[j - 1]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    jt, ft = xp.ix(j), xp.const(f)
    return fp[jt - 1] + (fp[jt] - fp[jt - 1]) * ft


def _piece(S: np.ndarray, ring: np.ndarray, a: float, b: float, base: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """One dash [a, b] of a ring: (kind, vertex, other vertex, (arc length, ring edge)) rows:
    kind 1 is a point on the edge (vertex → other vertex) at that arc length, 0 a vertex."""
    # (scalar min / max and preallocated rows: this runs once per dash, np.r_ was most of dash())
    top = len(ring) - 2
    ea = min(max(int(S.searchsorted(a, side="right")) - 1, 0), top)
    eb = min(max(int(S.searchsorted(b, side="left")) - 1, 0), top)
    inner = np.arange(ea + 1, eb + 1)  # ring positions strictly inside (a, b)
    inner = inner[(S[inner] > a) & (S[inner] < b)]
    at_end = b >= S[-1]  # clamped to the path's end: the end vertex itself (moves with the path)
    m = len(inner) + 2
    kind, v, w = np.zeros(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64)
    kind[0], kind[-1] = 1, 0 if at_end else 1
    v[0], v[1:-1], v[-1] = ring[ea], ring[inner], ring[-1] if at_end else ring[eb]
    w[0], w[1:-1], w[-1] = ring[ea + 1], ring[inner], ring[-1] if at_end else ring[eb + 1]
    arc, edge = np.zeros(m), np.zeros(m, np.int64)
    arc[0], arc[-1], edge[0], edge[-1] = a, b, base + ea, base + eb
    return kind, v, w, (arc, edge)


def _dash_pieces(S: np.ndarray, ring: np.ndarray, iv: list[tuple[float, float]], merge: bool, a0: int,
                 ring_base: int) -> list[tuple]:
    """The dashes of one ring as _piece rows plus length; with ``merge`` the last and first are one."""
    pieces = []
    for k, (a, b) in enumerate(iv):
        if merge and k == 0:
            continue
        kind, v, w, sv = _piece(S, ring, a, b, ring_base)
        if merge and k == len(iv) - 1:
            a2, b2 = iv[0]
            k2, v2, w2, s2 = _piece(S, ring, a2, b2, ring_base)
            # the ring's end is vertex 0 again: one piece through it (a join there)
            kind = np.r_[kind[:-1], 0, k2[1:]]
            v = np.r_[v[:-1], a0, v2[1:]]
            w = np.r_[w[:-1], a0, w2[1:]]
            sv = (np.r_[sv[0][:-1], 0.0, s2[0][1:]], np.r_[sv[1][:-1], 0, s2[1][1:]])
        pieces.append((kind, v, w, sv, b - a))
    return pieces


def _ring_lengths(P: Any, rings: list[np.ndarray]) -> Any:
    """Arc length at every position of the concatenated ``rings``, from each ring's start, in
    P's arrays (a dash end moves when the path's length before it changes)."""
    xp = arrays_for(P)
    R = np.concatenate(rings)
    rid = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    el = xp.norm(P[xp.ix(R[1:])] - P[xp.ix(R[:-1])], 1)
    el = el * xp.const(rid[1:] == rid[:-1])
    cum = xp.cat([xp.zeros((1,)), xp.cumsum(el)])
    base = np.r_[0, np.cumsum([len(r) for r in rings])[:-1]]
    return cum - cum[xp.ix(base[rid])]


def _dot_dirs(dot_dir: Any, start: np.ndarray, new_dot_edge: list[int], e: Any, safe: Any) -> Any:
    """A zero-length dash takes its edge's direction as dot_dir (round / square caps draw it)."""
    xp = arrays_for(dot_dir)
    pid = np.nonzero(np.asarray(new_dot_edge, np.int64) >= 0)[0]
    if len(pid):  # a zero-length dash: the direction of its edge
        k = xp.ix(start[pid])
        dot_dir = xp.put(dot_dir, pid, e[k] / safe[k][:, None])
    return dot_dir


def dash(pl: Polylines, patterns: list[list[float] | None], offsets: list[float],
         cubics: Any = None) -> Polylines:
    """Cut each polyline with a pattern (px, by polyline) into open dash polylines.

    The pattern is laid along Skia's measured length of the ``cubics`` the polylines were flattened
    from (:func:`measure_knots`, as resvg and Chromium: a chord sum at 0.5 px, up to ~0.5 % shorter
    than the arc on a circle, so dashes sit where theirs do), or along the polyline's own arc
    length when ``cubics`` is None. Dash ends are interpolated on the edges, so they move with the
    control points (differentiable: the measure's chords are re-evaluated in P's arrays). A zero-length
    dash becomes a one-vertex polyline whose dot_dir is its edge's direction (round / square caps
    draw it). On a closed polyline a dash through the start is one piece with the join there."""
    if all(p is None for p in patterns):
        return pl
    P = pl.P
    xp = arrays_for(P)
    Mv = base_m = end_m = None
    if cubics is not None and pl.vseg is not None:
        # Skia's measure at every vertex, each subpath's start and end (P's arrays; numpy copies below)
        cub_t = cubics
        knots = measure_knots(xp.np(cub_t))
        ends = np.r_[pl.cub_first, pl.cub_first + pl.cub_count].astype(np.float64)
        Mall = _measure_at(cub_t, knots, np.r_[pl.vseg + pl.vpar, ends])
        N = len(pl.count)
        Mv, base_m, end_m = Mall[:len(pl.vseg)], Mall[len(pl.vseg):len(pl.vseg) + N], Mall[len(pl.vseg) + N:]
        Mv_n, base_n, end_n = (xp.np(m) for m in (Mv, base_m, end_m))
    # per new polyline: list of "vertex sources": (kind, a, b) kind 0 = original vertex a;
    # kind 1 = point at fraction along edge (vertex a → vertex b) at arc length value
    src_kind: list[np.ndarray] = []
    src_v: list[np.ndarray] = []
    src_w: list[np.ndarray] = []  # other end vertex for interpolated points
    src_s: list[np.ndarray] = []  # (interpolated points) measured length, and its edge in ``rings``
    src_e: list[np.ndarray] = []
    rings: list[np.ndarray] = []
    ring_base = 0  # positions of the rings so far (their lengths' sum)
    ring_pid: list[int] = []
    new_count, new_closed, new_src, new_dot_edge = [], [], [], []
    Pn = xp.np(P)
    for pid in range(len(pl.count)):
        a0, V, closed = int(pl.start[pid]), int(pl.count[pid]), bool(pl.closed[pid])
        pat = patterns[pid]
        verts = np.arange(a0, a0 + V)
        if pat is not None and V < 2:
            continue  # a dashed dot: nothing to dash
        ring = np.r_[verts, a0] if closed else verts  # vertex sequence along the path
        iv: list[tuple[float, float]] | None = None
        if pat is not None:
            if Mv is None:
                S = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(Pn[ring], axis=0), axis=1))]
            else:
                S = np.r_[Mv_n[verts], end_n[pid]] if closed else Mv_n[verts].copy()
                S -= base_n[pid]
            total = float(S[-1])
            iv = dash_intervals(total, list(pat), offsets[pid]) or [(0.0, total)]
        if iv is None or closed and len(iv) == 1 and iv[0][0] <= 0.0 and iv[0][1] >= total:
            src_kind.append(np.zeros(V, np.int64))  # the whole polyline, as it is
            src_v.append(verts)
            src_w.append(verts)
            src_s.append(np.zeros(V))
            src_e.append(np.zeros(V, np.int64))
            new_count.append(V)
            new_closed.append(closed)
            new_src.append(pid)
            new_dot_edge.append(-1)
            continue
        rings.append(ring)
        ring_pid.append(pid)
        merge = closed and len(iv) > 1 and iv[0][0] <= 0.0 and iv[-1][1] >= total

        pieces = _dash_pieces(S, ring, iv, merge, a0, ring_base)
        ring_base += len(ring)
        for kind, v, w, sv, length in pieces:
            if length <= 0.0:  # a dot at the start point, along its edge
                kind, v, w, sv = kind[:1], v[:1], w[:1], (sv[0][:1], sv[1][:1])
                new_dot_edge.append(len(new_src))
            else:
                new_dot_edge.append(-1)
            src_kind.append(kind)
            src_v.append(v)
            src_w.append(w)
            src_s.append(sv[0])
            src_e.append(sv[1])
            new_count.append(len(v))
            new_closed.append(False)
            new_src.append(pid)
    if not new_count:
        empty = np.zeros(0, np.int64)
        return Polylines(P[:0], empty, empty, np.zeros(0, bool), np.zeros(0, bool), empty, P[:0],
                         P[:0], np.zeros(0, bool), P[:0], np.zeros(0, bool))
    kind = np.concatenate(src_kind)
    v = np.concatenate(src_v)
    w = np.concatenate(src_w)
    sv = np.concatenate(src_s)
    se = np.concatenate(src_e)
    vt, wt = xp.ix(v), xp.ix(w)
    e = P[wt] - P[vt]
    ln = xp.norm(e, 1)
    lnn = xp.np(ln)
    safe = xp.where(lnn > 0, ln, 1.0)
    interp = kind == 1
    frac = xp.zeros_like(ln)
    if rings:  # a dash end's fraction of its edge, by the (differentiable) length along the ring
        if Mv is None:
            Mr = _ring_lengths(P, rings)
        else:
            ix = np.concatenate([r if not pl.closed[q] else np.r_[r[:-1], len(Mv) + q]
                                 for r, q in zip(rings, ring_pid, strict=True)])
            rid = np.repeat(ring_pid, [len(r) for r in rings])
            Mr = xp.cat([Mv, end_m])[xp.ix(ix)] - base_m[xp.ix(rid)]
        se_t = xp.ix(se)
        se1 = xp.ix(np.minimum(se + 1, len(Mr) - 1))
        dM = Mr[se1] - Mr[se_t]
        dM = xp.where(xp.np(dM) > 0, dM, 1.0)
        frac = (xp.const(sv) - Mr[se_t]) / dM
    newP = xp.where(interp[:, None], P[vt] + frac[:, None] * e, P[vt])
    count = np.array(new_count, np.int64)
    start = np.r_[0, np.cumsum(count)[:-1]].astype(np.int64)
    orig = kind == 0
    vjoin = np.where(orig, pl.vjoin[v], False)
    tin_ok = np.where(orig, pl.tin_ok[v], False)
    tout_ok = np.where(orig, pl.tout_ok[v], False)
    poly_src = pl.poly_src[np.array(new_src, np.int64)]
    dot_dir = pl.dot_dir[xp.ix(np.array(new_src, np.int64))]
    dot_dir = _dot_dirs(dot_dir, start, new_dot_edge, e, safe)
    return Polylines(newP, start, count, np.array(new_closed, bool), vjoin, poly_src, dot_dir,
                     pl.tin[vt], tin_ok, pl.tout[vt], tout_ok)


def _rot90(v: Any) -> Any:
    return arrays_for(v).stack([-v[..., 1], v[..., 0]], -1)


def _seg_arrays(pl: Polylines) -> dict[str, np.ndarray]:
    """Per vertex: polyline, local index, neighbours (−1 at open ends)."""
    V = len(pl.vjoin)
    vp = np.repeat(np.arange(len(pl.count)), pl.count)
    lv = np.arange(V) - pl.start[vp]
    cnt = pl.count[vp]
    cl = pl.closed[vp]
    nx = np.where(lv + 1 < cnt, np.arange(V) + 1, np.where(cl, pl.start[vp], -1))
    pr = np.where(lv > 0, np.arange(V) - 1, np.where(cl, pl.start[vp] + cnt - 1, -1))
    return {"vp": vp, "lv": lv, "cnt": cnt, "closed": cl, "nx": nx, "pr": pr}


# One function on purpose: joins, ends, dots and the contour closing all share the same ~20
# per-vertex arrays (directions, half widths, contour / part / vertex keys) and the put/key
# accumulators; split, each phase would take a dozen of them through its signature.
def expand(pl: Polylines, h: Any, join: np.ndarray, cap: np.ndarray, ml: np.ndarray, drop_zero: bool = True
           ) -> tuple[Any, np.ndarray]:
    """Outline lines [M, 4] (x0 y0 x1 y1, pixel space) and each line's stroke index (poly_src).

    ``h`` [N] half widths per polyline (pl.P's arrays: differentiable under torch); ``join``,
    ``cap`` codes and miter limits ``ml`` per polyline. Lines of zero length are dropped unless
    ``drop_zero`` is False (the shader stage keeps them: they cover nothing)."""
    P = pl.P
    xp = arrays_for(P)
    a = _seg_arrays(pl)
    vp, lv, cnt, nx, pr = a["vp"], a["lv"], a["cnt"], a["nx"], a["pr"]
    V = len(vp)
    hn = xp.np(h)
    pts: list[Any] = []
    keys: list[np.ndarray] = []

    def key(contour: np.ndarray, part: int | np.ndarray, vkey: np.ndarray, jkey: np.ndarray) -> np.ndarray:
        return (np.asarray(contour, np.int64) << 42) + (np.asarray(part, np.int64) << 40) + \
            (np.asarray(vkey, np.int64) << 10) + np.asarray(jkey, np.int64)

    def put(p: Any, k: np.ndarray) -> None:
        if len(k):
            pts.append(p)
            keys.append(k)

    ti = xp.ix

    # edge directions
    has_out = nx >= 0
    vo = np.nonzero(has_out)[0]
    d_out = xp.zeros((V, 2))
    len_out = np.zeros(V)
    if len(vo):
        e = P[ti(nx[vo])] - P[ti(vo)]
        ln = xp.norm(e, 1)
        d_out = xp.put(d_out, vo, e / ln[:, None])
        len_out[vo] = xp.np(ln)
    d_chord_in = d_out[ti(np.maximum(pr, 0))] if V else d_out
    d_in = d_chord_in
    if pl.tin is not None and pl.tin_ok.any():
        d_in = xp.where(pl.tin_ok[:, None], pl.tin, d_chord_in)
    if pl.tout is not None and pl.tout_ok.any():
        d_out = xp.where((pl.tout_ok & has_out)[:, None], pl.tout, d_out)
    hv_t = h[ti(vp)] if V else xp.zeros((0,))
    hv = hn[vp] if V else np.zeros(0)
    multi = cnt > 1
    interior = multi & (pr >= 0) & (nx >= 0)
    start_v = multi & (pr < 0)
    end_v = multi & (nx < 0)
    contour_l = 2 * vp
    contour_r = np.where(a["closed"], 2 * vp + 1, 2 * vp)
    part_r = np.where(a["closed"], 0, 2)
    vkey_r = cnt - 1 - lv

    # ---- interior vertices: joins
    iv = np.nonzero(interior)[0]
    if len(iv):
        da, db = d_in[ti(iv)], d_out[ti(iv)]
        cos = (da * db).sum(1)
        sin = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
        phi = xp.atan2(sin, cos)
        phn = xp.np(phi)
        ap = np.abs(phn)
        h_i = hv[iv]
        s_out = np.where(phn > 0, -1.0, 1.0)
        na, nb = _rot90(da), _rot90(db)
        # outer kind
        cos_half = np.cos(ap / 2)
        ratio = 1.0 / np.maximum(cos_half, 1e-300)
        jn = join[vp[iv]]
        mlim = ml[vp[iv]]
        k_arc = np.clip(np.ceil(ap / _arc_step(h_i)), 1, MAX_ARC).astype(np.int64)
        smooth = ~pl.vjoin[iv]
        outer = np.where(jn == 2, _ARC, np.where(jn == 3, _BEVEL, np.where(
            ratio <= mlim, _MITER, np.where(jn == 1, _CLIP, _BEVEL))))
        outer = np.where(smooth, np.where((ap < _miter_step(h_i)) & (ap < np.pi / 2), _MITER, _ARC), outer)
        k_arc = np.where(outer == _BEVEL, 1, k_arc)
        outer = np.where(outer == _BEVEL, _ARC, outer)
        # inner kind: intersection point where safe, else pivot
        x_ok = ap <= X_MAX_TURN
        reach = np.maximum(np.abs(np.sin(phn)), np.tan(np.minimum(ap, X_MAX_TURN) / 2))
        sig = np.where(x_ok, h_i * reach, 0.0)
        sig_all = np.zeros(V)
        sig_all[iv] = sig
        len_a = len_out[pr[iv]]
        len_b = len_out[iv]
        sig_prev = sig_all[pr[pr[iv]]] * (pr[pr[iv]] >= 0)
        sig_next = sig_all[nx[nx[iv]]] * (nx[nx[iv]] >= 0)
        safe = x_ok & (len_a >= sig + sig_prev) & (len_b >= sig + sig_next)
        inner = np.where(safe, _MITER, _PIVOT)
        Pv = P[ti(iv)]
        hvi = hv_t[ti(iv)][:, None]

        for side_sign in (1.0, -1.0):  # +1: left (+n) side, −1: right side
            is_outer = s_out == side_sign
            kind = np.where(is_outer, outer, inner)
            s_t = side_sign
            if side_sign > 0:
                cont, part, vk = contour_l[iv], np.zeros(len(iv), np.int64), lv[iv]
            else:
                cont, part, vk = contour_r[iv], part_r[iv], vkey_r[iv]

            def jk(j: np.ndarray, side_sign: float = side_sign) -> np.ndarray:
                return j if side_sign > 0 else 1023 - j

            m = np.nonzero(kind == _MITER)[0]
            if len(m):
                mt = ti(m)
                off = (na[mt] + nb[mt]) / (1 + cos[mt])[:, None]
                z = np.zeros(len(m), np.int64)
                put(Pv[mt] + hvi[mt] * s_t * off, key(cont[m], part[m], vk[m], jk(z)))
            m = np.nonzero(kind == _PIVOT)[0]
            if len(m):
                mt = ti(m)
                trio = xp.stack([s_t * na[mt], xp.zeros_like(na[mt]), s_t * nb[mt]], 1)  # [m, 3, 2]
                p3 = Pv[mt][:, None] + hvi[mt][:, None] * trio
                j = np.tile(np.arange(3), len(m))
                put(p3.reshape(-1, 2), key(np.repeat(cont[m], 3), np.repeat(part[m], 3), np.repeat(vk[m], 3),
                                           jk(j)))
            m = np.nonzero(kind == _CLIP)[0]
            if len(m):
                mt = ti(m)
                c = cos[mt]
                ch = xp.sqrt(xp.clamp_min((1 + c) / 2, 1e-24))
                sh = xp.sqrt(xp.clamp_min((1 - c) / 2, 1e-24))
                mlt = xp.const(mlim[m])
                t = ((mlt - ch) / sh)[:, None]
                c1 = s_t * na[mt] + t * da[mt]
                c2 = s_t * nb[mt] - t * db[mt]
                p2 = Pv[mt][:, None] + hvi[mt][:, None] * xp.stack([c1, c2], 1)
                j = np.tile(np.arange(2), len(m))
                put(p2.reshape(-1, 2), key(np.repeat(cont[m], 2), np.repeat(part[m], 2), np.repeat(vk[m], 2),
                                           jk(j)))
            m = np.nonzero(kind == _ARC)[0]
            if len(m):
                k = k_arc[m]
                rep = np.repeat(np.arange(len(m)), k + 1)
                j = np.arange(int((k + 1).sum())) - np.repeat(np.cumsum(k + 1) - (k + 1), k + 1)
                rt = ti(m[rep])
                frac = xp.const(j / k[rep])
                th = phi[rt] * frac
                nn = na[rt]
                u = nn * xp.cos(th)[:, None] + _rot90(nn) * xp.sin(th)[:, None]
                put(Pv[rt] + hvi[rt] * s_t * u,
                    key(cont[m[rep]], part[m[rep]], vk[m[rep]], jk(j)))

    # ---- open ends: offset end points and caps
    def cap_points(v: np.ndarray, d: Any, at_end: bool) -> None:
        """Cap between the two offset end points at vertex v (end: left → right, start: right → left)."""
        if not len(v):
            return
        c = cap[vp[v]]
        n = _rot90(d)
        Pv, hh = P[ti(v)], hv_t[ti(v)][:, None]
        sgn = 1.0 if at_end else -1.0
        part = 1 if at_end else 3
        cont = contour_l[v]
        sq = np.nonzero(c == 2)[0]
        if len(sq):
            st = ti(sq)
            two = xp.stack([sgn * n[st] + sgn * d[st], -sgn * n[st] + sgn * d[st]], 1)
            pp = Pv[st][:, None] + hh[st][:, None] * two
            put(pp.reshape(-1, 2), key(np.repeat(cont[sq], 2), part, np.zeros(2 * len(sq), np.int64),
                                       np.tile(np.arange(2), len(sq))))
        rd = np.nonzero(c == 1)[0]
        if len(rd):
            k = np.clip(np.ceil(np.pi / _arc_step(hv[v[rd]])), 2, MAX_ARC).astype(np.int64)
            rep = np.repeat(np.arange(len(rd)), k - 1)
            j = 1 + np.arange(int((k - 1).sum())) - np.repeat(np.cumsum(k - 1) - (k - 1), k - 1)
            th = xp.const(np.pi * j / k[rep])
            rt = ti(rd[rep])
            u = sgn * (n[rt] * xp.cos(th)[:, None] + d[rt] * xp.sin(th)[:, None])
            put(Pv[rt] + hh[rt] * u, key(cont[rd[rep]], part, np.zeros(len(rep), np.int64), j))

    # open ends: the start caps along the outgoing direction, the end caps along the incoming one
    for ends, dirs, at_end in ((start_v, d_out, False), (end_v, d_in, True)):
        ev = np.nonzero(ends)[0]
        if len(ev):
            d = dirs[ti(ev)]
            n = _rot90(d)
            Pv, hh = P[ti(ev)], hv_t[ti(ev)][:, None]
            put(Pv + hh * n, key(contour_l[ev], 0, lv[ev], np.zeros(len(ev), np.int64)))
            put(Pv - hh * n, key(contour_l[ev], 2, vkey_r[ev], np.zeros(len(ev), np.int64)))
            cap_points(ev, d, at_end=at_end)
    # ---- dots: one-vertex polylines with round or square caps
    dv = np.nonzero((cnt == 1) & (cap[vp] != 0))[0] if V else np.zeros(0, np.int64)
    if len(dv):
        d = pl.dot_dir[ti(vp[dv])]
        n = _rot90(d)
        Pv, hh = P[ti(dv)], hv_t[ti(dv)][:, None]
        put(Pv + hh * n, key(contour_l[dv], 0, np.zeros(len(dv), np.int64), np.zeros(len(dv), np.int64)))
        put(Pv - hh * n, key(contour_l[dv], 2, np.zeros(len(dv), np.int64), np.zeros(len(dv), np.int64)))
        cap_points(dv, d, at_end=True)
        cap_points(dv, d, at_end=False)

    if not pts:
        return xp.zeros((0, 4)), np.zeros(0, np.int64)
    allp = xp.cat(pts, 0)
    allk = np.concatenate(keys)
    order = np.argsort(allk, kind="stable")
    sk = allk[order]
    cont = sk >> 42
    first = np.r_[True, cont[1:] != cont[:-1]]
    cstart = np.maximum.accumulate(np.where(first, np.arange(len(sk)), 0))
    last = np.r_[cont[1:] != cont[:-1], True]
    nxt = np.where(last, cstart, np.arange(len(sk)) + 1)
    p0 = allp[ti(order)]
    p1 = p0[ti(nxt)]
    lines = xp.cat([p0, p1], 1)
    ln = xp.np(lines)
    nz = (ln[:, 0] != ln[:, 2]) | (ln[:, 1] != ln[:, 3]) | (not drop_zero)
    line_poly = (cont >> 1)[nz]  # contour = 2·polyline (+1 for a closed one's right side)
    return lines[ti(np.nonzero(nz)[0])], pl.poly_src[line_poly]


def _linear(M: np.ndarray, p: Any) -> Any:
    """M @ p for points p [..., 2], written elementwise: BLAS matmuls of numpy and torch round
    differently (fused multiply-adds), elementwise products and sums the same."""
    x, y = p[..., 0], p[..., 1]
    m = [[float(v) for v in row] for row in M]
    return arrays_for(p).stack([x * m[0][0] + y * m[0][1], x * m[1][0] + y * m[1][1]], -1)


STROKE_BUFFERS = ("vtx", "vtx_tin", "vtx_tout", "vtx_flags", "vtx_poly", "poly_info", "poly_param")


def shader_defines(pass_: int) -> dict[str, int | float]:
    """The numbers of this module that ``stroke_expand.comp`` needs (written once, here)."""
    return {"PASS": pass_, "STROKE_MAX_ARC": MAX_ARC, "STROKE_X_MAX_TURN": float(X_MAX_TURN),
            "JOIN_MITER_CLIP": JOIN_MITER_CLIP, "JOIN_ROUND": JOIN_ROUND, "JOIN_BEVEL": JOIN_BEVEL}


def stage_inputs(pl: Polylines, h: Any, join: np.ndarray, cap: np.ndarray, ml: np.ndarray
                 ) -> dict[str, np.ndarray]:
    """The buffers of ``shaders/stroke_expand.comp`` (float32 / int32) from flattened polylines."""
    xp = arrays_for(pl.P)
    V = len(pl.vjoin)

    def f32(x: Any, shape: tuple[int, ...]) -> np.ndarray:
        return np.zeros(shape, np.float32) if x is None else np.asarray(xp.host(x), np.float32).reshape(shape)

    flags = pl.vjoin.astype(np.int32)
    if pl.tin_ok is not None:
        flags |= 2 * pl.tin_ok.astype(np.int32)
    if pl.tout_ok is not None:
        flags |= 4 * pl.tout_ok.astype(np.int32)
    N = len(pl.count)
    info = np.stack([pl.start, pl.count, pl.closed.astype(np.int64),
                     np.asarray(join, np.int64) | (np.asarray(cap, np.int64) << 8)], 1).astype(np.int32)
    param = np.concatenate([np.asarray(xp.host(h), np.float32).reshape(N, 1),
                            np.asarray(ml, np.float32).reshape(N, 1), f32(pl.dot_dir, (N, 2))], 1)
    return {"vtx": f32(pl.P, (V, 2)), "vtx_tin": f32(pl.tin, (V, 2)), "vtx_tout": f32(pl.tout, (V, 2)),
            "vtx_flags": flags.reshape(V), "vtx_poly": np.repeat(np.arange(N, dtype=np.int32), pl.count),
            "poly_info": info.reshape(N, 4), "poly_param": param.reshape(N, 4)}


def stroke_offsets(vtx_count: np.ndarray, poly_info: np.ndarray) -> tuple[np.ndarray, int]:
    """First point of each vertex's blocks [V, 4] (left, end cap, right, start cap) and the total.

    A polyline's points run: the left blocks by vertex, the end cap, the right blocks backwards,
    the start cap (as ``expand``'s contour keys sort them); the exclusive sums between the
    shader's count and emit passes."""
    c = np.asarray(vtx_count, np.int64).reshape(-1, 4)
    info = np.asarray(poly_info, np.int64).reshape(-1, 4)
    vp = np.repeat(np.arange(len(info)), info[:, 1])
    sums = np.zeros((len(info), 4), np.int64)
    np.add.at(sums, vp, c)
    base = np.cumsum(sums.sum(1)) - sums.sum(1)
    first = info[:, 0]
    excl = np.cumsum(c, 0) - c  # over all vertices; minus the polyline's own start
    start_excl = excl[first] if len(first) else np.zeros((0, 4), np.int64)
    within = excl - start_excl[vp]  # exclusive sums inside each polyline
    after = sums[vp] - within - c  # right blocks run backwards: what comes after the vertex
    b = base[vp]
    off = np.stack([b + within[:, 0], b + sums[vp, 0] + within[:, 1],
                    b + sums[vp, 0] + sums[vp, 1] + after[:, 2],
                    b + sums[vp, 0] + sums[vp, 1] + sums[vp, 2] + within[:, 3]], 1)
    return off.astype(np.int32), int(sums.sum())


def stroke_expand(vtx: np.ndarray, vtx_tin: np.ndarray, vtx_tout: np.ndarray, vtx_flags: np.ndarray,
                  vtx_poly: np.ndarray, poly_info: np.ndarray, poly_param: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """Numpy twin of ``shaders/stroke_expand.comp``: the outline lines [T, 4] of every polyline,
    zero-length ones kept, in contour order, and each line's polyline (:func:`expand` itself)."""
    info = np.asarray(poly_info, np.int64).reshape(-1, 4)
    param = np.asarray(poly_param).reshape(-1, 4)
    fl = np.asarray(vtx_flags, np.int64)
    pl = Polylines(np.asarray(vtx), info[:, 0], info[:, 1], info[:, 2] != 0, (fl & 1) != 0,
                   np.arange(len(info), dtype=np.int64), param[:, 2:4], np.asarray(vtx_tin), (fl & 2) != 0,
                   np.asarray(vtx_tout), (fl & 4) != 0)
    lines, poly = expand(pl, param[:, 0], info[:, 3] & 255, info[:, 3] >> 8, param[:, 1].astype(np.float64),
                         drop_zero=False)
    return {"lines": lines, "line_poly": poly.astype(np.int32)}


def straight_cubics(lines: Any) -> Any:
    """Lines [M, 4] → exact straight cubics [M, 8] (handles at 1/3 and 2/3)."""
    p0, p1 = lines[:, 0:2], lines[:, 2:4]
    return arrays_for(lines).cat([p0, p0 + (p1 - p0) / 3, p0 + (p1 - p0) * (2.0 / 3.0), p1], 1)


def expand_packed(packed: dict[str, Any], scene: Any, scale: float, defer: bool = False) -> dict[str, Any]:
    """Replace every stroke item of pack's buffers by a nonzero fill item of its outline.

    Items keep their index, colour, paint and path; a stroke item's segments become its outline
    lines as straight cubics flagged STRAIGHT, its width 0 (the width's gradient flows through
    the outline points). Runs on pack's torch buffers (autograd) and on ``pack_arrays``' numpy
    ones (the forward path) alike.

    ``defer`` (numpy buffers, the shader backend's forward): the outlines are left to the shader
    stage (``stroke_expand.comp``): stroke items get no segments, and ``out["strokes"]`` holds the
    stage's inputs (:func:`stage_inputs`), ``out["stroke_item"]`` each polyline's item. Not with a
    non-uniform stroke transform (the stage has no map back): those scenes expand here."""
    xp = arrays_for(packed["cubics"])
    items = xp.host(packed["items"])
    kinds = items[:, 0]
    sk = np.nonzero(kinds == KIND_STROKE)[0]
    if not len(sk):
        return packed
    seg_item = xp.host(packed["seg_item"]).astype(np.int64)
    cubics = packed["cubics"]
    n_items = items.shape[0]
    seg_count = np.bincount(seg_item, minlength=n_items)
    seg_off = np.r_[0, np.cumsum(seg_count)[:-1]]
    spans: list[tuple[int, int, bool, int]] = []
    join, cap, ml = [], [], []
    item_path = xp.host(packed["item_path"])
    width_np = xp.np(packed["item_width"])
    patterns: list[list[float] | None] = []
    offsets: list[float] = []
    aniso: list[tuple[int, int, tuple[float, float, float, float]]] = []  # (stroke, item, a b c d)
    for si, k in enumerate(sk.tolist()):
        path = scene.paths[int(item_path[k])]
        st = path.stroke
        m = stroke_transform(path)
        if m is not None:
            aniso.append((si, k, m))
        at = int(seg_off[k])
        for nseg, closed in zip(path.segments, path.closed, strict=True):
            if nseg > 0:
                spans.append((at, nseg, bool(closed), si))
            at += nseg
        join.append(JOINS.get(st.linejoin, 0))
        cap.append(CAPS.get(st.linecap, 0))
        ml.append(max(float(st.miterlimit), 1.0))
        pat = st.dasharray
        ok = pat is not None and len(pat) > 0 and all(v >= 0 for v in pat) and sum(pat) > 0
        patterns.append([float(v) * scale for v in pat] if ok else None)
        offsets.append(float(st.dashoffset) * scale)
    h_src = width_np[sk] / 2
    cub = cubics.reshape(-1, 4, 2)
    fwd: dict[int, np.ndarray] = {}
    if aniso:  # non-uniform strokes: expanded in the preimage of their map, one width there
        cub = xp.copy(cub)
        for si, k, (a, b, c, d) in aniso:
            A = np.array([[a, c], [b, d]])
            rows = slice(int(seg_off[k]), int(seg_off[k] + seg_count[k]))
            cub[rows] = _linear(np.linalg.inv(A), cub[rows])
            fwd[si] = A
    pl = flatten(cub, spans, h_src)
    if any(p is not None for p in patterns):
        pl = dash(pl, [patterns[i] for i in pl.poly_src], [offsets[i] for i in pl.poly_src], cub)
    h = packed["item_width"][xp.ix(sk)] / 2
    args = (pl, h[xp.ix(pl.poly_src)], np.array(join, np.int64)[pl.poly_src],
            np.array(cap, np.int64)[pl.poly_src], np.array(ml)[pl.poly_src])
    defer = defer and not fwd
    if defer:
        lines, line_src = xp.zeros((0, 4)), np.zeros(0, np.int64)
    else:
        lines, line_src = expand(*args)
    for si, A in fwd.items():  # the outline back through the map
        sel = np.nonzero(line_src == si)[0]
        seg = _linear(A, lines[xp.ix(sel)].reshape(-1, 2, 2))
        lines = xp.put(lines, sel, seg.reshape(-1, 4))
    order = np.argsort(line_src, kind="stable")
    lines = lines[xp.ix(order)]
    line_src = line_src[order]
    out_count = seg_count.copy()
    out_count[sk] = np.bincount(line_src, minlength=len(sk))
    # new cubics: fills keep their rows, strokes get their outline, all in item order
    is_fill_seg = kinds[seg_item] != KIND_STROKE
    fill_rows = np.nonzero(is_fill_seg)[0]
    stroke_cub = straight_cubics(lines)
    both = xp.cat([cubics[xp.ix(fill_rows)], stroke_cub], 0)
    new_item = np.repeat(np.arange(n_items), out_count)
    src_index = np.empty(len(new_item), np.int64)
    is_stroke_new = kinds[new_item] == KIND_STROKE
    src_index[~is_stroke_new] = np.arange(len(fill_rows))
    src_index[is_stroke_new] = len(fill_rows) + np.arange(len(line_src))
    new_cubics = both[xp.ix(src_index)]
    flags = np.zeros(len(new_item), np.int32)
    flags[is_stroke_new] = STRAIGHT
    new_items = items.copy()
    new_items[sk, 0] = 0
    new_items[sk, 2] = [ITEM_ALIASED if aliased(scene.paths[int(item_path[k])]) else 0 for k in sk]
    width = packed["item_width"] * xp.const(kinds != KIND_STROKE)
    out = dict(packed)
    out.update({
        "cubics": new_cubics,
        "seg_item": xp.wrap(new_item.astype(np.int32)),
        "seg_flags": xp.wrap(flags),
        "items": xp.wrap(new_items),
        "item_width": width,
    })
    if defer:
        out["strokes"] = stage_inputs(*args)
        out["stroke_item"] = sk[pl.poly_src].astype(np.int32)
    return out


def outline_area(lines: np.ndarray) -> float:
    """Signed shoelace area of a line soup (Σ over lines of the trapezoid term)."""
    ln = np.asarray(lines, np.float64)
    return float(0.5 * np.sum(ln[:, 0] * ln[:, 3] - ln[:, 2] * ln[:, 1]))

