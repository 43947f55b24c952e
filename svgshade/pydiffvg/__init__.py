"""``svgshade.pydiffvg``: the public API of diffvg's ``pydiffvg`` on svgshade's GLSL rasterizer.

Scripts written against pydiffvg run unmodified through ``python -m svgshade.pydiffvg SCRIPT``,
which binds ``import pydiffvg`` to this package (nothing named ``pydiffvg`` is installed, so a
real pydiffvg is never shadowed). ``docs/pydiffvg.md`` lists what differs from diffvg.
"""

from __future__ import annotations

from .color import LinearGradient, RadialGradient
from .device import get_device, get_use_gpu, set_device, set_use_gpu
from .image import imread, imwrite
from .parse_svg import svg_to_scene
from .pixel_filter import FilterType, PixelFilter
from .render_pytorch import ColorType, OutputType, RenderFunction, ShapeType, set_print_timing
from .save_svg import save_svg
from .shape import Circle, Ellipse, Path, Polygon, Rect, ShapeGroup, from_svg_path

__all__ = [
    "Circle",
    "ColorType",
    "Ellipse",
    "FilterType",
    "LinearGradient",
    "OutputType",
    "Path",
    "PixelFilter",
    "Polygon",
    "RadialGradient",
    "Rect",
    "RenderFunction",
    "ShapeGroup",
    "ShapeType",
    "from_svg_path",
    "get_device",
    "get_use_gpu",
    "imread",
    "imwrite",
    "render_batch",
    "save_svg",
    "set_device",
    "set_print_timing",
    "set_use_gpu",
    "svg_to_scene",
]


def render_batch(*a, **k):  # type: ignore[no-untyped-def]
    from .batch import render_batch as _rb

    return _rb(*a, **k)
