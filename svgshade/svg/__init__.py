"""SVG in and out: ``load_svg`` (safe parse into a Scene) and ``save_svg`` (clean SVG back)."""

from __future__ import annotations

from .parse import SvgUnsupportedWarning, load_svg
from .write import save_svg, scene_to_svg_string

__all__ = ["SvgUnsupportedWarning", "load_svg", "save_svg", "scene_to_svg_string"]
