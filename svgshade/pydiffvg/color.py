"""Gradient paints of pydiffvg (plain holders of tensors, like diffvg's)."""

from __future__ import annotations

import torch


class LinearGradient:
    def __init__(
        self,
        begin: torch.Tensor | None = None,
        end: torch.Tensor | None = None,
        offsets: torch.Tensor | None = None,
        stop_colors: torch.Tensor | None = None,
    ) -> None:
        self.begin = torch.tensor([0.0, 0.0]) if begin is None else begin
        self.end = torch.tensor([0.0, 0.0]) if end is None else end
        self.offsets = torch.tensor([0.0]) if offsets is None else offsets
        self.stop_colors = torch.tensor([0.0, 0.0, 0.0, 0.0]) if stop_colors is None else stop_colors


class RadialGradient:
    """``radius`` is a 2-vector: the gradient is elliptical, axis-aligned (diffvg's convention)."""

    def __init__(
        self,
        center: torch.Tensor | None = None,
        radius: torch.Tensor | None = None,
        offsets: torch.Tensor | None = None,
        stop_colors: torch.Tensor | None = None,
    ) -> None:
        self.center = torch.tensor([0.0, 0.0]) if center is None else center
        self.radius = torch.tensor([0.0, 0.0]) if radius is None else radius
        self.offsets = torch.tensor([0.0]) if offsets is None else offsets
        self.stop_colors = torch.tensor([0.0, 0.0, 0.0, 0.0]) if stop_colors is None else stop_colors
