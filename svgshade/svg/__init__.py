"""SVG in and out: ``load_svg`` (safe parse into a Scene) and ``save_svg`` (clean SVG back)."""

from __future__ import annotations

from typing import Any

from .parse import SvgUnsupportedWarning, load_svg


def __getattr__(name: str) -> Any:
    # The writer is imported on first use: its xml.sax import pulls in urllib.request and email,
    # a cost every `svgshade render` would pay for nothing.
    if name in ("save_svg", "scene_to_svg_string"):
        from . import write

        return getattr(write, name)
    raise AttributeError(f"module 'svgshade.svg' has no attribute {name!r}")


__all__ = ["SvgUnsupportedWarning", "load_svg", "save_svg", "scene_to_svg_string"]
