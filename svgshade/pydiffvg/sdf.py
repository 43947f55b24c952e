"""``OutputType.sdf``: signed distance to the scene's shapes, computed in torch (differentiable).

Per group: a filled group gives the signed distance to its boundary (negative inside, by the
group's fill rule); a stroke-only group gives the distance to its centreline minus the stroke
half-width. The scene's value is the minimum over groups (the union). Circles and rects (with an
identity ``shape_to_canvas``) use their closed forms; everything else is measured to its cubics
flattened to ``FLATTEN`` chords per segment (error below r·(1−cos(π/2/FLATTEN)) for an arc).
Positions are pixel centres mapped to canvas units, or the scene's ``eval_positions``.
"""

from __future__ import annotations

from typing import Any

import torch

from ..errors import InputError
from . import shape as _shape
from .convert import _affine, _segments_of, shape_cubics

FLATTEN = 64
CHUNK = 8192


def _is_identity(m: torch.Tensor) -> bool:
    return bool(torch.equal(m.detach().cpu().to(torch.float64), torch.eye(3, dtype=torch.float64)))


def _polyline(sh: Any, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, bool]:
    cub, n, closed = shape_cubics(sh)
    cub = _affine(m.to(cub.dtype), cub)
    if closed:
        segs = _segments_of(cub, n, closed)
    else:
        segs = cub[torch.tensor([[3 * j, 3 * j + 1, 3 * j + 2, 3 * j + 3] for j in range(n)])]
    t = torch.linspace(0, 1, FLATTEN + 1, dtype=cub.dtype)
    s = 1 - t
    bern = torch.stack([s**3, 3 * s * s * t, 3 * s * t * t, t**3], 1)  # [F+1, 4]
    pts = torch.einsum("fk,skd->sfd", bern, segs)  # [S, F+1, 2]
    a = pts[:, :-1].reshape(-1, 2)
    b = pts[:, 1:].reshape(-1, 2)
    return a, b, closed


def _seg_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ab = b - a  # [L, 2]
    ap = p[:, None, :] - a[None]  # [M, L, 2]
    den = (ab * ab).sum(-1).clamp_min(1e-12)
    u = ((ap * ab[None]).sum(-1) / den).clamp(0, 1)
    d = ap - u[..., None] * ab[None]
    return torch.sqrt((d * d).sum(-1) + 1e-12).amin(1)


def _winding(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Winding number of closed chord loops around each point (non-differentiable)."""
    p, a, b = p.detach(), a.detach(), b.detach()
    py = p[:, 1:2]
    up = (a[None, :, 1] <= py) & (b[None, :, 1] > py)
    down = (a[None, :, 1] > py) & (b[None, :, 1] <= py)
    cross = (b[None, :, 0] - a[None, :, 0]) * (py - a[None, :, 1]) - (p[:, 0:1] - a[None, :, 0]) * (
        b[None, :, 1] - a[None, :, 1]
    )
    return (up & (cross > 0)).sum(1) - (down & (cross < 0)).sum(1)


def _group_distance(p: torch.Tensor, grp: Any, shapes: list[Any]) -> torch.Tensor:
    m = grp.shape_to_canvas if grp.shape_to_canvas is not None else torch.eye(3)
    ident = _is_identity(m)
    ids = [int(i) for i in torch.as_tensor(grp.shape_ids).reshape(-1).tolist()]
    filled = grp.fill_color is not None
    dist = None
    wind = torch.zeros(p.shape[0], dtype=torch.long)
    analytic_inside = torch.zeros(p.shape[0], dtype=torch.bool)
    for i in ids:
        sh = shapes[i]
        if ident and isinstance(sh, _shape.Circle):
            d = torch.linalg.vector_norm(p - sh.center.reshape(1, 2).to(p.dtype), dim=1) - sh.radius.reshape(
                ()
            ).to(p.dtype)
            inside = d < 0
            d = d.abs()
        elif ident and isinstance(sh, _shape.Rect):
            lo, hi = sh.p_min.reshape(2).to(p.dtype), sh.p_max.reshape(2).to(p.dtype)
            q = (p - (lo + hi) / 2).abs() - (hi - lo).abs() / 2
            outside = torch.linalg.vector_norm(q.clamp_min(0), dim=1)
            d_in = q.amax(1).clamp_max(0)
            d = outside + d_in  # signed
            inside = d < 0
            d = d.abs()
        else:
            a, b, closed = _polyline(sh, m)
            d = _seg_distance(p, a, b)
            if filled:
                if not closed:  # fills close open shapes with a straight line
                    a = torch.cat([a, b[-1:]])
                    b = torch.cat([b, a[:1]])
                wind = wind + _winding(p, a, b)
            inside = None
        if inside is not None and filled:
            analytic_inside = analytic_inside ^ inside if grp.use_even_odd_rule else analytic_inside | inside
        if not filled:
            sw = sh.stroke_width
            if isinstance(sw, torch.Tensor) and sw.ndim > 0 and sw.numel() > 1:
                raise InputError(
                    "OutputType.sdf of a per-point stroke_width is not supported by svgshade.pydiffvg"
                )
            d = d - torch.as_tensor(sw, dtype=p.dtype).reshape(())
        dist = d if dist is None else torch.minimum(dist, d)
    assert dist is not None
    if not filled:
        return dist
    inside_poly = (wind % 2 == 1) if grp.use_even_odd_rule else (wind != 0)
    inside = analytic_inside ^ inside_poly if grp.use_even_odd_rule else analytic_inside | inside_poly
    return torch.where(inside, -dist, dist)


def render_sdf(scene: dict[str, Any], w: int, h: int) -> torch.Tensor:
    """[H, W, 1] (or [N, 1] at ``eval_positions``) signed distances in canvas units."""
    cw, ch = (float(v) for v in scene["canvas"])
    ev = scene["eval_positions"]
    if isinstance(ev, torch.Tensor) and ev.numel() > 0:
        p = ev.reshape(-1, 2).cpu().to(torch.float32)
        shape_out: tuple[int, ...] = (p.shape[0], 1)
    else:
        ys, xs = torch.meshgrid(
            torch.arange(h, dtype=torch.float32) + 0.5,
            torch.arange(w, dtype=torch.float32) + 0.5,
            indexing="ij",
        )
        p = torch.stack([xs.reshape(-1) * (cw / w), ys.reshape(-1) * (ch / h)], 1)
        shape_out = (h, w, 1)
    if not scene["groups"]:
        return torch.full(shape_out, float("inf"))
    parts = []
    for start in range(0, p.shape[0], CHUNK):
        q = p[start : start + CHUNK]
        d = None
        for grp in scene["groups"]:
            g = _group_distance(q, grp, scene["shapes"])
            d = g if d is None else torch.minimum(d, g)
        parts.append(d)
    return torch.cat(parts).reshape(shape_out)
