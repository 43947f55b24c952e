"""A stand-in for diffvg's compiled module ``diffvg`` (its enums only), bound by the runner when no
real ``diffvg`` is importable: scripts that name ``diffvg.FilterType.box`` or the shape types run."""

from __future__ import annotations

from .pixel_filter import FilterType
from .render_pytorch import ColorType, ShapeType

__all__ = ["ColorType", "FilterType", "ShapeType"]
