"""pydiffvg's pixel filter, accepted for compatibility.

svgshade integrates exact area coverage per pixel: that is the limit of diffvg's box filter of
radius 0.5 (its default) as the sample count grows. Other filter types and radii are accepted
and recorded, and rendering still uses the exact box; ``docs/pydiffvg.md`` says so.
"""

from __future__ import annotations

from enum import IntEnum

import torch


class FilterType(IntEnum):
    box = 0
    tent = 1
    radial_parabolic = 2
    hann = 3


class PixelFilter:
    def __init__(self, type: FilterType = FilterType.box, radius: torch.Tensor | None = None) -> None:  # noqa: A002
        self.type = type
        self.radius = torch.tensor(0.5) if radius is None else radius
