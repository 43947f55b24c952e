"""Stage 2, path alignment: reuse the exemplar's paths on the customized image.

``align(exemplar, image)`` returns the initial customized Scene (moved exemplar paths plus traced
new ones, in a sound layer order) and an :class:`AlignReport`. It runs the phases in order, one
module each: keep in place (``keep``), descriptor match (``descriptor_match``), register
(``register``), accept (``accept``), containers and hidden parts (``follow``), trace
(``new_paths``), layer order (``layers``); :class:`AlignOptions` groups their options the same way.
"""

from __future__ import annotations

# Imported eagerly: the function ``align`` must win over the submodule of the same name.
from .align import align
from .components import ComponentOptions, find_components
from .options import (
                      AcceptOptions,
                      AlignOptions,
                      FollowOptions,
                      KeepOptions,
                      LayerOptions,
                      MatchOptions,
                      RegisterOptions,
                      TraceOptions,
)
from .report import AlignReport, Match
from .reuse import path_key
from .trace import trace_mask

__all__ = ["AcceptOptions", "AlignOptions", "AlignReport", "ComponentOptions", "FollowOptions", "KeepOptions",
           "LayerOptions", "Match", "MatchOptions", "RegisterOptions", "TraceOptions", "align",
           "find_components", "path_key", "trace_mask"]
