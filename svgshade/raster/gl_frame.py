"""The GPU state of one forward pass (:class:`GLFrame`) and the per-tile item lists.

Why a module of its own: the forward host (``gl.py``) fills a frame and the backward
(``gl_backward.py``) reads it; both import it from here, so neither imports the other.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svgshade.raster import gl_core
from svgshade.raster.contract import TILE, TILE_LOOP_FACTOR
from svgshade.raster.gl_core import BufferPool

__all__ = ["GLFrame", "tile_item_lists", "tile_loop_cost"]


class GLFrame:
    """The GPU state of one forward pass, kept so the backward can reuse it without re-uploading.

    Buffers (``frame.buffers[name]``, std430, tightly packed, counts below): ``cubics`` f32 [S, 8],
    ``seg_flags`` i32 [S], ``seg_item`` i32 [S], ``seg_count`` / ``line_offset`` i32 [S],
    ``lines`` f32 [L, 4], ``line_seg`` i32 [L], ``line_t`` f32 [L, 2], ``line_flags`` i32 [L],
    ``items`` i32 [I, 4], ``item_color`` f32 [I, 4], ``item_width`` f32 [I], ``paints`` f32
    [G, 96], ``item_bbox`` i32 [I, 4], ``item_tile_offset`` i32 [I], ``tile_start`` i32 [PT + 1],
    ``tile_refs`` i32 [R] (ascending per tile), ``tile_backdrop`` f32 [PT, TILE], fine's per-tile
    item lists ``tile_item_start`` i32 [TX*TY + 1] and ``tile_items`` i32 [PT, 2] (item, path-tile)
    in draw order, ``image`` f32 [H, W, 4] (mode 0; with a canvas over the SSBO limit only the last
    band of rows) or ``ids`` i32 [H, W] (mode 1). Buffers may be larger than their content.
    Small arrays also stay on the CPU: ``seg_count``, ``line_offset``, ``item_bbox``,
    ``item_tile_offset``, ``tile_start`` (numpy). The frame owns its buffers until it is garbage
    collected (or :meth:`release` is called); then the rasterizer reuses them for a later frame.
    """

    def __init__(self, pool: BufferPool, width: int, height: int) -> None:
        self.pool = pool
        self.buffers = pool.buffers
        self.width, self.height = width, height
        self.tx, self.ty = -(-width // TILE), -(-height // TILE)
        self.n_segs = self.n_lines = self.n_items = self.n_paints = 0
        self.n_path_tiles = self.n_refs = 0
        self.mode = 0
        self.host: dict[str, np.ndarray] = {}
        self.refs: dict[str, Any] = {}  # the numpy objects whose contents these buffers hold
        self._released = False
        self._recycle: Any = None

    def read(self, name: str, dtype: Any, shape: tuple[int, ...]) -> np.ndarray:
        """Read back the first ``prod(shape)`` elements of buffer ``name``."""
        return gl_core.read(self.buffers[name], dtype, shape)

    def line_params(self) -> tuple[np.ndarray, np.ndarray]:
        """(line_t [L, 2] f32, line_seg [L] i32): what the Bernstein reduction to control points
        needs after a fused forward (read back only when the backward runs)."""
        return (self.read("line_t", np.float32, (self.n_lines, 2)),
                self.read("line_seg", np.int32, (self.n_lines,)))

    def release(self) -> None:
        """Hand the buffers back to the rasterizer for reuse (the frame is unusable after)."""
        if not self._released and self._recycle is not None:
            self._released = True
            self._recycle.detach()
            self._recycle_fn(self.pool)

    def _recycle_fn(self, pool: BufferPool) -> None:  # replaced per frame
        pass


def tile_item_lists(bbox: np.ndarray, tile_offset: np.ndarray, n_pt: int, tiles_x: int, tiles_y: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Per canvas tile, the (item, path-tile) pairs whose bbox covers it, in draw order.

    Returns ``tile_item_start`` [TX*TY + 1] and ``tile_items`` [PT, 2], built on the CPU from
    item_bbox (PT entries, vectorized numpy): fine.comp and backward.comp then loop only over the
    items of their tile instead of every item.
    """
    ntiles = tiles_x * tiles_y
    w = (bbox[:, 2] - bbox[:, 0]).astype(np.int64)
    n = w * (bbox[:, 3] - bbox[:, 1])
    item_of = np.repeat(np.arange(bbox.shape[0], dtype=np.int64), n)
    local = np.arange(n_pt, dtype=np.int64) - tile_offset.astype(np.int64)[item_of]
    wi = np.maximum(w[item_of], 1)
    tile = (bbox[item_of, 1] + local // wi) * tiles_x + bbox[item_of, 0] + local % wi
    key = tile.astype(np.uint16) if ntiles <= 65536 else tile  # same order, faster sort
    order = np.argsort(key, kind="stable")  # stable: draw order within a tile
    pairs = np.empty((n_pt, 2), np.int32)
    pairs[:, 0] = item_of[order]
    pairs[:, 1] = order
    start = np.zeros(ntiles + 1, np.int32)
    np.cumsum(np.bincount(tile, minlength=ntiles), out=start[1:])
    return start, pairs


def tile_loop_cost(tile_item_start: np.ndarray, tile_items: np.ndarray, tile_start: np.ndarray,
                   extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(per canvas tile, a bound on the loop back-edges its fine / backward invocation runs;
    per tile-list entry, its line references). TILE_LOOP_FACTOR per entry and per reference
    (a layer marker, path-tile -1, has none), plus ``extra`` per entry where a stage runs more.
    Why: llvmpipe's loop cap (``gl.check_loop_budget``, ``gl_backward.LayerPlan``)."""
    pt = tile_items[:, 1].astype(np.int64)
    refs = np.where(pt >= 0, np.diff(tile_start.astype(np.int64))[np.maximum(pt, 0)], 0)
    per_entry = TILE_LOOP_FACTOR * (refs + 1)
    if extra is not None:
        per_entry = per_entry + extra
    cost = np.concatenate([[0], np.cumsum(per_entry)])
    start = np.asarray(tile_item_start, np.int64)
    return cost[start[1:]] - cost[start[:-1]], refs
