"""Stage 1, numpy twin of ``tessellate_count.comp`` (:func:`tessellate_count`) and
``tessellate_emit.comp`` (:func:`tessellate_emit`); :func:`tessellate` runs both.

Flattens each cubic into ``n`` line segments, ``n`` chosen from Wang's bound so that the chord
error stays under ``TOL`` pixels. The forward pass decides ``n``; backward reuses the same lines.
"""

from __future__ import annotations

import numpy as np

from .contract import LINE_END_CAP, LINE_START_CAP, SEG_STRAIGHT, TESS_MAX, TESS_MIN_SPLIT_CHORD, TESS_TOL

TOL = TESS_TOL  # px, maximum chord error
MAX_LINES = TESS_MAX
MIN_SPLIT_CHORD = TESS_MIN_SPLIT_CHORD  # px: cubics this long get two lines or more
STRAIGHT = SEG_STRAIGHT  # seg_flags bit: an exact-stroke outline line, one line each


def float_dtype(a: np.ndarray) -> type:
    """The float dtype the twin computes in: float64 stays float64 (for finite differences)."""
    return np.float64 if np.asarray(a).dtype == np.float64 else np.float32


def tessellate_count(cubics: np.ndarray, seg_flags: np.ndarray) -> np.ndarray:
    """Lines per cubic: ``clamp(ceil(sqrt(0.75·M/TOL)), 1, 64)``, at least 2 when the chord
    |P3 − P0| ≥ 2 px (with one line, B(0) and B(1) give the handles no gradient at all); 1 where
    M is NaN, and 1 for a STRAIGHT outline line of an expanded stroke (it is already flat)."""
    c = np.asarray(cubics, dtype=np.float64).reshape(-1, 4, 2)
    with np.errstate(invalid="ignore", over="ignore"):
        dd1 = np.linalg.norm(c[:, 0] - 2.0 * c[:, 1] + c[:, 2], axis=1)
        dd2 = np.linalg.norm(c[:, 1] - 2.0 * c[:, 2] + c[:, 3], axis=1)
        m = np.maximum(dd1, dd2)
        n = np.ceil(np.sqrt(0.75 * m / TOL))
        chord = np.linalg.norm(c[:, 3] - c[:, 0], axis=1)
        n = np.where(chord >= MIN_SPLIT_CHORD, np.maximum(n, 2.0), n)
    n = np.where(np.isnan(m), 1.0, n)
    n = np.where((np.asarray(seg_flags, dtype=np.int32).reshape(-1) & STRAIGHT) != 0, 1.0, n)
    return np.clip(n, 1, MAX_LINES).astype(np.int32)


def bernstein(t: np.ndarray) -> np.ndarray:
    """Cubic Bernstein weights [N, 4] at parameters t [N]."""
    s = 1.0 - t
    return np.stack([s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t], axis=-1)


def tessellate(cubics: np.ndarray, seg_flags: np.ndarray, width: int, height: int) -> dict[str, np.ndarray]:
    """Cubics [S, 8] (pixel space) → lines [L, 4] with their segment, parameters and cap flags."""
    c = np.asarray(cubics, dtype=float_dtype(cubics)).reshape(-1, 8)
    seg_count = tessellate_count(c, seg_flags)
    line_offset = np.zeros(c.shape[0], dtype=np.int32)
    if c.shape[0]:
        line_offset[1:] = np.cumsum(seg_count[:-1], dtype=np.int64).astype(np.int32)
    return {"seg_count": seg_count, "line_offset": line_offset,
            **tessellate_emit(c, seg_flags, seg_count, line_offset)}


def tessellate_emit(cubics: np.ndarray, seg_flags: np.ndarray, seg_count: np.ndarray,
                    line_offset: np.ndarray) -> dict[str, np.ndarray]:
    """The lines of each cubic at ``line_offset`` (exclusive sum of ``seg_count``): lines [L, 4],
    line_seg [L], line_t [L, 2] and line_flags [L] (cap bits on a subpath's first / last line)."""
    dt = float_dtype(cubics)
    c = np.asarray(cubics, dtype=dt).reshape(-1, 8)
    flags = np.asarray(seg_flags, dtype=np.int32).reshape(-1)
    seg_count = np.asarray(seg_count, dtype=np.int32)
    line_offset = np.asarray(line_offset, dtype=np.int32)
    s_count = c.shape[0]
    total = int(seg_count.sum())
    line_seg = np.repeat(np.arange(s_count, dtype=np.int32), seg_count)
    i = (np.arange(total, dtype=np.int64) - line_offset[line_seg]).astype(dt)
    n = seg_count[line_seg].astype(dt)
    t0 = i / n
    t1 = (i + 1) / n
    pts = c.reshape(-1, 4, 2)[line_seg]  # [L, 4, 2]
    b0 = bernstein(t0).astype(dt)
    b1 = bernstein(t1).astype(dt)
    p0 = np.einsum("lk,lkd->ld", b0, pts)
    p1 = np.einsum("lk,lkd->ld", b1, pts)
    first = i == 0
    last = i == n - 1
    # The ends are the control points exactly (Bernstein sums need not round to them).
    p0[first] = pts[first, 0]
    p1[last] = pts[last, 3]
    lines = np.concatenate([p0, p1], axis=1).astype(dt)
    lf = flags[line_seg] if total else np.zeros(0, np.int32)
    line_flags = np.where(first, lf & LINE_START_CAP, 0) | np.where(last, lf & LINE_END_CAP, 0)
    line_flags = line_flags.astype(np.int32)
    line_t = np.stack([t0, t1], axis=1).astype(dt)
    return {
        "lines": lines.reshape(-1, 4),
        "line_seg": line_seg,
        "line_t": line_t.reshape(-1, 2),
        "line_flags": line_flags,
    }
