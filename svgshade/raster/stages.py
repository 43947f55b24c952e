"""The stage table: every shader of ``shaders/`` with its numpy twin and its bindings.

Why a table: the shader backend and the numpy twin are two ports of one pipeline (as Vello's
``shaders.rs`` pairs each WGSL stage with its CPU port). Listing each stage once, with the
function that computes the same outputs in numpy and the buffer bound at each binding index,
makes a stage without a twin visible: the shader-vs-twin tests iterate over :data:`STAGES`, and
the hosts (``gl.py``, ``glpy``) bind buffers by these lists (``gl_core.bind``).

Binding names are the array names of the shader's ``layout(std430, binding = k)`` blocks
(``a|b`` where a switch picks one of two); a test reads every shader and checks them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Stage:
    """One compute shader ``shaders/<name>.comp``: its twin, bindings and dispatch grid.

    The twin is the function ``name`` of ``svgshade.raster.<module>``, imported when first asked
    for: the hosts read this table for bindings on every render, and a forward render should not
    import the backward's twin (``tests/test_render_cli.py``).
    """

    name: str
    module: str  # the numpy twin's module in svgshade.raster
    bindings: tuple[str, ...]
    grid: str  # what one invocation handles

    @property
    def twin(self) -> Callable[..., Any]:
        """The numpy function computing this shader's outputs."""
        return getattr(importlib.import_module(f"svgshade.raster.{self.module}"), self.name)

    def binding(self, name: str) -> int:
        """The binding index of buffer ``name`` (one of the ``a|b`` alternatives counts)."""
        for k, entry in enumerate(self.bindings):
            if name in entry.split("|"):
                return k
        raise KeyError(f"{self.name}.comp has no buffer {name!r}")


STAGES: tuple[Stage, ...] = (
    Stage("stroke_expand", "stroke_expand",
          ("vtx", "vtx_tin", "vtx_tout", "vtx_flags", "vtx_poly", "poly_info", "poly_param", "vtx_count",
           "vtx_offset", "pts", "pt_link", "lines", "line_seg", "line_flags"),
          "PASS 0, 1: polyline vertex; PASS 2: outline point"),
    Stage("tessellate_count", "tessellate", ("cubics", "seg_count", "seg_flags"), "cubic"),
    Stage("tessellate_emit", "tessellate",
          ("cubics", "seg_count", "line_offset", "seg_flags", "lines", "line_seg", "line_t", "line_flags"),
          "cubic"),
    Stage("binning_count", "binning",
          ("lines", "line_seg", "seg_item", "items", "item_width", "item_bbox", "item_tile_offset",
           "tile_count"), "line (PASS 0: the first six bindings)"),
    Stage("binning_fill", "binning",
          ("lines", "line_seg", "seg_item", "items", "item_width", "item_bbox", "item_tile_offset",
           "tile_cursor", "tile_start", "tile_refs"), "line"),
    Stage("backdrop", "binning",
          ("lines", "items", "item_width", "item_bbox", "item_tile_offset", "tile_start", "tile_refs",
           "tile_backdrop", "tile_own"), "PASS 0 path-tile, PASS 1 (item, tile row band)"),
    Stage("fine", "fine",
          ("lines", "line_flags", "items", "item_color", "item_width", "tile_item_start", "tile_items",
           "tile_start", "tile_refs", "tile_backdrop", "paints", "image|ids", "cov_image", "z_out"),
          "pixel row of a tile"),
    Stage("backward_prep", "backward",
          ("lines", "items", "item_bbox", "item_tile_offset", "tile_items", "tile_start", "tile_refs",
           "fix", "line_info"), "(item, path-tile)"),
    Stage("backward", "backward",
          ("lines", "line_flags", "items", "item_color", "item_width", "paints", "tile_item_start",
           "tile_items", "tile_start", "tile_refs", "tile_backdrop", "grad_image", "out_lines",
           "out_items", "cov_cache", "grad_cov|layer_buf"), "pixel row of a tile"),
    Stage("reduce", "backward",
          ("lines", "line_info", "items", "item_bbox", "item_tile_offset", "row_grad", "grad_lines",
           "ref_slots", "ref_order", "line_ref_start", "item_slots", "grad_items"), "line, then item"),
)

BY_NAME: dict[str, Stage] = {s.name: s for s in STAGES}


def stage(name: str) -> Stage:
    """The table entry of ``shaders/<name>.comp``."""
    return BY_NAME[name]
