"""pydiffvg shapes and groups → an svgshade Scene in pixel space, in torch so autograd reaches them.

Circles, ellipses and rects become cubic control points computed from their parameters, paths
and polygons are degree-elevated to cubics through fixed linear weights, and ``shape_to_canvas``
and the canvas → output scaling are applied as torch ops. Strokes are diffvg's: round caps and
joins, width ``2 * stroke_width``. A per-point ``stroke_width`` (a Path "thickness") is drawn as
pieces of constant width: each segment is split in ``THICKNESS_PIECES`` by de Casteljau (linear
in the points) and each piece stroked with the thickness curve's value at its middle; the pieces
are separate strokes, so a translucent variable-width stroke shows its overlaps at the joins.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import torch

from ..errors import InputError
from ..scene import Canvas, Gradient, GradientStop, Path, Scene, Stroke
from . import color as _color
from . import shape as _shape

THICKNESS_PIECES = 4
_K = 4.0 * (math.sqrt(2.0) - 1.0) / 3.0
# unit circle as 4 cubic quarter arcs, closed (12 points), starting at (1, 0), counter-clockwise in y-down
_UNIT_CIRCLE = torch.tensor([
    [1, 0], [1, _K], [_K, 1], [0, 1], [-_K, 1], [-1, _K],
    [-1, 0], [-1, -_K], [-_K, -1], [0, -1], [_K, -1], [1, -_K],
], dtype=torch.float64)


@dataclass
class PaintRef:
    """A gradient paint the drop-in differentiates itself (the rasterizer's paints are forward only)."""

    kind: str  # "linear" | "radial"
    a: torch.Tensor  # begin or center, pixel space [2]
    b: torch.Tensor  # end or radius, pixel space [2]
    offsets: torch.Tensor  # [N]
    stop_colors: torch.Tensor  # [N, 4]
    path_index: int = 0
    stroke: bool = False


@dataclass
class Converted:
    scene: Scene
    paints: list[PaintRef] = field(default_factory=list)
    shape_sdf: list[tuple[Any, ...]] = field(default_factory=list)  # for OutputType.sdf


def _scalar(t: Any, name: str) -> torch.Tensor:
    if not isinstance(t, torch.Tensor):
        t = torch.tensor(float(t))
    if t.numel() != 1:
        raise InputError(f"{name} must be a scalar tensor, got shape {tuple(t.shape)}")
    return t.reshape(())


def path_weights(ncp: list[int], n_points: int, closed: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Indices (ia, ib) and weight of ib, so that cubic point i = P[ia]·(1−w) + P[ib]·w."""
    need = sum(k + 1 for k in ncp) + (0 if closed else 1)
    if need != n_points:
        raise InputError(
            f"Path with num_control_points {ncp} ({'closed' if closed else 'open'}) needs {need} points, "
            f"got {n_points}")
    ia: list[int] = []
    ib: list[int] = []
    wb: list[float] = []
    s = 0
    for j, k in enumerate(ncp):
        e = s + k + 1
        if closed and j == len(ncp) - 1:
            e = 0
        ia.append(s), ib.append(s), wb.append(0.0)
        if k == 0:
            ia += [s, s]
            ib += [e, e]
            wb += [1 / 3, 2 / 3]
        elif k == 1:
            ia += [s, e]
            ib += [s + 1, s + 1]
            wb += [2 / 3, 2 / 3]
        elif k == 2:
            ia += [s + 1, s + 2]
            ib += [s + 1, s + 2]
            wb += [0.0, 0.0]
        else:
            raise InputError(f"num_control_points must be 0, 1 or 2 per segment, got {k}")
        s = s + k + 1
    if not closed:
        ia.append(s), ib.append(s), wb.append(0.0)
    return torch.tensor(ia), torch.tensor(ib), torch.tensor(wb, dtype=torch.float64)


_PATH_CACHE: dict[tuple[tuple[int, ...], int, bool], tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}


def _elevate(values: torch.Tensor, ncp: list[int], closed: bool) -> torch.Tensor:
    key = (tuple(ncp), int(values.shape[0]), bool(closed))
    if key not in _PATH_CACHE:
        if len(_PATH_CACHE) > 4096:
            _PATH_CACHE.clear()
        _PATH_CACHE[key] = path_weights(list(ncp), values.shape[0], closed)
    ia, ib, wb = _PATH_CACHE[key]
    w = wb.to(values.dtype)
    if values.ndim == 2:
        w = w[:, None]
    return values[ia] * (1 - w) + values[ib] * w


def shape_cubics(sh: Any) -> tuple[torch.Tensor, int, bool]:
    """(cubic points [K, 2] in shape space, segment count, closed) of one pydiffvg shape."""
    if isinstance(sh, _shape.Circle):
        r = _scalar(sh.radius, "Circle.radius")
        c = sh.center.reshape(2)
        return c + r * _UNIT_CIRCLE.to(c.dtype), 4, True
    if isinstance(sh, _shape.Ellipse):
        r = sh.radius.reshape(2)
        c = sh.center.reshape(2)
        return c + r * _UNIT_CIRCLE.to(c.dtype), 4, True
    if isinstance(sh, _shape.Rect):
        lo, hi = sh.p_min.reshape(2), sh.p_max.reshape(2)
        corners = torch.stack([lo, torch.stack([hi[0], lo[1]]), hi, torch.stack([lo[0], hi[1]])])
        return _elevate(corners, [0, 0, 0, 0], True), 4, True
    if isinstance(sh, _shape.Polygon):
        pts = sh.points
        n = pts.shape[0]
        closed = bool(sh.is_closed)
        segs = n if closed else n - 1
        if segs < 1:
            raise InputError(f"Polygon needs at least 2 points, got {n}")
        return _elevate(pts, [0] * segs, closed), segs, closed
    if isinstance(sh, _shape.Path):
        ncp = [int(v) for v in sh.num_control_points.detach().cpu().reshape(-1).tolist()]
        closed = bool(sh.is_closed)
        if not ncp:
            raise InputError("Path has no segments (num_control_points is empty)")
        pts = sh.points
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise InputError(f"Path.points must have shape [N, 2], got {tuple(pts.shape)}")
        return _elevate(pts, ncp, closed), len(ncp), closed
    raise InputError(f"svgshade.pydiffvg cannot draw a shape of type {type(sh).__name__}")


def _affine(m: torch.Tensor, pts: torch.Tensor) -> torch.Tensor:
    hom = torch.cat([pts, torch.ones_like(pts[:, :1])], 1) @ m.T
    return hom[:, :2] / hom[:, 2:3]


def _split_matrix(t0: float, t1: float) -> torch.Tensor:
    """4x4 weights giving the control points of a cubic's piece [t0, t1] from its own."""
    def bern(t: float) -> list[float]:
        s = 1 - t
        return [s ** 3, 3 * s * s * t, 3 * s * t * t, t ** 3]

    def dbern(t: float) -> list[float]:
        s = 1 - t
        return [-3 * s * s, 3 * s * s - 6 * s * t, 6 * s * t - 3 * t * t, 3 * t * t]
    p0, p3 = bern(t0), bern(t1)
    d0, d3 = dbern(t0), dbern(t1)
    dt = t1 - t0
    p1 = [a + dt / 3 * b for a, b in zip(p0, d0, strict=True)]
    p2 = [a - dt / 3 * b for a, b in zip(p3, d3, strict=True)]
    return torch.tensor([p0, p1, p2, p3], dtype=torch.float64)


def _bern(t: float) -> torch.Tensor:
    s = 1 - t
    return torch.tensor([s ** 3, 3 * s * s * t, 3 * s * t * t, t ** 3], dtype=torch.float64)


def _segments_of(cub: torch.Tensor, n_seg: int, closed: bool) -> torch.Tensor:
    idx = [[3 * j, 3 * j + 1, 3 * j + 2, (3 * j + 3) % cub.shape[0]] for j in range(n_seg)]
    return cub[torch.tensor(idx)]  # [S, 4, 2]


def _gradient(paint: Any, scale: torch.Tensor, what: str) -> tuple[Gradient, PaintRef]:
    offs = paint.offsets.reshape(-1)
    cols = paint.stop_colors.reshape(-1, 4)
    if offs.shape[0] != cols.shape[0]:
        raise InputError(f"{what}: {offs.shape[0]} offsets but {cols.shape[0]} stop colours")
    stops = [GradientStop(float(o), tuple(float(v) for v in c.clamp(0, 1)))
             for o, c in zip(offs.detach().cpu(), cols.detach().cpu(), strict=True)]
    if isinstance(paint, _color.LinearGradient):
        a = paint.begin.reshape(2) * scale
        b = paint.end.reshape(2) * scale
        ad, bd = a.detach().cpu().tolist(), b.detach().cpu().tolist()
        g = Gradient("linear", (ad[0], ad[1], bd[0], bd[1]), stops)
        return g, PaintRef("linear", a, b, offs, cols)
    a = paint.center.reshape(2) * scale
    b = paint.radius.reshape(-1).expand(2) * scale
    ad, bd = a.detach().cpu().tolist(), b.detach().cpu().tolist()
    g = Gradient("radial", (0.0, 0.0, 1.0, 0.0, 0.0), stops, transform=(bd[0], 0.0, 0.0, bd[1], ad[0], ad[1]))
    return g, PaintRef("radial", a, b, offs, cols)


def _paint(value: Any, scale: torch.Tensor, what: str) -> tuple[torch.Tensor | None, Gradient | None, PaintRef | None]:
    if value is None:
        return None, None, None
    if isinstance(value, torch.Tensor):
        if value.numel() != 4:
            raise InputError(f"{what} must be an RGBA tensor of 4 values, got shape {tuple(value.shape)}")
        return value.reshape(4), None, None
    if isinstance(value, (_color.LinearGradient, _color.RadialGradient)):
        g, ref = _gradient(value, scale, what)
        return None, g, ref
    raise InputError(f"svgshade.pydiffvg cannot paint with {type(value).__name__} ({what})")


def _thickness(sh: Any) -> torch.Tensor | None:
    w = sh.stroke_width
    if isinstance(w, torch.Tensor) and w.ndim > 0 and w.shape[0] > 1:
        if not isinstance(sh, _shape.Path):
            raise InputError(f"a per-point stroke_width is only supported on Path, not {type(sh).__name__}")
        return w.reshape(-1)
    return None


def to_scene(width: int, height: int, canvas_width: float, canvas_height: float, shapes: list[Any],
             groups: list[Any], dtype: torch.dtype = torch.float32) -> Converted:
    """The svgshade Scene (pixel space, W×H canvas) of a pydiffvg scene, with its gradient paints."""
    sx, sy = width / float(canvas_width), height / float(canvas_height)
    scale_m = torch.tensor([[sx, 0, 0], [0, sy, 0], [0, 0, 1]], dtype=dtype)
    scale_v = torch.tensor([sx, sy], dtype=dtype)
    paths: list[Path] = []
    paints: list[PaintRef] = []
    sdf: list[tuple[Any, ...]] = []
    for gi, grp in enumerate(groups):
        ids = [int(i) for i in torch.as_tensor(grp.shape_ids).reshape(-1).tolist()]
        for i in ids:
            if not 0 <= i < len(shapes):
                raise InputError(f"ShapeGroup {gi} names shape {i}, but there are {len(shapes)} shapes")
        m = grp.shape_to_canvas
        m = scale_m if m is None else scale_m @ m.to(dtype).reshape(3, 3)
        lin = m[:2, :2]
        wscale = torch.sqrt(torch.abs(lin[0, 0] * lin[1, 1] - lin[0, 1] * lin[1, 0]))
        fill, fill_g, fill_ref = _paint(grp.fill_color, scale_v, f"ShapeGroup {gi} fill_color")
        stroke, stroke_g, stroke_ref = _paint(grp.stroke_color, scale_v, f"ShapeGroup {gi} stroke_color")
        rule = "evenodd" if grp.use_even_odd_rule else "nonzero"
        per_shape = []
        for i in ids:
            cub, n, closed = shape_cubics(shapes[i])
            per_shape.append((shapes[i], _affine(m, cub.to(dtype)), n, closed))
            sdf.append((gi, shapes[i], m, closed))
        has_fill = fill is not None or fill_g is not None
        has_stroke = stroke is not None or stroke_g is not None
        simple_stroke = has_stroke and len(per_shape) == 1 and _thickness(per_shape[0][0]) is None
        if has_fill or simple_stroke:
            pts = torch.cat([p for _, p, _, _ in per_shape])
            st = None
            if simple_stroke:
                sw = _scalar(per_shape[0][0].stroke_width, "stroke_width").to(dtype)
                st = Stroke(stroke if stroke is not None else torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dtype),
                            2 * sw * wscale, "round", "round", 4.0, stroke_g)
            paths.append(Path(pts, [n for *_, n, _ in per_shape], [c for *_, c in per_shape],
                              fill=fill, fill_rule=rule, fill_paint=fill_g, stroke=st, id=f"group{gi}"))
            if fill_ref is not None:
                fill_ref.path_index = len(paths) - 1
                paints.append(fill_ref)
            if simple_stroke and stroke_ref is not None:
                stroke_ref.path_index, stroke_ref.stroke = len(paths) - 1, True
                paints.append(stroke_ref)
        if has_stroke and not simple_stroke:
            scol = stroke if stroke is not None else torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dtype)
            for sh, pts, n, closed in per_shape:
                thick = _thickness(sh)
                if thick is None:
                    sw = _scalar(sh.stroke_width, "stroke_width").to(dtype)
                    _add_stroke(paths, paints, stroke_ref, pts, [n], [closed], scol, 2 * sw * wscale, stroke_g, gi)
                    continue
                ncp = [int(v) for v in sh.num_control_points.detach().cpu().reshape(-1).tolist()]
                if thick.shape[0] != sh.points.shape[0]:
                    raise InputError(f"per-point stroke_width has {thick.shape[0]} values for "
                                     f"{sh.points.shape[0]} points")
                wc = _elevate(thick.to(dtype), ncp, closed)
                segs = _segments_of(pts, n, closed)  # [S, 4, 2]
                wsegs = _segments_of(wc[:, None], n, closed)[..., 0]  # [S, 4]
                for k in range(THICKNESS_PIECES):
                    t0, t1 = k / THICKNESS_PIECES, (k + 1) / THICKNESS_PIECES
                    piece = torch.einsum("ij,sjd->sid", _split_matrix(t0, t1).to(dtype), segs)
                    wmid = wsegs @ _bern((t0 + t1) / 2).to(dtype)
                    for s in range(piece.shape[0]):
                        _add_stroke(paths, paints, stroke_ref, piece[s], [1], [False], scol,
                                    2 * wmid[s] * wscale, stroke_g, gi)
    scene = Scene(Canvas(float(width), float(height), (0.0, 0.0, float(width), float(height))), paths)
    return Converted(scene, paints, sdf)


def _add_stroke(paths: list[Path], paints: list[PaintRef], ref: PaintRef | None, pts: torch.Tensor,
                segs: list[int], closed: list[bool], color: torch.Tensor, width: torch.Tensor,
                gradient: Gradient | None, gi: int) -> None:
    # a copy per stroke: each gets its own paint record, so the coverage passes can tell them apart
    g = copy.copy(gradient) if gradient is not None else None
    paths.append(Path(pts, segs, closed, fill=None,
                      stroke=Stroke(color, width.reshape(()), "round", "round", 4.0, g), id=f"group{gi}"))
    if ref is not None:
        paints.append(PaintRef(ref.kind, ref.a, ref.b, ref.offsets, ref.stop_colors, len(paths) - 1, True))
