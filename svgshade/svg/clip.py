"""``clip-path`` by geometry: the clipped fill (and stroke outline) intersected with the clip region.

The Scene has no clipping, so a clipped element is replaced by its visible part: Skia's path ops
(the optional ``skia-pathops`` package) intersect the element's fill region with the union of the
clipPath's shapes; a clipped stroke is first turned into its outline (a filled region) and then
intersected, so it becomes a filled path with the stroke's colour. The results are cubic outlines
again (Skia splits the curves at the intersections; it computes in float32). Without
skia-pathops, clip-path is skipped with a warning as before.
"""

from __future__ import annotations

from typing import Any

from .shapes import Subpath, _Builder

# The optional dependency, imported by the first clip (most files have none, and the import is
# ~10 ms of a 0.5 s one-file ``svgshade render``); every function using it calls available() first.
pathops: Any = None
_looked = False

# What a failed path operation raises (caught by the loader, which then draws unclipped with a warning).
ClipError: tuple[type[BaseException], ...] = (ValueError, OverflowError)


def available() -> bool:
    global pathops, ClipError, _looked
    if not _looked:
        try:
            import pathops as ops
        except ImportError:  # pragma: no cover - depends on the environment
            ops = None
        if ops is not None:
            pathops = ops
            ClipError = (ops.PathOpsError, ops.UnsupportedVerbError, ValueError, OverflowError)
        _looked = True
    return pathops is not None


def to_skia(subpaths: list[Subpath], evenodd: bool, close_open: bool = True) -> Any:
    """A pathops.Path of cubic subpaths (points already in root user space)."""
    available()
    p = pathops.Path()
    for pts, closed in subpaths:
        k = pts.shape[0]
        n = k // 3
        if n == 0:
            continue
        p.moveTo(float(pts[0, 0]), float(pts[0, 1]))
        for j in range(n):
            c1, c2, e = pts[3 * j + 1], pts[3 * j + 2], pts[(3 * j + 3) % k]
            p.cubicTo(float(c1[0]), float(c1[1]), float(c2[0]), float(c2[1]), float(e[0]), float(e[1]))
        if closed or close_open:
            p.close()
    p.fillType = pathops.FillType.EVEN_ODD if evenodd else pathops.FillType.WINDING
    return p


def from_skia(path: Any) -> tuple[list[Subpath], bool]:
    """Closed cubic subpaths of a pathops.Path, and whether its fill type is even-odd."""
    available()
    path.convertConicsToQuads()
    b = _Builder()
    for verb, pts in path.segments:
        if verb == "moveTo":
            b.move(pts[0])
        elif verb == "lineTo":
            b.line(pts[0])
        elif verb == "curveTo":
            b.cubic(pts[0], pts[1], pts[2])
        elif verb == "qCurveTo":
            _quads(b, tuple(pts))
        elif verb in ("closePath", "endPath"):
            b.close()
    b.flush(False)
    subs = [(p, c) for p, c in b.subpaths if c and p.shape[0] >= 3]
    evenodd = path.fillType in (pathops.FillType.EVEN_ODD, pathops.FillType.INVERSE_EVEN_ODD)
    return subs, evenodd


def _quads(b: _Builder, pts: tuple) -> None:
    """A pen-protocol qCurveTo: off-curve points with implied on-curve midpoints. A last point of
    None is a closed contour of off-curve points only (no on-curve point at all), which starts
    at the midpoint of its last and first points."""
    if pts[-1] is not None:
        for off, on in pathops.decompose_quadratic_segment(pts):
            b.quad(off, on)
        return
    offs = pts[:-1]
    if not offs:
        return
    mid = [((offs[i][0] + offs[(i + 1) % len(offs)][0]) / 2, (offs[i][1] + offs[(i + 1) % len(offs)][1]) / 2)
           for i in range(len(offs))]
    b.move(mid[-1])
    for off, on in zip(offs, mid, strict=True):
        b.quad(off, on)


def union(paths: list[Any]) -> Any:
    """The union of clip shapes (each with its own clip-rule)."""
    available()
    if not paths:
        return pathops.Path()
    out = paths[0]
    for p in paths[1:]:
        out = pathops.op(out, p, pathops.PathOp.UNION)
    return out


def intersect(a: Any, b: Any) -> Any:
    available()
    return pathops.op(a, b, pathops.PathOp.INTERSECTION)


# Skia's stroker approximates the offset curves within a fixed tolerance in path units (its
# resScale is 1 here), far too coarse where a unit is several pixels (an <image>'s SVG scaled
# up, a small viewBox): the outline is computed on the path scaled to this relative tolerance.
STROKE_REL_TOL = 1e-5


def stroke_outline(subpaths: list[Subpath], width: float, cap: str, join: str, miterlimit: float) -> Any:
    """The filled outline of a stroke, in the same space as ``subpaths``, within
    ``STROKE_REL_TOL`` of the path's extent."""
    p = to_skia(subpaths, False, close_open=False)
    x0, y0, x1, y1 = p.bounds
    extent = max(x1 - x0, y1 - y0, width)
    if not extent > 0.0:
        return pathops.Path()
    k = min(max(0.25 / (STROKE_REL_TOL * extent), 1.0), 1e6)
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    p = p.transform(k, 0.0, 0.0, k, -cx * k, -cy * k)
    caps = {"butt": pathops.LineCap.BUTT_CAP, "round": pathops.LineCap.ROUND_CAP,
            "square": pathops.LineCap.SQUARE_CAP}
    joins = {"miter": pathops.LineJoin.MITER_JOIN, "round": pathops.LineJoin.ROUND_JOIN,
             "bevel": pathops.LineJoin.BEVEL_JOIN}
    p.stroke(float(width) * k, caps[cap], joins.get(join, pathops.LineJoin.MITER_JOIN), float(miterlimit))
    p.convertConicsToQuads()
    return p.transform(1.0 / k, 0.0, 0.0, 1.0 / k, cx, cy)
