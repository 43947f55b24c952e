"""``svgshade.render`` and ``svgshade.render_ids``: the differentiable front of the rasterizer.

A ``torch.autograd.Function`` runs a backend's stages (tessellate → binning → fine forward, the
backward stage on the way back) and reduces ``grad_lines`` to the cubic control points through
the Bernstein weights at ``line_t``; pack's torch ops carry the rest (viewBox, opacity) to the
Scene tensors.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from ..backends import check_backend
from ..errors import LoopBudgetError, RenderError
from ..scene import Scene
from .composite import TorchOps, composite, needs_compositor
from .contract import PAINT_AFFINE, PAINT_STRIDE
from .forward import background_values, get_backend, premult_array, warn_loop_budget
from .forward import check_size as _check_size
from .layer_items import flatten, insert_markers_torch
from .pack import pack

ColorLike = str | tuple | list | torch.Tensor | None


@contextlib.contextmanager
def _one_torch_thread() -> Iterator[None]:
    """Run the glue's torch ops on one intra-op thread, restoring the caller's setting after.

    Why: llvmpipe's worker threads need the same CPU cores as torch's OpenMP workers, which spin
    after every parallel op; with torch's default of one thread per core a render of a tiny
    scene is many times slower (docs/architecture.md, "Torch threads", gives the numbers of
    ``tools/bench_render.py --torch-threads 0``). The glue's tensors are small, so one thread
    loses nothing.
    """
    old = torch.get_num_threads()
    if old == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _np_dtype(backend: str, dtype: torch.dtype) -> type:
    return np.float64 if backend == "reference" and dtype == torch.float64 else np.float32


def _static(packed: dict[str, torch.Tensor], np_dt: type) -> dict[str, np.ndarray]:
    return {
        "seg_flags": packed["seg_flags"].cpu().numpy().astype(np.int32),
        "seg_item": packed["seg_item"].cpu().numpy().astype(np.int32),
        "items": packed["items"].cpu().numpy().astype(np.int32),
        # float64 records only for a differentiable Gradient on the float64 twin (finite
        # differences need them); float32 otherwise, as the shaders read them
        "paints": packed["paints"].detach().cpu().numpy().astype(
            np.float64 if np_dt == np.float64 and packed["paints"].dtype == torch.float64 else np.float32),
    }


def _forward_stages(be: Any, cubics: np.ndarray, color: np.ndarray, width_px: np.ndarray,
                    st: dict[str, np.ndarray], w: int, h: int, mode: int = 0):
    tess = be.tessellate(cubics, st["seg_flags"], w, h)
    binned = be.binning(tess["lines"], tess["line_seg"], tess["line_flags"], st["seg_item"], st["items"],
                        width_px, w, h)
    out = be.fine(binned, tess["lines"], tess["line_flags"], st["items"], color, width_px, st["paints"],
                  w, h, mode=mode)
    return tess, binned, out


def forward_frame(ctx: Any, cubics: torch.Tensor, item_color: torch.Tensor, item_width: torch.Tensor,
                  backend: str, st: dict[str, np.ndarray], w: int, h: int, mode: int = 0) -> np.ndarray:
    """The forward of the raster Functions (fine ``mode`` 0: [H, W, 4], 2: [H, W, 5]): the fused
    GPU frame kept for the backward, else the stages of the twin (also for a frame too dense for
    llvmpipe's loop cap), with what ``_Raster._backward`` reads saved on ``ctx``."""
    be = get_backend(backend)
    np_dt = _np_dtype(backend, cubics.dtype)
    cub = cubics.detach().cpu().numpy().astype(np_dt)
    col = item_color.detach().cpu().numpy().astype(np_dt)
    wid = item_width.detach().cpu().numpy().astype(np_dt)
    if backend == "shader" and hasattr(be, "forward"):
        # Fused GPU forward: buffers stay on the GPU in a frame the backward reuses.
        try:
            img, frame = be.forward(cub, st["seg_flags"], st["seg_item"], st["items"], col, wid,
                                    st["paints"], w, h, mode=mode)
            ctx.saved = (be, np_dt, frame, None, col, wid, st, w, h, cubics.shape[0])
            return img
        except LoopBudgetError as exc:
            warn_loop_budget(exc)
            be = get_backend("reference")
    tess, binned, img = _forward_stages(be, cub, col, wid, st, w, h, mode=mode)
    ctx.saved = (be, np_dt, tess, binned, col, wid, st, w, h, cubics.shape[0])
    return img


class _Raster(torch.autograd.Function):
    """Premultiplied image [H, W, 4] of packed buffers, differentiable in cubics, colours, widths
    and, when the paint records are passed as the last input (a Gradient with tensors), in them."""

    @staticmethod
    def forward(ctx, cubics, item_color, item_width, backend, st, w, h, paints=None):  # type: ignore[override]
        ctx.with_paints = paints is not None
        img = forward_frame(ctx, cubics, item_color, item_width, backend, st, w, h)
        return torch.from_numpy(np.ascontiguousarray(img)).to(device=cubics.device, dtype=cubics.dtype)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_img):  # type: ignore[override]
        return raster_backward(ctx, grad_img)

    @staticmethod
    def _backward(ctx: Any, grad_img: torch.Tensor, paint_grad: bool = False) -> tuple[Any, ...]:
        """The seven input gradients, plus dL/d(paint records) [G, 96] with ``paint_grad``."""
        be, np_dt, tess, binned, col, wid, st, w, h, n_seg = ctx.saved
        g = grad_img.detach().cpu().numpy().astype(np_dt)
        kw = {"paint_grad": True} if paint_grad else {}  # no keyword: the backends' old call
        if binned is None:  # fused shader frame
            frame = tess
            out = be.backward_frame(frame, g, **kw)
            n_lines = int(frame.n_lines)
            tess = {"line_t": frame.read("line_t", np.float32, (n_lines, 2)),
                    "line_seg": frame.read("line_seg", np.int32, (n_lines,))}
        else:
            out = be.backward(binned, tess["lines"], tess["line_flags"], st["items"], col, wid,
                              st["paints"], w, h, g, **kw)
        dev, dt = grad_img.device, grad_img.dtype
        gl = torch.from_numpy(np.asarray(out["grad_lines"], np.float64)).reshape(-1, 4)
        t = torch.from_numpy(np.asarray(tess["line_t"], np.float64)).reshape(-1, 2)
        seg = torch.from_numpy(np.asarray(tess["line_seg"], np.int64))
        grad_cub = torch.zeros((n_seg, 4, 2), dtype=torch.float64)
        if gl.shape[0]:
            b0 = _bernstein(t[:, 0])
            b1 = _bernstein(t[:, 1])
            contrib = b0[:, :, None] * gl[:, None, 0:2] + b1[:, :, None] * gl[:, None, 2:4]
            grad_cub.index_add_(0, seg, contrib)
        grad_cub = grad_cub.reshape(n_seg, 8).to(device=dev, dtype=dt)
        gc = torch.from_numpy(np.asarray(out["grad_color"], np.float64)).to(device=dev, dtype=dt)
        gw = torch.from_numpy(np.asarray(out["grad_width"], np.float64)).to(device=dev, dtype=dt)
        grads = (grad_cub, gc.reshape(-1, 4), gw.reshape(-1), None, None, None, None)
        if not paint_grad:
            return grads
        gp = torch.from_numpy(np.asarray(out["grad_paints"], np.float64)).reshape(-1, PAINT_STRIDE)
        gp[:, :PAINT_AFFINE] = 0  # type, spread, count: not parameters
        return (*grads, gp)


def raster_backward(ctx: Any, grad_img: torch.Tensor) -> tuple[Any, ...]:
    """The backward of a Function whose forward ran :func:`forward_frame` with inputs (cubics,
    item_color, item_width, backend, st, w, h[, paints]) and set ``ctx.with_paints``; the paint
    records' gradient is computed only when autograd asks for it (PAINT_GRAD costs time)."""
    with _one_torch_thread():
        if not getattr(ctx, "with_paints", False):
            return _Raster._backward(ctx, grad_img)
        if not ctx.needs_input_grad[7]:
            return (*_Raster._backward(ctx, grad_img), None)
        return _Raster._backward(ctx, grad_img, paint_grad=True)


def _bernstein(t: torch.Tensor) -> torch.Tensor:
    s = 1 - t
    return torch.stack([s ** 3, 3 * s * s * t, 3 * s * t * t, t ** 3], dim=-1)


def parse_background(background: ColorLike, dtype: torch.dtype, device: torch.device) -> torch.Tensor | None:
    """A colour name / hex / CSS string, an RGB(A) tuple in [0, 1] or a tensor → RGBA tensor."""
    if background is None:
        return None
    if isinstance(background, torch.Tensor):
        vals = [float(v) for v in background.detach().flatten().cpu()]
        if len(vals) == 3:
            vals.append(1.0)
        if len(vals) != 4 or not all(np.isfinite(vals)):
            raise RenderError(f"background must have 3 or 4 finite components, got {background!r}")
    else:
        vals = background_values(background)
    if isinstance(background, torch.Tensor) and background.numel() in (3, 4):
        t = background.to(device=device, dtype=dtype).flatten()
        return torch.cat([t, torch.ones(1, dtype=dtype, device=device)]) if t.numel() == 3 else t
    return torch.tensor(vals, dtype=dtype, device=device).clamp(0, 1)


def _unpremultiply(img: torch.Tensor) -> torch.Tensor:
    a = img[..., 3:4]
    pos = a > 0
    safe = torch.where(pos, a, torch.ones_like(a))
    rgb = torch.where(pos, img[..., :3] / safe, torch.zeros_like(img[..., :3]))
    return torch.cat([rgb.clamp(0, 1), a], dim=-1)


def _scene_device(scene: Scene) -> tuple[torch.device, torch.dtype]:
    for p in scene.paths:
        return p.points.device, p.points.dtype
    for la in scene.layers:  # a scene whose paths all sit in masks
        if la.mask is not None and la.mask.paths:
            return la.mask.paths[0].points.device, la.mask.paths[0].points.dtype
    return torch.device("cpu"), torch.float32


def render(scene: Scene, width: int, height: int, *, background: ColorLike = None,
           backend: str = "shader") -> torch.Tensor:
    """Rasterize ``scene`` to [H, W, 4] straight RGBA in [0, 1] (RGB 0 where alpha is 0), or
    composited over ``background`` (opaque background → opaque image). Differentiable."""
    with _one_torch_thread():
        return _render(scene, width, height, background, backend)


def _render(scene: Scene, width: int, height: int, background: ColorLike, backend: str) -> torch.Tensor:
    w, h = _check_size(width, height)
    check_backend(backend, error=RenderError)
    dev, dt = _scene_device(scene)
    premult = scene_premult(scene, w, h, backend, dev, dt)
    bg = parse_background(background, premult.dtype, premult.device)
    if bg is None:
        return _unpremultiply(premult)
    a = premult[..., 3:4]
    out_a = a + (1 - a) * bg[3]
    out_rgb = premult[..., :3] + (1 - a) * bg[:3] * bg[3]
    if float(bg[3]) >= 1.0:
        return torch.cat([out_rgb.clamp(0, 1), torch.ones_like(out_a)], dim=-1)
    return _unpremultiply(torch.cat([out_rgb, out_a], dim=-1))


def render_planes(scene: Scene, width: int, height: int, background: ColorLike,
                  backend: str = "shader") -> torch.Tensor:
    """``to_rgb(render(scene, W, H, background=background), ...)`` as [1, 3, H, W] float32 RGB,
    the same bits forward and backward, with about half the glue's cost: the compositing runs on
    channel planes instead of on strided channels of [H, W, 4] (the optimization loop's render;
    3.3 of 7.6 ms CPU per iteration at 224² went to this glue). The background must be opaque
    (the loop's is an RGB colour)."""
    with _one_torch_thread():
        w, h = _check_size(width, height)
        check_backend(backend, error=RenderError)
        dev, dt = _scene_device(scene)
        bg = parse_background(background, dt, dev)
        if bg is None or float(bg[3]) < 1.0:
            raise RenderError(f"render_planes needs an opaque background, got {background!r}")
        premult = scene_premult(scene, w, h, backend, dev, dt)
        bg = bg.to(premult.dtype)
        p = premult.permute(2, 0, 1)
        rgb = p[:3] + (1 - p[3:4]) * bg[:3, None, None] * bg[3]  # _render's operations, in its order
        return rgb.clamp(0, 1).unsqueeze(0).float()  # to_rgb of an opaque image adds 0: the same values


def scene_premult(scene: Scene, w: int, h: int, backend: str, dev: torch.device, dt: torch.dtype
                  ) -> torch.Tensor:
    """The premultiplied image of a whole scene: one pass, or the compositor for its layers.

    A float32 layered scene that needs no gradient, on the shader backend, is drawn as
    ``render_array`` draws it (``forward.premult_array``: one pass with the fine stage's blend
    stack where that takes the scene). Gradients through layers: one pass with the blend stack and
    the backward through it (the twin's on the backends of ``LAYER_STACK_GRAD``, backward.comp's
    on the shader's with ``SHADER_STACK_GRAD``); else composite.py's torch passes."""
    if not needs_compositor(scene):
        return _premult(scene, w, h, backend, dev, dt)
    if backend == "shader" and dt == torch.float32 and not _wants_grad(scene):
        return torch.from_numpy(premult_array(scene, w, h, backend)).to(device=dev, dtype=dt)
    stack = backend in LAYER_STACK_GRAD or (backend == "shader" and SHADER_STACK_GRAD)
    flat = flatten(scene) if stack else None
    if flat is not None:  # one pass of the twin's stages, its backward through the blend stack
        paths = [p if isinstance(p.points, torch.Tensor) else dataclasses.replace(
            p, points=torch.from_numpy(p.points).to(device=dev, dtype=dt),
            fill=torch.from_numpy(p.fill).to(device=dev, dtype=dt)) for p in flat[0].paths]
        return _premult(Scene(scene.canvas, paths), w, h, backend, dev, dt, flat[1])

    def draw(paths: list) -> torch.Tensor:
        return _premult(Scene(scene.canvas, paths), w, h, backend, dev, dt)

    def tile(sub: Scene, tw: int, th: int) -> np.ndarray:  # pattern tiles: forward only
        return premult_array(sub, tw, th, backend)

    return composite(scene, w, h, draw, TorchOps(dt, dev), tile)


#: Backends whose ``render`` draws layers (gradients too) with the fine stage's blend stack and
#: the backward through it (the twin's); the others composite separate passes (composite.py).
LAYER_STACK_GRAD: tuple[str, ...] = ("reference",)
#: The shader backend's gradients of layered scenes through the blend stack and backward.comp's
#: backward through it (opacity, masks, every blend mode).
SHADER_STACK_GRAD = True


def _wants_grad(scene: Scene) -> bool:
    """Whether autograd would record a render of ``scene``: grad mode on and some tensor of its
    paths, paints, layer opacities or masks' paths requiring a gradient."""
    if not torch.is_grad_enabled():
        return False

    def paths_grad(paths: list) -> bool:
        for p in paths:
            ts = [p.points, p.fill]
            if p.stroke is not None:
                ts += [p.stroke.color, p.stroke.width]
            for g in (p.fill_paint, p.stroke.paint if p.stroke is not None else None):
                ts += g.tensors() if g is not None else []
            if any(isinstance(t, torch.Tensor) and t.requires_grad for t in ts):
                return True
        return False

    def layers_grad(layers: list) -> bool:
        for la in layers:
            if isinstance(la.opacity, torch.Tensor) and la.opacity.requires_grad:
                return True
            m = la.mask
            while m is not None:
                if paths_grad(m.paths) or layers_grad(m.layers):
                    return True
                m = m.mask
        return False

    return paths_grad(scene.paths) or layers_grad(scene.layers)


def _premult(scene: Scene, w: int, h: int, backend: str, dev: torch.device, dt: torch.dtype,
             markers: list | None = None) -> torch.Tensor:
    """The premultiplied image of ``scene``'s paths in one pass of the stages (no layers, or
    the layer ``markers`` of a flattened scene)."""
    packed = pack(scene, w, h)
    if markers:
        packed = insert_markers_torch(packed, markers)
    if packed["items"].shape[0] == 0:
        return torch.zeros((h, w, 4), dtype=dt, device=dev)
    st = _static(packed, _np_dtype(backend, dt))
    # The stages run on the CPU: copy there *before* the Function (differentiably), so that
    # its backward is a CPU node that autograd runs on the calling thread, the one that owns
    # the GL context (a CUDA input would put it on autograd's CUDA worker thread).
    cpu = [packed[k].cpu() for k in ("cubics", "item_color", "item_width")]
    paints = packed["paints"]
    if paints.requires_grad:  # a Gradient with tensors: its records take gradients too
        return _Raster.apply(*cpu, backend, st, w, h, paints.cpu()).to(dev)
    return _Raster.apply(*cpu, backend, st, w, h).to(dev)


def render_ids(scene: Scene, width: int, height: int, *,
               backend: str = "shader") -> tuple[np.ndarray, np.ndarray]:
    """Per pixel the index of the topmost scene path with coverage > 0.5 (−1: none), and per path
    the visible coverage Σ_px cov_k·Π_{j above}(1 − cov_j) summed over its fill and stroke items.

    The visible sums come from the backend's ``backward`` stage run with every item colour set to
    opaque white, paints off and dL/dR = (1, 0, 0, 0): then grad_color[k].r is exactly that sum.
    """
    with _one_torch_thread():
        return _render_ids(scene, width, height, backend)


def _render_ids(scene: Scene, width: int, height: int, backend: str) -> tuple[np.ndarray, np.ndarray]:
    w, h = _check_size(width, height)
    n_paths = len(scene.paths)
    packed = pack(scene, w, h)
    if packed["items"].shape[0] == 0:
        return np.full((h, w), -1, np.int64), np.zeros(n_paths, np.float64)
    be = get_backend(backend)
    dt = packed["cubics"].dtype
    np_dt = _np_dtype(backend, dt)
    st = _static(packed, np_dt)
    st["items"] = st["items"].copy()
    st["items"][:, 1] = -1
    cub = packed["cubics"].detach().cpu().numpy().astype(np_dt)
    wid = packed["item_width"].detach().cpu().numpy().astype(np_dt)
    ones = np.ones((st["items"].shape[0], 4), np_dt)
    tess, binned, item_ids = _forward_stages(be, cub, ones, wid, st, w, h, mode=1)
    item_path = packed["item_path"].numpy()
    ids = np.where(item_ids >= 0, item_path[np.maximum(item_ids, 0)], -1).astype(np.int64)
    g = np.zeros((h, w, 4), np_dt)
    g[..., 0] = 1
    out = be.backward(binned, tess["lines"], tess["line_flags"], st["items"], ones, wid, st["paints"],
                      w, h, g)
    visible = np.zeros(n_paths, np.float64)
    np.add.at(visible, item_path, np.asarray(out["grad_color"], np.float64)[:, 0])
    return ids, visible
