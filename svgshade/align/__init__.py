"""Stage 2, path alignment: reuse the exemplar's paths on the customized image.

``align(exemplar, image)`` returns the initial customized Scene (moved exemplar paths plus traced
new ones, in a sound layer order) and an :class:`AlignReport`.
"""

from __future__ import annotations

# Imported eagerly: the function ``align`` must win over the submodule of the same name.
from .align import AlignOptions, align
from .components import ComponentOptions, find_components
from .report import AlignReport, Match
from .trace import trace_mask

__all__ = ["AlignOptions", "AlignReport", "ComponentOptions", "Match", "align", "find_components",
           "trace_mask"]
