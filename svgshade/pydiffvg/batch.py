"""Batched rendering in the drop-in: several serialized scenes of one size → [B, H, W, 4].

Each entry of ``scene_args_list`` is a ``RenderFunction.serialize_scene`` list; the result is
diffvg's colour convention per scene, stacked, and differentiable. The colour passes of all
scenes go through one ``svgshade.raster.batch.premultiplied_batch`` (side by side on one canvas
when every scene stays inside its own), the coverage passes through a second one; where the
scenes cannot go side by side anyway (one scene, or one spilling out of its canvas) each is
rendered once with its coverage (``coverage.premultiplied_and_coverage``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from ..errors import InputError
from ..raster import batch as _batch
from ..raster.render import _check_size, _one_torch_thread
from . import device as _device
from . import render_pytorch as _rp
from .convert import to_packed
from .coverage import premultiplied_and_coverage


def render_batch(
    width: int,
    height: int,
    scene_args_list: Sequence[list[Any]],
    background_images: torch.Tensor | None = None,
) -> torch.Tensor:
    w, h = _check_size(width, height)
    if not scene_args_list:
        raise InputError("render_batch needs at least one serialized scene")
    scenes = [_rp.deserialize(list(a)) for a in scene_args_list]
    packs = []
    with _one_torch_thread():
        for sc in scenes:
            cw, ch = sc["canvas"]
            packed, refs = to_packed(w, h, float(cw), float(ch), sc["shapes"], sc["groups"])
            if refs:
                raise InputError(
                    "render_batch: gradient paints are not batched; render those scenes "
                    "with RenderFunction.apply"
                )
            packs.append(packed)
        need = [_rp._needs_coverage(p, []) for p in packs]
        outs = []
        be = _rp.backend
        with_cov = background_images is None and any(need)
        if with_cov and (len(packs) == 1 or not all(_batch._fits(p, w, h) for p in packs)):
            # one after another anyway: each scene's colour and coverage from one pass
            pairs = [
                premultiplied_and_coverage(p["cubics"], p["item_color"], p["item_width"],
                                           _batch.static_buffers(p, be), w, h, be)
                for p in packs
            ]
            premult = torch.stack([pm for pm, _ in pairs])
            cov = torch.stack([c for _, c in pairs])
        else:
            premult = _batch.premultiplied_batch(packs, w, h, be)
            if with_cov:
                covered = [_rp._coverage_pack(p) for p in packs]
                cov = _batch.premultiplied_batch(covered, w, h, be)[..., 3:4]
        for b in range(len(packs)):
            pm = premult[b]
            if background_images is not None:
                outs.append(_rp._over_background(pm, background_images[b], w, h))
            elif need[b]:
                a = pm[..., 3:4]
                safe = torch.where(a > 1e-6, a, torch.ones_like(a))
                rgb = torch.where(a > 1e-6, pm[..., :3] / safe * cov[b], torch.zeros_like(pm[..., :3]))
                outs.append(torch.cat([rgb, a], -1))
            else:
                outs.append(pm)
        return torch.stack(outs).to(_device.get_device())
