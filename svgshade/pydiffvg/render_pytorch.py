"""``RenderFunction``: pydiffvg's ``serialize_scene`` and ``apply`` on svgshade's rasterizer.

``serialize_scene`` returns diffvg's flat argument list (same order, same entries: canvas size,
counts, output type, prefiltering flag, eval positions, per shape its type and tensors, per group
its ids, paints, fill rule and ``shape_to_canvas``, then the filter), so scripts that build or pass
it along work unchanged. ``apply`` rebuilds the shapes from it and renders.

Colour convention (diffvg's): [H, W, 4] on ``pydiffvg.get_device()``; diffvg averages per-sample
*straight* RGBA, so where opaque paint partly covers a pixel its RGB is the colour times the covered
fraction and its alpha the fraction; where the paint is translucent (alpha a) RGB stays the colour
times the covered fraction while alpha is a times it. svgshade integrates exact areas: with P the
premultiplied image, A its alpha and C the covered fraction (the same geometry rendered opaque),
the output is RGB = P_rgb / A · C, alpha = A, the exact-area limit of diffvg's box filter. Over a
``background_image`` each diffvg sample starts from the background, so the output is the
premultiplied composite (unpremultiplied where the background is not opaque).

Gradients: the rasterizer differentiates control points, flat colours, stroke widths and gradient
paints (stop colours and offsets, begin / end, center / radius: the backward's dL/d(paint record),
carried to these tensors by torch ops); circle, ellipse, rect, path and ``shape_to_canvas``
parameters reach them through torch ops.
"""

from __future__ import annotations

import time
from enum import IntEnum
from typing import Any

import torch

from ..errors import InputError
from ..raster import batch as _batch
from ..raster.render import _check_size, _one_torch_thread, _Raster
from . import color as _color
from . import device as _device
from . import shape as _shape
from .convert import PaintRef, to_packed
from .coverage import premultiplied_and_coverage
from .pixel_filter import FilterType, PixelFilter

print_timing = False
backend = "shader"  # "reference" runs the numpy twin of the shaders (slow; for tests)


def set_print_timing(val: bool) -> None:
    global print_timing
    print_timing = bool(val)


class OutputType(IntEnum):
    color = 1
    sdf = 2


class ShapeType(IntEnum):
    circle = 0
    ellipse = 1
    path = 2
    rect = 3


class ColorType(IntEnum):
    constant = 0
    linear_gradient = 1
    radial_gradient = 2


def _serialize_paint(args: list[Any], paint: Any) -> None:
    if paint is None:
        args.append(None)
    elif isinstance(paint, torch.Tensor):
        args += [ColorType.constant, paint.cpu()]
    elif isinstance(paint, _color.LinearGradient):
        args += [
            ColorType.linear_gradient,
            paint.begin.cpu(),
            paint.end.cpu(),
            paint.offsets.cpu(),
            paint.stop_colors.cpu(),
        ]
    elif isinstance(paint, _color.RadialGradient):
        args += [
            ColorType.radial_gradient,
            paint.center.cpu(),
            paint.radius.cpu(),
            paint.offsets.cpu(),
            paint.stop_colors.cpu(),
        ]
    else:
        raise InputError(f"svgshade.pydiffvg cannot paint with {type(paint).__name__}")


def _int32(t: Any) -> torch.Tensor:
    """diffvg's int32 CPU copy; an int64 CPU tensor is passed as it is, so that the packer's
    per-tensor cache of its values hits on every iteration instead of seeing a new copy."""
    t = torch.as_tensor(t)
    if t.device.type == "cpu" and t.dtype in (torch.int32, torch.int64):
        return t
    return t.to(torch.int32).cpu()


class RenderFunction:
    """pydiffvg's renderer. Not a ``torch.autograd.Function`` itself: ``apply`` composes
    differentiable torch ops around svgshade's own autograd Function."""

    @staticmethod
    def serialize_scene(
        canvas_width: int,
        canvas_height: int,
        shapes: list[Any],
        shape_groups: list[Any],
        filter: PixelFilter | None = None,  # noqa: A002
        output_type: OutputType = OutputType.color,
        use_prefiltering: bool = False,
        eval_positions: torch.Tensor | None = None,
    ) -> list[Any]:
        filt = filter if filter is not None else PixelFilter(FilterType.box, torch.tensor(0.5))
        ev = torch.tensor([]) if eval_positions is None else eval_positions
        args: list[Any] = [
            canvas_width,
            canvas_height,
            len(shapes),
            len(shape_groups),
            output_type,
            use_prefiltering,
            ev.to(_device.get_device()),
        ]
        for sh in shapes:
            thick = False
            if isinstance(sh, _shape.Circle):
                args += [ShapeType.circle, sh.radius.cpu(), sh.center.cpu()]
            elif isinstance(sh, _shape.Ellipse):
                args += [ShapeType.ellipse, sh.radius.cpu(), sh.center.cpu()]
            elif isinstance(sh, _shape.Path):
                w = sh.stroke_width
                thick = isinstance(w, torch.Tensor) and w.ndim > 0 and w.shape[0] > 1
                args += [
                    ShapeType.path,
                    _int32(sh.num_control_points),
                    sh.points.cpu(),
                    w.cpu() if thick else None,
                    bool(sh.is_closed),
                    bool(sh.use_distance_approx),
                ]
            elif isinstance(sh, _shape.Polygon):
                n = sh.points.shape[0]
                ncp = torch.zeros(n if sh.is_closed else n - 1, dtype=torch.int32)
                args += [ShapeType.path, ncp, sh.points.cpu(), None, bool(sh.is_closed), False]
            elif isinstance(sh, _shape.Rect):
                args += [ShapeType.rect, sh.p_min.cpu(), sh.p_max.cpu()]
            else:
                raise InputError(f"svgshade.pydiffvg cannot draw a shape of type {type(sh).__name__}")
            args.append(torch.tensor(0.0) if thick else torch.as_tensor(sh.stroke_width).cpu())
        for grp in shape_groups:
            args.append(_int32(grp.shape_ids))
            _serialize_paint(args, grp.fill_color)
            _serialize_paint(args, grp.stroke_color)
            args.append(bool(grp.use_even_odd_rule))
            stc = grp.shape_to_canvas if grp.shape_to_canvas is not None else torch.eye(3)
            args.append(stc.contiguous().cpu())
        args += [filt.type, torch.as_tensor(filt.radius).cpu()]
        return args

    @staticmethod
    def apply(
        width: int,
        height: int,
        num_samples_x: int,
        num_samples_y: int,
        seed: int,
        background_image: torch.Tensor | None,
        *args: Any,
        output_type: OutputType | None = None,
    ) -> torch.Tensor:
        """[H, W, 4] image (or [H, W, 1] / [N, 1] signed distances), differentiable."""
        scene = deserialize(list(args))
        ot = scene["output_type"] if output_type is None else output_type
        return render(scene, width, height, background_image, OutputType(int(ot)))

    @staticmethod
    def render_grad(*_: Any, **__: Any) -> torch.Tensor:
        raise InputError(
            "svgshade.pydiffvg does not implement RenderFunction.render_grad "
            "(diffvg's screen-space translation gradient image)"
        )


def _take_paint(args: list[Any], at: int) -> tuple[Any, int]:
    kind = args[at]
    at += 1
    if kind is None:
        return None, at
    if int(kind) == ColorType.constant:
        return args[at], at + 1
    a, b, offs, cols = args[at : at + 4]
    if int(kind) == ColorType.linear_gradient:
        return _color.LinearGradient(a, b, offs, cols), at + 4
    if int(kind) == ColorType.radial_gradient:
        return _color.RadialGradient(a, b, offs, cols), at + 4
    raise InputError(f"unknown colour type {kind!r} in the serialized scene")


def deserialize(args: list[Any]) -> dict[str, Any]:
    """The shapes and groups back from ``serialize_scene``'s list."""
    try:
        cw, ch, n_shapes, n_groups, ot, prefilter, ev = args[:7]
        at = 7
        shapes: list[Any] = []
        for _ in range(int(n_shapes)):
            kind = int(args[at])
            at += 1
            # the width follows the shape's own entries: read it first, so the constructors make
            # no default tensors (thousands of strokes are re-read every iteration)
            if kind in (ShapeType.circle, ShapeType.ellipse, ShapeType.rect):
                a, b, w = args[at : at + 3]
                at += 3
                cls = {
                    ShapeType.circle: _shape.Circle,
                    ShapeType.ellipse: _shape.Ellipse,
                    ShapeType.rect: _shape.Rect,
                }[kind]
                sh: Any = cls(a, b, stroke_width=w)
            elif kind == ShapeType.path:
                ncp, pts, thick, closed, approx, w = args[at : at + 6]
                at += 6
                sh = _shape.Path(
                    ncp,
                    pts,
                    bool(closed),
                    stroke_width=thick if thick is not None else w,
                    use_distance_approx=bool(approx),
                )
            else:
                raise InputError(f"unknown shape type {kind!r} in the serialized scene")
            shapes.append(sh)
        groups: list[Any] = []
        for _ in range(int(n_groups)):
            ids = args[at]
            fill, at = _take_paint(args, at + 1)
            stroke, at = _take_paint(args, at)
            even_odd, stc = args[at], args[at + 1]
            at += 2
            groups.append(_shape.ShapeGroup(ids, fill, bool(even_odd), stroke, stc))
        filt_type, filt_radius = args[at], args[at + 1]
    except (IndexError, TypeError, ValueError) as exc:
        raise InputError(f"malformed serialized scene (use RenderFunction.serialize_scene): {exc}") from exc
    return {
        "canvas": (cw, ch),
        "shapes": shapes,
        "groups": groups,
        "output_type": ot,
        "use_prefiltering": prefilter,
        "eval_positions": ev,
        "filter": (filt_type, filt_radius),
    }


def _coverage_pack(packed: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The same geometry with every item opaque white and unpainted: its alpha is the covered
    fraction C per pixel."""
    q = dict(packed)
    q["items"] = packed["items"].clone()
    q["items"][:, 1] = -1
    q["item_color"] = torch.ones_like(packed["item_color"]).detach()
    return q


def render(
    scene: dict[str, Any], width: int, height: int, background: torch.Tensor | None, output_type: OutputType
) -> torch.Tensor:
    w, h = _check_size(width, height)
    dev = _device.get_device()
    cw, ch = scene["canvas"]
    t0 = time.time()
    if output_type == OutputType.sdf:
        from .sdf import render_sdf

        out = render_sdf(scene, w, h)
        return out.to(dev)
    with _one_torch_thread():
        dtype = torch.float32
        packed, refs = to_packed(w, h, float(cw), float(ch), scene["shapes"], scene["groups"], dtype)
        st = _batch.static_buffers(packed, backend)
        t1 = time.time()
        cov = None
        # gradient paints with tensors that require grad: their records take the backward's
        # dL/d(record) (svgshade.raster.paint_grad), exact, stop alphas included
        paints = packed["paints"] if packed["paints"].requires_grad else None
        if background is None and _needs_coverage(packed, refs):
            # the colour composite and the coverage composite from one pass (fine's mode 2)
            premult, cov = premultiplied_and_coverage(
                packed["cubics"], packed["item_color"], packed["item_width"], st, w, h, backend, paints
            )
        elif st["items"].shape[0] == 0:
            premult = torch.zeros((h, w, 4), dtype=packed["cubics"].dtype)
        else:
            args = [packed["cubics"].cpu(), packed["item_color"].cpu(), packed["item_width"].cpu(),
                    backend, st, w, h]
            premult = _Raster.apply(*args, *([] if paints is None else [paints.cpu()]))
        if background is not None:
            out = _over_background(premult, background, w, h)
        else:
            out = _diffvg_convention(premult, cov)
        if print_timing:
            print(f"Scene construction, time: {t1 - t0:.5f} s")
            print(f"Forward pass, time: {time.time() - t1:.5f} s")
        return out.to(dev)


def _needs_coverage(packed: dict[str, torch.Tensor], refs: list[PaintRef]) -> bool:
    col = packed["item_color"]
    if col.requires_grad:
        return True
    if bool((col[:, 3].detach() < 1).any()):
        return True
    return any(bool((ref.stop_colors[..., 3] < 1).any()) or ref.stop_colors.requires_grad for ref in refs)


def _diffvg_convention(premult: torch.Tensor, cov: torch.Tensor | None) -> torch.Tensor:
    if cov is None:
        return premult  # opaque everywhere: straight per-sample colour averages to the premultiplied image
    a = premult[..., 3:4]
    safe = torch.where(a > 1e-6, a, torch.ones_like(a))
    rgb = torch.where(a > 1e-6, premult[..., :3] / safe * cov, torch.zeros_like(premult[..., :3]))
    return torch.cat([rgb, a], -1)


def _over_background(premult: torch.Tensor, background: torch.Tensor, w: int, h: int) -> torch.Tensor:
    bg = background.cpu()
    if bg.ndim != 3 or bg.shape[0] != h or bg.shape[1] != w:
        raise InputError(f"background_image must have shape [{h}, {w}, 4], got {tuple(bg.shape)}")
    if bg.shape[2] == 3:
        raise InputError(
            "background_image must have 4 channels, not 3 (add an alpha channel of ones), as diffvg requires"
        )
    if bg.shape[2] != 4:
        raise InputError(f"background_image must have 4 channels, got {bg.shape[2]}")
    bg = bg.to(premult.dtype)
    a = premult[..., 3:4]
    ba = bg[..., 3:4]
    rgb = premult[..., :3] + (1 - a) * bg[..., :3] * ba
    alpha = a + (1 - a) * ba
    safe = torch.where(alpha > 1e-6, alpha, torch.ones_like(alpha))
    rgb = torch.where(alpha > 1e-6, rgb / safe, torch.zeros_like(rgb))
    return torch.cat([rgb, alpha], -1)
