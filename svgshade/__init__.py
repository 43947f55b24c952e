"""svgshade: customize vector graphics from text, on a differentiable GLSL rasterizer."""

from __future__ import annotations

from typing import Any

from .errors import InputError, ModelNotFoundError, RenderError, SvgParseError, SvgshadeError
from .scene import Canvas, Gradient, GradientStop, Path, Scene, Stroke

__version__ = "0.1.0"

_LAZY = {
    "load_svg": ("svgshade.svg", "load_svg"),
    "save_svg": ("svgshade.svg", "save_svg"),
    "render": ("svgshade.raster.render", "render"),
    "render_batch": ("svgshade.raster.batch", "render_batch"),
    "render_ids": ("svgshade.raster.render", "render_ids"),
}


def __getattr__(name: str) -> Any:
    # Lazy so that importing svgshade does not start torch extensions or an OpenGL context.
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'svgshade' has no attribute {name!r}")


__all__ = [
    "Canvas", "Gradient", "GradientStop", "InputError", "ModelNotFoundError", "Path", "RenderError",
    "Scene", "Stroke", "SvgParseError", "SvgshadeError", "load_svg", "render", "render_batch", "render_ids",
    "save_svg",
]
