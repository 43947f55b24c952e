"""Premultiplied renders of packed scenes, and ``svgshade.render_batch``: B scenes of one size → [B, H, W, 4].

Why a module of its own: the pydiffvg drop-in needs the rasterizer's premultiplied output (diffvg's
colour convention is computed from it) and renders of one packed geometry with other colours
(coverage passes), which ``svgshade.render``'s straight-alpha result cannot give without a lossy
divide. Batches go through one GL dispatch chain when they can: the scenes are laid side by side
on one canvas, each in its own column of tiles, when every scene's geometry (its control points'
hull plus the stroke half-width and a pixel of antialiasing) stays inside its own canvas, so no
scene can bleed into a neighbour. Otherwise the scenes are rendered one after another on the same
context; the result is the same either way.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..errors import RenderError
from ..scene import Scene
from .composite import needs_compositor
from .pack import pack
from .render import (
    ColorLike,
    _check_size,
    _np_dtype,
    _one_torch_thread,
    _Raster,
    _scene_device,
    _static,
    _unpremultiply,
    parse_background,
    scene_premult,
)

TILE_GAP = 16  # pixels between side-by-side scenes: one binning tile, so tiles never straddle two scenes


def static_buffers(packed: dict[str, torch.Tensor], backend: str) -> dict[str, np.ndarray]:
    """The non-differentiable buffers of a packed scene (item table, flags, paint records)."""
    return _static(packed, _np_dtype(backend, packed["cubics"].dtype))


def raster(
    cubics: torch.Tensor,
    item_color: torch.Tensor,
    item_width: torch.Tensor,
    st: dict[str, np.ndarray],
    w: int,
    h: int,
    backend: str = "shader",
    paints: torch.Tensor | None = None,
) -> torch.Tensor:
    """Premultiplied [H, W, 4] (CPU) of packed buffers; differentiable in cubics, colours, widths
    (and in the paint records when ``paints`` requires grad: a Gradient with tensors)."""
    if st["items"].shape[0] == 0:
        return torch.zeros((h, w, 4), dtype=cubics.dtype)
    extra = [paints.cpu()] if paints is not None and paints.requires_grad else []
    return _Raster.apply(cubics.cpu(), item_color.cpu(), item_width.cpu(), backend, st, w, h, *extra)


def premultiplied(scene: Scene, width: int, height: int, backend: str = "shader") -> torch.Tensor:
    """Premultiplied RGBA [H, W, 4] of one scene, on the scene's device; differentiable."""
    w, h = _check_size(width, height)
    dev, dt = _scene_device(scene)
    with _one_torch_thread():
        if needs_compositor(scene):  # layers: composited from runs (raster/composite.py)
            return scene_premult(scene, w, h, backend, dev, dt)
        packed = pack(scene, w, h)
        st = static_buffers(packed, backend)
        return raster(packed["cubics"], packed["item_color"], packed["item_width"], st, w, h, backend,
                      packed["paints"]).to(dev)


def _fits(packed: dict[str, torch.Tensor], w: int, h: int) -> bool:
    """Every segment's grown control hull lies inside the canvas."""
    cub = packed["cubics"].detach()
    if cub.shape[0] == 0:
        return True
    xy = cub.reshape(-1, 4, 2).cpu()
    grow = packed["item_width"].detach().cpu()[packed["seg_item"].long()] / 2 + 1.0
    lo = xy.amin(1) - grow[:, None]
    hi = xy.amax(1) + grow[:, None]
    return bool((lo >= 0).all() and hi[:, 0].le(w).all() and hi[:, 1].le(h).all())


def premultiplied_batch(
    packs: Sequence[dict[str, torch.Tensor]], w: int, h: int, backend: str = "shader"
) -> torch.Tensor:
    """[B, H, W, 4] premultiplied (CPU) of packed scenes of one size, side by side in one pass when safe."""
    if not packs:
        return torch.zeros((0, h, w, 4))
    # Only scenes inside their canvases go side by side. (A gap as wide as the sideways spill was
    # tried: a scene spilling past the right edge and the top differed from its single render in
    # row 0, an edge case of the rasterizer's clipping not pinned down yet.)
    gap = 0.0
    if len(packs) == 1 or not all(_fits(p, w, h) for p in packs):
        return torch.stack(
            [
                raster(
                    p["cubics"], p["item_color"], p["item_width"], static_buffers(p, backend), w, h, backend,
                    p["paints"],
                )
                for p in packs
            ]
        )
    # each scene starts on a tile boundary, at least one empty tile column after the previous one
    stride = -(-(w + int(gap + 1) + TILE_GAP) // TILE_GAP) * TILE_GAP
    cubics, colors, widths, seg_item, seg_flags, items, paints = [], [], [], [], [], [], []
    n_items = n_paints = 0
    for b, p in enumerate(packs):
        shift = torch.tensor([stride * b, 0.0] * 4, dtype=p["cubics"].dtype)
        cubics.append(p["cubics"].cpu() + shift)
        colors.append(p["item_color"].cpu())
        widths.append(p["item_width"].cpu())
        seg_item.append(p["seg_item"] + n_items)
        seg_flags.append(p["seg_flags"])
        it = p["items"].clone()
        it[:, 1] = torch.where(it[:, 1] >= 0, it[:, 1] + n_paints, it[:, 1])
        items.append(it)
        rec = p["paints"].clone()
        if rec.shape[0]:
            # the record's affine maps pixel → gradient space: fold in the column's shift
            rec[:, 8] -= rec[:, 4] * stride * b
            rec[:, 9] -= rec[:, 5] * stride * b
        paints.append(rec)
        n_items += it.shape[0]
        n_paints += rec.shape[0]
    merged = {
        "cubics": torch.cat(cubics),
        "item_color": torch.cat(colors),
        "item_width": torch.cat(widths),
        "seg_item": torch.cat(seg_item),
        "seg_flags": torch.cat(seg_flags),
        "items": torch.cat(items),
        "paints": torch.cat(paints).reshape(-1, 96),
    }
    big_w = stride * (len(packs) - 1) + w
    img = raster(
        merged["cubics"],
        merged["item_color"],
        merged["item_width"],
        static_buffers(merged, backend),
        big_w,
        h,
        backend,
        merged["paints"],
    )
    return torch.stack([img[:, stride * b : stride * b + w] for b in range(len(packs))])


def render_batch(
    scenes: Sequence[Scene], width: int, height: int, *, background: ColorLike = None, backend: str = "shader"
) -> torch.Tensor:
    """``svgshade.render`` of several scenes of one size: [B, H, W, 4], differentiable, one pass
    when every scene stays inside its canvas (see the module docstring)."""
    w, h = _check_size(width, height)
    if backend not in ("shader", "reference"):
        raise RenderError(f"unknown backend {backend!r} (use 'shader' or 'reference')")
    if len(scenes) == 0:
        raise RenderError("render_batch needs at least one scene")
    with _one_torch_thread():
        dev, dt = _scene_device(scenes[0])
        if any(needs_compositor(s) for s in scenes):  # layers: one scene at a time
            premult = torch.stack([scene_premult(s, w, h, backend, dev, dt).cpu() for s in scenes])
        else:
            premult = premultiplied_batch([pack(s, w, h) for s in scenes], w, h, backend)
        premult = premult.to(device=dev, dtype=dt)
        bg = parse_background(background, premult.dtype, premult.device)
        if bg is None:
            return _unpremultiply(premult)
        a = premult[..., 3:4]
        out_rgb = premult[..., :3] + (1 - a) * bg[:3] * bg[3]
        out_a = a + (1 - a) * bg[3]
        if float(bg[3]) >= 1.0:
            return torch.cat([out_rgb.clamp(0, 1), torch.ones_like(out_a)], dim=-1)
        return _unpremultiply(torch.cat([out_rgb, out_a], dim=-1))
