"""The backward stage of the shader backend: ``shaders/backward.comp`` plus ``shaders/reduce.comp``.

Why two reduction paths: float ``atomicAdd`` (``GL_NV_shader_atomic_float`` /
``GL_EXT_shader_atomic_float``) is the cheapest way to sum per-pixel gradients into lines, but it is
a vendor extension and its sums depend on the threads' order, so runs are not bit-reproducible.
Without it, inside ``gl_core.reproducible()`` (the optimizer's loop) or with
``SVGSHADE_FLOAT_ATOMICS=0``, every workgroup writes one slot per (path-tile, reference) and per
path-tile, and ``reduce.comp`` sums the slots per line and per item, so every output element has
one writer and no extension is needed. Both paths share the per-pixel math and the backdrop
reduction (docs/architecture.md, "Stage 4: backward").

This module sits on ``gl_core`` and ``gl_frame`` only; the host (``gl.GLRasterizer``) calls it,
and it never imports the host.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from svgshade.errors import RenderError
from svgshade.raster import contract
from svgshade.raster import gl_core as gl
from svgshade.raster.contract import (
    BLEND_END_LOOP_COST,
    BLEND_NORMAL,
    KIND_END_LAYER,
    KIND_STROKE,
    LLVMPIPE_LOOP_LIMIT,
    LOCAL_1D,
    PAINT_STRIDE,
    TILE,
)
from svgshade.raster.gl_frame import tile_item_lists, tile_loop_cost
from svgshade.raster.layer_items import is_marker, layer_tile_lists, stack_slots
from svgshade.raster.stages import stage

__all__ = ["LayerPlan", "backward", "backward_frame", "layer_plan", "snap_shift"]

# Largest per-pixel coverage cache (bytes) kept between the two passes; above it, pass 2
# recomputes coverage. Off by default: on llvmpipe recomputing is faster than the cache's
# per-lane stores and loads (docs/architecture.md, "Backward speed paths", has the numbers and
# the command). Module level so tests can force either path.
COV_CACHE_BYTES = 0
# Run the backward without the snap shift when no referenced line sits on a multiple of 1/2 px
# (the shift is then the identity). Module level so a test can compare both paths.
SKIP_UNMOVED_SNAP = True
_EXT_MARKER = "// @float-atomics-extension@"
_programs: dict[tuple[Any, ...], Any] = {}
_own_pool: gl.BufferPool | None = None


def _float_atomic_extension() -> str | None:
    """The float-atomics extension to enable, or None for the portable fallback."""
    if not gl.has_float_atomics():
        return None
    ext = gl.context().extensions
    return "GL_NV_shader_atomic_float" if "GL_NV_shader_atomic_float" in ext else "GL_EXT_shader_atomic_float"


def snap_shift() -> float | None:
    """The contract's snap shift (px) for coordinates on multiples of 1/2, or None without one.

    Read from ``svgshade.raster.contract.SNAP_SHIFT``, the value the numpy twin uses too; a
    function so that a test can switch the shift off and compare.
    """
    v = contract.SNAP_SHIFT
    return float(v) if v else None


def _snap_defines() -> dict[str, Any]:
    v = snap_shift()
    return {} if v is None else {"BW_SNAP": repr(v)}


class LayerPlan:
    """The layered backward's scratch (backward.comp BW_LAYERS, binding 15): per tile its first
    unit of 256 vec4 (-1 without markers) and its first marker's ordinal, the opacity row sums,
    then the units (the forward's stack, each END's two buffers, each segment's adjoint and z)."""

    def __init__(self, items: np.ndarray, start: np.ndarray, pairs: np.ndarray, prep_pairs: np.ndarray
                 ) -> None:
        self.prep_pairs = prep_pairs  # every (item, path-tile) once, for backward_prep.comp
        kind = items[:, 0]
        # other blend modes than source-over: backward.comp's BW_BLEND_MODES variant
        self.modes = bool((items[kind == KIND_END_LAYER, 2] != BLEND_NORMAL).any())
        self.depth = stack_slots(items)  # as fine.comp's LAYER_DEPTH
        is_m = pairs[:, 1] < 0 if pairs.shape[0] else np.zeros(0, bool)
        cm = np.concatenate([[0], np.cumsum(is_m, dtype=np.int64)])
        mbase = cm[np.asarray(start, np.int64)]  # [NT + 1]
        m = np.diff(mbase)
        units = np.where(m > 0, self.depth + 4 * m + 2, 0)
        ubase = np.concatenate([[0], np.cumsum(units)])[:-1]
        nt = m.shape[0]
        self.marker_items = pairs[is_m, 0].astype(np.int64)
        self.opg_base = -(-(2 * nt + 1) // 4) * 4  # the shader reads the rest as vec4
        self.unit_base = self.opg_base + self.marker_items.shape[0] * TILE
        self.floats = self.unit_base + int(units.sum()) * 4 * TILE * TILE
        self.header = np.concatenate([np.where(m > 0, ubase, -1), mbase]).astype(np.int32)
        self._start, self._pairs, self._items = np.asarray(start, np.int64), pairs, items

    def fits(self) -> bool:
        """Whether the scratch fits one storage buffer (int32 float offsets, the SSBO limit)."""
        return self.floats < 2**31 - 1 and self.floats * 4 <= gl.max_ssbo_bytes()

    def within_loop_cap(self, tile_start: np.ndarray) -> bool:
        """Whether every tile's layered backward stays under llvmpipe's loop cap (always true on
        other drivers). Why: the cap cuts a loop nest silently, and blend-mode ENDs cost far more
        back-edges in the backward than in fine.comp, so a tile the forward's check lets through
        could return wrong gradients without a word (contract.BLEND_END_LOOP_COST)."""
        if not self.modes or self._pairs.shape[0] == 0:
            return True
        pairs, items = self._pairs, self._items
        it = items[pairs[:, 0]]
        blend_end = (pairs[:, 1] < 0) & (it[:, 0] == KIND_END_LAYER) & (it[:, 2] != BLEND_NORMAL)
        per_tile, _ = tile_loop_cost(self._start, pairs, tile_start, BLEND_END_LOOP_COST * blend_end)
        if int(per_tile.max()) <= LLVMPIPE_LOOP_LIMIT:
            return True
        return not gl.is_llvmpipe()

    def shader_can_run(self, tile_start: np.ndarray) -> bool:
        """Whether backward.comp takes this frame (else the twin computes the same gradients)."""
        return self.fits() and self.within_loop_cap(tile_start)


def layer_plan(items: np.ndarray, bbox: np.ndarray, tile_offset: np.ndarray, n_pt: int, tiles_x: int,
               tiles_y: int) -> tuple[np.ndarray, np.ndarray, LayerPlan | None]:
    """The per-tile item lists of a frame (with its markers, ``layer_items.layer_tile_lists``)
    and the layered backward's plan (None without markers)."""
    items = np.asarray(items, np.int32).reshape(-1, 4)
    plain = tile_item_lists(bbox, tile_offset, n_pt, tiles_x, tiles_y)
    if not is_marker(items[:, 0]).any():
        return (*plain, None)
    start, pairs = layer_tile_lists(items, bbox, tile_offset, n_pt, tiles_x, tiles_y)
    return start, pairs, LayerPlan(items, start, pairs, plain[1])


def _backward_program(ext: str | None, strokes: bool, paints: bool, cov_cache: bool,
                      use_snap: bool = True, cov_out: bool = False, z_in: bool = False,
                      paint_grad: bool = False, layers: int = 0, modes: bool = False) -> Any:
    """backward.comp compiled with or without the float-atomics extension (cached); without
    the snap shift when ``use_snap`` is false (no line moves); with the coverage channel's
    gradient (fine's mode 2) when ``cov_out``; reading pass 1 from fine's z_out when ``z_in``."""
    snap = _snap_defines() if use_snap else {}
    key = ("backward", ext or "", int(strokes), int(paints), int(cov_cache), snap.get("BW_SNAP", ""),
           int(cov_out), int(z_in), int(paint_grad), layers, int(modes))
    prog = _programs.get(key)
    if prog is None:
        path = gl.shader_dir() / "backward.comp"
        if not path.is_file():
            raise RenderError(f"shader shaders/backward.comp not found in {gl.shader_dir()}")
        lines = path.read_text(encoding="utf-8").split("\n")
        defines: dict[str, Any] = {"PAINTS_BINDING": 5, "HAS_STROKES": int(strokes),
                                   "HAS_PAINTS": int(paints), "BW_COV_CACHE": int(cov_cache), **snap}
        if cov_out:
            defines["BW_COV_OUT"] = 1
        if z_in:
            defines["BW_Z_IN"] = 1
        if paint_grad:
            defines["PAINT_GRAD"] = 1
        if layers:
            defines["BW_LAYERS"] = layers
        if modes:
            defines["BW_BLEND_MODES"] = 1
        if ext is not None:
            if not lines[0].startswith(_EXT_MARKER):
                raise RenderError("shaders/backward.comp:1: the float-atomics marker line is missing")
            lines[0] = f"#extension {ext} : require"  # same line count, so errors keep their lines
            defines["BW_FLOAT_ATOMICS"] = 1
        prog = gl.compile_source("\n".join(lines), "shaders/backward.comp", defines)
        _programs[key] = prog
    return prog


def _pool(rasterizer: Any) -> gl.BufferPool:
    global _own_pool
    pool = getattr(rasterizer, "pool", None)
    if isinstance(pool, gl.BufferPool):
        return pool
    if _own_pool is None:
        _own_pool = gl.BufferPool()
    return _own_pool


def _arr(x: Any, dtype: Any, name: str, shape_tail: tuple[int, ...] = ()) -> np.ndarray:
    a = np.ascontiguousarray(np.asarray(x), dtype=dtype)
    if a.ndim != 1 + len(shape_tail) or tuple(a.shape[1:]) != shape_tail:
        want = "[N" + "".join(f", {s}" for s in shape_tail) + "]"
        raise RenderError(f"backward: {name} must have shape {want}, got {tuple(a.shape)}")
    return a


def _split_grad(grad_image: Any, height: int, width: int) -> tuple[np.ndarray, np.ndarray | None]:
    """dL/d(image) [H, W, 4] and, for fine's mode 2 output [H, W, 5], dL/d(coverage) [H, W]."""
    g = np.asarray(grad_image, dtype=np.float32)
    if g.shape == (height, width, 5):
        return np.ascontiguousarray(g[..., :4]), np.ascontiguousarray(g[..., 4])
    if g.shape != (height, width, 4):
        raise RenderError(f"backward: grad_image must have shape ({height}, {width}, 4) or "
                          f"({height}, {width}, 5), got {g.shape}")
    return np.ascontiguousarray(g), None


def _zeros_out(n_lines: int, n_items: int, n_paints: int | None = None) -> dict[str, np.ndarray]:
    out = {"grad_lines": np.zeros((n_lines, 4), np.float32),
           "grad_color": np.zeros((n_items, 4), np.float32),
           "grad_width": np.zeros(n_items, np.float32)}
    if n_paints is not None:
        out["grad_paints"] = np.zeros((n_paints, PAINT_STRIDE), np.float32)
    return out


def backward(
    rasterizer: Any,
    binned: dict[str, np.ndarray],
    lines: np.ndarray,
    line_flags: np.ndarray,
    items: np.ndarray,
    item_color: np.ndarray,
    item_width: np.ndarray,
    paints: np.ndarray,
    width: int,
    height: int,
    grad_image: np.ndarray,
    paint_grad: bool = False,
) -> dict[str, np.ndarray]:
    """Gradients of the loss w.r.t. lines [L,4], item colours [I,4] and stroke widths [I]
    (and with ``paint_grad`` the paint records [G, PAINT_STRIDE] as ``grad_paints``).

    ``grad_image`` is dL/d(premultiplied image) [H, W, 4], or [H, W, 5] with dL/d(coverage) of
    fine's mode 2 as the fifth channel. Uses the float-atomics fast path when
    :func:`svgshade.raster.gl.has_float_atomics` allows it, else the slot fallback.
    """
    width, height = int(width), int(height)
    if width <= 0 or height <= 0:
        raise RenderError(f"backward: canvas size must be positive, got {width}x{height}")
    lines_a = _arr(lines, np.float32, "lines", (4,))
    n_lines = lines_a.shape[0]
    flags_a = _arr(line_flags, np.int32, "line_flags")
    items_a = _arr(items, np.int32, "items", (4,))
    n_items = items_a.shape[0]
    color_a = _arr(item_color, np.float32, "item_color", (4,))
    width_a = _arr(item_width, np.float32, "item_width")
    paints_a = np.ascontiguousarray(np.asarray(paints, dtype=np.float32).reshape(-1))
    grad_a, grad_q = _split_grad(grad_image, height, width)
    if flags_a.shape[0] != n_lines or color_a.shape[0] != n_items or width_a.shape[0] != n_items:
        raise RenderError("backward: line_flags must match lines, item_color and item_width must match items")
    try:
        bbox = _arr(binned["item_bbox"], np.int32, "item_bbox", (4,))
        tile_offset = _arr(binned["item_tile_offset"], np.int32, "item_tile_offset")
        tile_start = _arr(binned["tile_start"], np.int32, "tile_start")
        tile_refs = _arr(binned["tile_refs"], np.int32, "tile_refs")
        backdrop = np.ascontiguousarray(np.asarray(binned["tile_backdrop"], dtype=np.float32))
    except KeyError as exc:
        raise RenderError(f"backward: binned is missing {exc.args[0]!r}") from None
    n_pt = tile_start.shape[0] - 1
    n_refs = tile_refs.shape[0]
    if bbox.shape[0] != n_items or tile_offset.shape[0] != n_items or n_pt < 0:
        raise RenderError("backward: binned does not match items (item_bbox, item_tile_offset, tile_start)")
    if backdrop.size != n_pt * TILE or int(tile_start[-1]) != n_refs:
        raise RenderError("backward: tile_backdrop must be [PT, 16], tile_start must end at len(tile_refs)")
    if n_refs and (int(tile_refs.min()) < 0 or int(tile_refs.max()) >= n_lines):
        raise RenderError("backward: tile_refs holds line indices out of range")
    n_paints = paints_a.size // PAINT_STRIDE
    if n_items == 0 or n_lines == 0 or n_pt == 0:
        return _zeros_out(n_lines, n_items, n_paints if paint_grad else None)

    tiles_x, tiles_y = -(-width // TILE), -(-height // TILE)
    item_start, tile_items, plan = layer_plan(items_a, bbox, tile_offset, n_pt, tiles_x, tiles_y)
    _check_plan(plan, grad_q)
    if plan is not None and not plan.shader_can_run(tile_start):
        return _twin(binned, lines_a, flags_a, items_a, color_a, width_a, paints_a.reshape(-1, PAINT_STRIDE),
                     width, height, grad_a, paint_grad)
    pool = _pool(rasterizer)
    put = pool.put
    bufs = {
        "lines": put("bw_lines", lines_a), "line_flags": put("bw_line_flags", flags_a),
        "items": put("bw_items", items_a), "item_color": put("bw_item_color", color_a),
        "item_width": put("bw_item_width", width_a),
        "paints": put("bw_paints", paints_a if paints_a.size else np.zeros(PAINT_STRIDE, np.float32)),
        "item_bbox": put("bw_item_bbox", bbox), "item_tile_offset": put("bw_item_tile_offset", tile_offset),
        "tile_item_start": put("bw_tile_item_start", item_start),
        "tile_items": put("bw_tile_items", tile_items),
        "tile_start": put("bw_tile_start", tile_start), "tile_refs": put("bw_tile_refs", tile_refs),
        "tile_backdrop": put("bw_tile_backdrop", backdrop),
    }
    strokes = bool((items_a[:, 0] == KIND_STROKE).any())
    use_paints = bool((items_a[:, 1] >= 0).any()) and paints_a.size >= PAINT_STRIDE
    pg = _paint_slots(items_a, bbox, tile_offset, n_pt, n_paints) if paint_grad else None
    return _run(pool, bufs, grad_a, n_lines, n_items, n_pt, n_refs, width, height, lambda: tile_refs,
                tile_start, strokes, use_paints, grad_q, paint_slots=pg, plan=plan)


def backward_frame(rasterizer: Any, frame: Any, grad_image: np.ndarray, paint_grad: bool = False
                   ) -> dict[str, np.ndarray]:
    """:func:`backward` on the buffers a fused forward left on the GPU (``GLRasterizer.forward``).

    ``frame`` is the :class:`svgshade.raster.gl.GLFrame` of that forward pass; only ``grad_image``
    and the per-tile item lists are uploaded (and, in the fallback, ``tile_refs`` read back to
    build the line-to-slot map).
    """
    width, height = int(frame.width), int(frame.height)
    grad_a, grad_q = _split_grad(grad_image, height, width)
    n_lines, n_items = int(frame.n_lines), int(frame.n_items)
    n_pt, n_refs = int(frame.n_path_tiles), int(frame.n_refs)
    if n_items == 0 or n_lines == 0 or n_pt == 0:
        return _zeros_out(n_lines, n_items, int(frame.n_paints) if paint_grad else None)
    items_h = frame.host.get("items")
    if items_h is None:
        items_h = gl.read(frame.buffers["items"], np.int32, (n_items, 4))
    # The tile item lists are rebuilt (cheap, numpy over PT): a recycled frame pool may hold stale
    # ones when this frame's chain did not run fine.
    start, pairs, plan = layer_plan(items_h, frame.host["item_bbox"], frame.host["item_tile_offset"], n_pt,
                                    frame.tx, frame.ty)
    _check_plan(plan, grad_q)
    if plan is not None and not plan.shader_can_run(frame.host["tile_start"]):
        return _twin_frame(frame, grad_a, paint_grad)
    frame.pool.put("tile_item_start", start)
    frame.pool.put("tile_items", pairs)
    bufs = dict(frame.buffers)
    strokes = bool((items_h[:, 0] == KIND_STROKE).any())
    use_paints = bool((items_h[:, 1] >= 0).any()) and int(frame.n_paints) > 0
    if not use_paints:
        bufs["paints"] = frame.pool.get("bw_paints_dummy", PAINT_STRIDE * 4)
    # the forward's fine pass left pass 1 in z_out (for these very items; with C's when mode 2)
    z_ok = bool(getattr(frame, "z_ready", False)) and (grad_q is None or frame.mode == 2)
    pg = (_paint_slots(items_h, frame.host["item_bbox"], frame.host["item_tile_offset"], n_pt,
                       int(frame.n_paints)) if paint_grad else None)
    return _run(frame.pool, bufs, grad_a, n_lines, n_items, n_pt, n_refs, width, height,
                lambda: gl.read(frame.buffers["tile_refs"], np.int32, n_refs), frame.host["tile_start"],
                strokes, use_paints, grad_q, frame.buffers["z_out"] if z_ok else None, paint_slots=pg,
                plan=plan)


def _check_plan(plan: LayerPlan | None, grad_q: np.ndarray | None) -> None:
    if plan is not None and grad_q is not None:
        raise ValueError("layer markers are drawn in mode 0 only")


def _twin(binned: dict[str, np.ndarray], lines: np.ndarray, line_flags: np.ndarray, items: np.ndarray,
          item_color: np.ndarray, item_width: np.ndarray, paints: np.ndarray, width: int, height: int,
          grad_image: np.ndarray, paint_grad: bool) -> dict[str, np.ndarray]:
    """The numpy twin's backward (float32 out): a layered frame whose scratch would not fit one
    storage buffer (``LayerPlan.fits``) is differentiated there, as it computes the same."""
    from svgshade.raster.backward import backward as twin_backward

    out = twin_backward(binned, lines, line_flags, items, item_color, item_width, paints, width, height,
                        grad_image, paint_grad=paint_grad)
    return {k: np.asarray(v, np.float32) for k, v in out.items()}


def _twin_frame(frame: Any, grad_image: np.ndarray, paint_grad: bool) -> dict[str, np.ndarray]:
    """:func:`_twin` on a fused forward's frame (its buffers read back)."""
    n_lines, n_items, n_pt = int(frame.n_lines), int(frame.n_items), int(frame.n_path_tiles)
    binned = {"item_bbox": frame.host["item_bbox"], "item_tile_offset": frame.host["item_tile_offset"],
              "tile_start": frame.host["tile_start"],
              "tile_refs": frame.read("tile_refs", np.int32, (int(frame.n_refs),)),
              "tile_backdrop": frame.read("tile_backdrop", np.float32, (n_pt, TILE))}
    paints = (frame.read("paints", np.float32, (int(frame.n_paints), PAINT_STRIDE)) if int(frame.n_paints)
              else np.zeros((0, PAINT_STRIDE), np.float32))
    return _twin(binned, frame.read("lines", np.float32, (n_lines, 4)),
                 frame.read("line_flags", np.int32, (n_lines,)), frame.host["items"],
                 frame.read("item_color", np.float32, (n_items, 4)),
                 frame.read("item_width", np.float32, (n_items,)), paints, int(frame.width),
                 int(frame.height), grad_image, paint_grad)


def _paint_slots(items: np.ndarray, bbox: np.ndarray, tile_offset: np.ndarray, n_pt: int,
                 n_paints: int) -> tuple[np.ndarray, np.ndarray, int]:
    """For PAINT_GRAD: the slot of each path-tile [PT] (-1 unless its item has a paint), the
    paint of each slot, and the paint count."""
    off = np.asarray(tile_offset, np.int64).reshape(-1)
    item = np.searchsorted(off, np.arange(n_pt), side="right") - 1 if n_pt else np.zeros(0, np.int64)
    paint = np.asarray(items, np.int64).reshape(-1, 4)[np.maximum(item, 0), 1] if n_pt else item
    has = (paint >= 0) & (paint < n_paints)
    slots = np.where(has, np.cumsum(has) - 1, -1).astype(np.int32)
    return slots, paint[has], n_paints


def _run(pool: gl.BufferPool, bufs: dict[str, Any], grad_a: np.ndarray, n_lines: int, n_items: int,
         n_pt: int, n_refs: int, width: int, height: int, host_refs: Callable[[], np.ndarray],
         tile_start_host: np.ndarray, strokes: bool, use_paints: bool,
         grad_q: np.ndarray | None = None, z_buf: Any = None,
         paint_slots: tuple[np.ndarray, np.ndarray, int] | None = None,
         plan: LayerPlan | None = None) -> dict[str, np.ndarray]:
    """Dispatch backward_prep.comp, backward.comp and reduce.comp over the named input buffers
    (``bufs``, keyed by the stage table's names); read the gradients. ``grad_q``: dL/d(coverage)
    [H, W] of fine's mode 2, or None. ``z_buf``: fine's z_out of this frame, or None.
    ``plan``: the layered backward's (frames with markers), or None."""
    tiles_x, tiles_y = -(-width // TILE), -(-height // TILE)
    ext = _float_atomic_extension()
    fast = ext is not None
    bufs = dict(bufs)
    bufs["grad_image"] = pool.put("bw_grad_image", grad_a)
    bufs["grad_cov"] = pool.put("bw_grad_cov", grad_q) if grad_q is not None else pool.get("bw_dummy15", 16)
    # out_items: colour and width gradients (fast) or slots (fallback), then G from row_base
    if fast:
        bufs["out_lines"] = pool.zeros("bw_out_lines", n_lines * 16)
        width_base, row_base = n_items * 4, n_items * 5
    else:
        bufs["out_lines"] = pool.zeros("bw_out_lines", n_refs * 16)
        width_base, row_base = n_pt * TILE * 4, n_pt * TILE * 5
    # PAINT_GRAD: after G, the slot table [PT] and a record per (slot, row) (backward.comp)
    pg_base = row_base + n_pt * TILE
    paint_grad = paint_slots is not None and use_paints
    n_pg = int(paint_slots[1].shape[0]) if paint_grad else 0
    pg_floats = n_pt + n_pg * TILE * PAINT_STRIDE if paint_grad else 0
    bufs["out_items"] = pool.zeros("bw_out_items", (pg_base + pg_floats) * 4)
    if paint_grad:
        bufs["out_items"].write(paint_slots[0].tobytes(), offset=pg_base * 4)
    # coverage cache: a slot per path-tile with references (the others are backdrop only)
    has_refs = np.diff(np.asarray(tile_start_host, np.int64)) > 0
    n_slots = int(has_refs.sum())
    # layout: slot table [PT], snap backdrop counts [PT*16], then the cached coverage
    fix_base, cache_base = n_pt, n_pt * (1 + TILE)
    cache_floats = cache_base + n_slots * 256 * (2 if strokes else 1)
    cov_cache = cache_floats * 4 <= COV_CACHE_BYTES
    cache_buf = pool.get("bw_cov_cache", (cache_floats if cov_cache else cache_base) * 4)
    slots = np.where(has_refs, np.cumsum(has_refs) - 1, -1).astype(np.int32)
    cache_buf.write(slots.tobytes())
    cache_buf.clear(size=n_pt * TILE * 4, offset=fix_base * 4)
    bufs["cov_cache"] = bufs["fix"] = cache_buf
    # backward_prep.comp takes one invocation per path-tile of tile_items: with markers that list
    # is not one entry per path-tile (markers, mask content outside its layer left out)
    prep_bufs = bufs if plan is None else {**bufs, "tile_items": pool.put("bw_prep_items", plan.prep_pairs)}
    snap = _prep(pool, prep_bufs, n_lines, n_pt, fix_base, tiles_y)
    bufs["line_info"] = prep_bufs["line_info"]
    # pass 1 from the forward: only where the backward evaluates exactly the forward's coverage
    # and alphas (no snap shift, no paints) and the cache does not need pass 1's stores
    z_in = z_buf is not None and not snap and not use_paints and not cov_cache and plan is None
    if plan is not None:  # binding 15 (grad_cov of mode 2) holds the layered backward's scratch
        del bufs["grad_cov"]
        # the units are written before they are read: only the header and the opacity sums are set
        bufs["layer_buf"] = lb = pool.get("bw_layer_buf", plan.floats * 4)
        lb.write(plan.header.tobytes())
        lb.clear(size=(plan.unit_base - plan.opg_base) * 4, offset=plan.opg_base * 4)

    gl.bind(stage("backward").bindings, {**bufs, "cov_cache": z_buf} if z_in else bufs)
    prog = _backward_program(ext, strokes, use_paints, cov_cache, bool(snap), grad_q is not None, z_in,
                             paint_grad, plan.depth if plan is not None else 0,
                             plan is not None and plan.modes)
    uni = {"u_width": width, "u_height": height, "u_width_base": width_base, "u_row_base": row_base,
           "u_fix_base": fix_base, "u_cache_base": cache_base, "u_arg_base": n_slots * 256}
    if paint_grad:
        uni.update(u_pg_base=pg_base, u_pg_slots=n_pt)
    if plan is not None:
        uni.update(u_opg_base=plan.opg_base, u_unit_base=plan.unit_base)
    gl.dispatch(prog, (tiles_x, tiles_y, 1), uni)
    grad_paints = None
    if paint_slots is not None:
        grad_paints = np.zeros((paint_slots[2], PAINT_STRIDE), np.float64)
        if n_pg:  # the per-(slot, row) records summed per paint (float64, in slot order: reproducible)
            rows = gl.read(bufs["out_items"], np.float32, (n_pg, TILE, PAINT_STRIDE),
                           offset=(pg_base + n_pt) * 4)
            np.add.at(grad_paints, paint_slots[1], rows.astype(np.float64).sum(axis=1))
    grad_lines, grad_items = _reduce(pool, bufs, fast, snap, host_refs, n_lines, n_items)
    gl.dispatch(gl.program("reduce", snap), gl.groups_1d(n_lines if fast else n_lines + n_items, LOCAL_1D), {
        "u_lines": n_lines, "u_items": n_items, "u_fallback": 0 if fast else 1,
        "u_width": width, "u_height": height, "u_tiles_x": tiles_x, "u_tiles_y": tiles_y,
        "u_width_base": n_items * 4, "u_slot_width_base": n_pt * TILE * 4, "u_row_base": row_base,
    })
    out = {
        "grad_lines": gl.read(grad_lines, np.float32, (n_lines, 4)),
        "grad_color": gl.read(grad_items, np.float32, (n_items, 4)),
        "grad_width": gl.read(grad_items, np.float32, n_items, offset=n_items * 16),
    }
    if grad_paints is not None:
        out["grad_paints"] = grad_paints.astype(np.float32)
    n_marks = plan.marker_items.shape[0] if plan is not None else 0
    if n_marks:  # the opacities' row sums per (marker, tile), summed per END_LAYER in float64
        rows = gl.read(bufs["layer_buf"], np.float32, (n_marks, TILE), offset=plan.opg_base * 4)
        g0 = out["grad_color"][:, 0].astype(np.float64)
        np.add.at(g0, plan.marker_items, rows.astype(np.float64).sum(axis=1))
        out["grad_color"] = out["grad_color"].copy()
        out["grad_color"][:, 0] = g0
    return out


def _prep(pool: gl.BufferPool, bufs: dict[str, Any], n_lines: int, n_pt: int, fix_base: int,
          tiles_y: int) -> dict[str, Any]:
    """backward_prep.comp: per line its item and last reference column (mode 0), and with the
    snap shift the backdrop counts of the moved lines (mode 1). Returns the snap defines the
    later stages compile with (none when no referenced line moves)."""
    snap = _snap_defines()
    info = np.full(2 * n_lines + 1, -1, np.int32)
    info[-1] = 0  # the "some line moves" flag of mode 0
    bufs["line_info"] = line_info = pool.put("bw_line_info", info)
    gl.bind(stage("backward_prep").bindings, bufs)
    prep = gl.program("backward_prep", snap)
    prep_uni = {"u_path_tiles": n_pt, "u_fix_base": fix_base, "u_tiles_y": tiles_y, "u_mode": 0,
                "u_flag_index": 2 * n_lines}
    gl.dispatch(prep, gl.groups_1d(n_pt, LOCAL_1D), prep_uni)
    if snap and SKIP_UNMOVED_SNAP and not int(gl.read(line_info, np.int32, 1, offset=8 * n_lines)[0]):
        # No referenced line sits on a multiple of 1/2 px: the snap is the identity, so the
        # backward runs without it (same results; saves mode 1 and the per-line snap tests).
        snap = {}
    if snap:
        gl.dispatch(prep, gl.groups_1d(n_pt, LOCAL_1D), {**prep_uni, "u_mode": 1})
    return snap


def _reduce(pool: gl.BufferPool, bufs: dict[str, Any], fast: bool, snap: dict[str, Any],
            host_refs: Callable[[], np.ndarray], n_lines: int, n_items: int) -> tuple[Any, Any]:
    """Bind reduce.comp's buffers: the backdrop gradients per line, plus in the fallback the
    slot sums (the line-to-slot map built here from ``tile_refs``). Returns the output buffers
    (grad_lines, grad_items)."""
    bufs["row_grad"] = bufs["out_items"]
    if fast:
        bufs["grad_lines"], bufs["grad_items"] = bufs["out_lines"], bufs["out_items"]
        for b, name in zip((7, 8, 9, 10), ("ref_slots", "ref_order", "line_ref_start", "item_slots"),
                           strict=True):
            bufs[name] = pool.get(f"bw_dummy{b}", 16)
    else:
        tile_refs = np.asarray(host_refs(), np.int32)
        bufs["grad_lines"] = pool.get("bw_grad_lines", n_lines * 16)
        bufs["ref_slots"] = bufs["out_lines"]
        order = np.argsort(tile_refs, kind="stable").astype(np.int32)
        start = np.zeros(n_lines + 1, np.int32)
        np.cumsum(np.bincount(tile_refs, minlength=n_lines), out=start[1:])
        bufs["ref_order"] = pool.put("bw_ref_order", order)
        bufs["line_ref_start"] = pool.put("bw_line_ref_start", start)
        bufs["item_slots"] = bufs["out_items"]
        bufs["grad_items"] = pool.get("bw_grad_items", n_items * 20)
    gl.bind(stage("reduce").bindings, bufs)
    return bufs["grad_lines"], bufs["grad_items"]
