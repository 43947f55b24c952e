"""The premultiplied image and diffvg's covered fraction from one rasterizer pass.

Why: diffvg's colour convention needs, beside the premultiplied image P, the covered fraction C
(the same geometry drawn opaque white without paints). Rendering that as a second scene costs a
second tessellation, binning, fine and backward for the same coverage; fine's mode 2 composites
both from one coverage evaluation and the backward takes both gradients in the same passes
(``shaders/fine.comp`` COV_OUT, ``shaders/backward.comp`` BW_COV_OUT, their numpy twins).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from ..raster.render import forward_frame, raster_backward


class _RasterCov(torch.autograd.Function):
    """[H, W, 5]: premultiplied RGBA and C = 1 - prod(1 - cov), differentiable in cubics,
    colours (through RGBA only) and widths."""

    @staticmethod
    def forward(ctx, cubics, item_color, item_width, backend, st, w, h, paints=None):  # type: ignore[override]
        ctx.with_paints = paints is not None
        img = forward_frame(ctx, cubics, item_color, item_width, backend, st, w, h, mode=2)
        return torch.from_numpy(np.ascontiguousarray(img)).to(dtype=cubics.dtype)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_img):  # type: ignore[override]
        # the same reduction as svgshade.render's Function: the backends take the 5-channel
        # gradient as they take the 4-channel one (C does not depend on the paints)
        return raster_backward(ctx, grad_img)


def premultiplied_and_coverage(
    cubics: torch.Tensor, item_color: torch.Tensor, item_width: torch.Tensor, st: dict[str, Any],
    w: int, h: int, backend: str = "shader", paints: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(premultiplied [H, W, 4], covered fraction [H, W, 1]) on the CPU, from one pass."""
    if st["items"].shape[0] == 0:
        z = torch.zeros((h, w, 5), dtype=cubics.dtype)
        return z[..., :4], z[..., 4:]
    args = [cubics.cpu(), item_color.cpu(), item_width.cpu(), backend, st, w, h]
    if paints is not None and paints.requires_grad:
        args.append(paints.cpu())
    five = _RasterCov.apply(*args)
    return five[..., :4], five[..., 4:]
