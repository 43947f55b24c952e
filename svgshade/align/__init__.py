"""Stage 2, path alignment: reuse the exemplar's paths on the customized image.

``align(exemplar, image)`` returns the initial customized Scene (moved exemplar paths plus traced
new ones, in a sound layer order) and an :class:`AlignReport`.
"""

from __future__ import annotations

from typing import Any

_LAZY = {
    "align": ("svgshade.align.align", "align"),
    "AlignOptions": ("svgshade.align.align", "AlignOptions"),
    "AlignReport": ("svgshade.align.report", "AlignReport"),
    "find_components": ("svgshade.align.components", "find_components"),
    "trace_mask": ("svgshade.align.trace", "trace_mask"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'svgshade.align' has no attribute {name!r}")


__all__ = ["AlignOptions", "AlignReport", "align", "find_components", "trace_mask"]
