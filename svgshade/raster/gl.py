"""The rasterizer host: :class:`GLRasterizer`, the GLSL twin of the numpy stages.

It sits above ``gl_core`` (context, loader, buffers, dispatch) and beside ``gl_backward`` (the
backward stage), which it calls; ``gl_backward`` does not import this module. The helper API of
``gl_core`` is re-exported here, so ``gl.context()``, ``gl.program(...)``, ``gl.reproducible()``
keep working for callers.

The rasterizer (:class:`GLRasterizer`):

* ``tessellate / binning / fine / backward``: the stage interface of ``docs/architecture.md``,
  numpy in and out. They chain: a stage fed the very arrays the previous stage method returned
  reuses the buffers still on the GPU (no re-upload); anything else is uploaded.
* ``forward(cubics, seg_flags, seg_item, items, item_color, item_width, paints, W, H, mode=0)
  -> (image or ids, GLFrame)``: the fused fast path. Every stage runs on the GPU; the only
  readbacks are seg_count [S], item_bbox [I, 4] and tile counts [PT] (to size the next
  dispatch) and the output. ``backward_frame(frame, grad_image)`` then runs the backward on the
  frame's buffers, and ``frame.line_params()`` gives (line_t, line_seg) for the reduction to
  control points. A :class:`GLFrame` owns its buffers until it is garbage collected; then they
  are recycled for a later frame, so an optimization loop allocates nothing after warm-up.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from svgshade.errors import LoopBudgetError, RenderError
from svgshade.raster.contract import (
    KIND_STROKE,
    LLVMPIPE_LOOP_LIMIT,
    LOCAL_1D,
    PAINT_STRIDE,
    TILE,
)
from svgshade.raster.gl_core import (
    MAX_GROUPS,
    BufferPool,
    bind,
    compile_source,
    context,
    dispatch,
    groups_1d,
    has_float_atomics,
    is_llvmpipe,
    max_ssbo_bytes,
    program,
    read,
    reproducible,
    set_uniforms,
    shader_dir,
    upload,
)
from svgshade.raster.gl_frame import GLFrame, tile_item_lists, tile_loop_cost
from svgshade.raster.layer_items import is_marker, layer_tile_lists, stack_slots
from svgshade.raster.stages import stage
from svgshade.raster.stroke_expand import STROKE_BUFFERS, shader_defines, stroke_offsets

__all__ = [
    "MAX_GROUPS", "BufferPool", "GLFrame", "GLRasterizer", "compile_source", "context", "dispatch",
    "groups_1d", "has_float_atomics", "is_llvmpipe", "max_ssbo_bytes", "program", "read", "reproducible",
    "set_uniforms", "shader_dir", "tile_item_lists", "upload",
]


def _i32(a: Any) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int32)


def _f32(a: Any) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


def _exclusive_sum(counts: np.ndarray) -> tuple[np.ndarray, int]:
    """Exclusive prefix sum (int32) and the total; the CPU step between two dispatches."""
    c = np.cumsum(counts, dtype=np.int64)
    total = int(c[-1]) if c.size else 0
    if total >= 2**31 - 1:
        raise RenderError(f"scene too large for the shader backend ({total} elements in one buffer)")
    out = np.zeros(counts.shape[0], dtype=np.int32)
    if counts.shape[0] > 1:
        out[1:] = c[:-1]
    return out, total


def _check_size(width: int, height: int) -> tuple[int, int]:
    w, h = int(width), int(height)
    if w <= 0 or h <= 0 or w > 16384 or h > 16384:
        raise RenderError(f"canvas size must be between 1 and 16384 pixels, got {width} x {height}")
    return w, h


def _check_mode(mode: int) -> None:
    if mode not in (0, 1, 2):
        raise RenderError(f"fine mode must be 0 (image), 1 (ids) or 2 (image and coverage), got {mode!r}")


# The fused forward's fine pass also writes the backward's pass 1 (fine.comp Z_OUT, backward.comp
# BW_Z_IN). Module level so that a test can compare both paths.
Z_FROM_FINE = True

_INT_MAX = np.iinfo(np.int32).max
_INT_MIN = np.iinfo(np.int32).min


def check_loop_budget(tile_item_start: np.ndarray, tile_items: np.ndarray, tile_start: np.ndarray) -> None:
    """RenderError where a canvas tile is too dense for llvmpipe's loop cap.

    Why: llvmpipe leaves a loop nest after LLVMPIPE_LOOP_LIMIT back-edges without a word, so a
    tile whose fine / backward loop (items, their references, each reference's pixels) could
    pass it would be drawn wrong. The bound counts TILE_LOOP_FACTOR back-edges per reference and
    per item; real GPUs have no such cap and are never refused.
    """
    if tile_items.shape[0] == 0:
        return
    per_tile, refs = tile_loop_cost(tile_item_start, tile_items, tile_start)
    if int(per_tile.max()) > LLVMPIPE_LOOP_LIMIT and is_llvmpipe():
        tile = int(per_tile.argmax())
        n_refs = int(refs[tile_item_start[tile]:tile_item_start[tile + 1]].sum())
        raise LoopBudgetError(
            f"canvas tile {tile} holds {n_refs} line references: too dense for llvmpipe's loop limit "
            f"({LLVMPIPE_LOOP_LIMIT} iterations per "
            "invocation), which would draw it wrong; render larger, simplify the scene, use a GPU, or "
            "backend='reference'")


class GLRasterizer:
    """The shader backend: the numpy stage functions of ``svgshade.raster``, run as GLSL.

    The stage methods (numpy in, numpy out, same signatures as the twin) upload their inputs and
    read everything back, for tests; :meth:`forward` runs all stages keeping the buffers on the
    GPU and reads back only the small arrays needed to size the next dispatch and the image.
    """

    LOCAL = LOCAL_1D  # workgroup size of the per-cubic / per-line passes (the contract's)

    def __init__(self) -> None:
        self.pool = BufferPool()  # scratch for gl_backward.backward on uploaded inputs
        self._free: list[BufferPool] = []
        self._chain: GLFrame | None = None  # the stage methods' current frame
        self._to_release: list[BufferPool] = []

    # ------------------------------------------------------------------ frames and pools
    def new_frame(self, width: int, height: int) -> GLFrame:
        """A frame with its own buffer pool (recycled from a dropped frame when possible)."""
        import weakref

        while self._to_release:  # pools handed back by finalizers; released here, on the GL thread
            self._to_release.pop().release()
        pool = self._free.pop() if self._free else BufferPool()
        frame = GLFrame(pool, width, height)
        frame.want_z = False  # fine writes z_out (set by the fused forward)
        frame.z_ready = False  # z_out holds the backward's pass 1 for the current items
        frame._recycle_fn = self._recycle  # type: ignore[method-assign]
        frame._recycle = weakref.finalize(frame, self._recycle, pool)
        frame._recycle.atexit = False
        return frame

    def _recycle(self, pool: BufferPool) -> None:
        """Keep a few pools of dropped frames for reuse; queue the rest for release.

        No GL call here: a finalizer may run on any thread (wherever the garbage collector does).
        """
        if len(self._free) < 3:
            self._free.append(pool)
        else:
            self._to_release.append(pool)

    # ------------------------------------------------------------------ GPU passes
    def _tessellate_gpu(self, fr: GLFrame, extra: int = 0) -> None:
        """Stage 1 into fr's line buffers, sized for ``extra`` more lines (stroke outlines) after."""
        b = fr.buffers
        S = fr.n_segs
        fr.pool.get("seg_count", 4 * S)
        if S:
            bind(stage("tessellate_count").bindings, b)
            dispatch(program("tessellate_count"), groups_1d(S, self.LOCAL), {"n_segs": S})
            seg_count = read(b["seg_count"], np.int32, S)
        else:
            seg_count = np.zeros(0, np.int32)
        line_offset, L = _exclusive_sum(seg_count)
        fr.n_lines = L
        fr.host["seg_count"], fr.host["line_offset"] = seg_count, line_offset
        fr.pool.put("line_offset", line_offset)
        for name, nb in (("lines", 16), ("line_seg", 4), ("line_t", 8), ("line_flags", 4)):
            fr.pool.get(name, nb * (L + extra))
        if S:
            bind(stage("tessellate_emit").bindings, b)
            dispatch(program("tessellate_emit"), groups_1d(S, self.LOCAL), {"n_segs": S})

    def _stroke_points_gpu(self, fr: GLFrame, sx: Mapping[str, np.ndarray]) -> int:
        """stroke_expand.comp's count and emit passes on polylines ``sx`` (``stroke_expand.
        stage_inputs``): the outline points and their links in fr's pool; returns their number."""
        b, pool = fr.buffers, fr.pool
        V, N = sx["vtx"].shape[0], sx["poly_info"].shape[0]
        for name in STROKE_BUFFERS:
            pool.put(name, sx[name])
        pool.get("vtx_count", 16 * V)
        for name, nb in (("vtx_offset", 16), ("pts", 8), ("pt_link", 8), ("lines", 16), ("line_seg", 4),
                         ("line_flags", 4)):
            pool.get(name, nb)
        if not V or not N:
            return 0
        uni = {"n_vtx": V}
        bind(stage("stroke_expand").bindings, b)
        dispatch(program("stroke_expand", shader_defines(0)), groups_1d(V, self.LOCAL), uni)
        off, T = stroke_offsets(read(b["vtx_count"], np.int32, (V, 4)), sx["poly_info"])
        pool.put("vtx_offset", off)
        pool.get("pts", 8 * T)
        pool.get("pt_link", 8 * T)
        bind(stage("stroke_expand").bindings, b)
        dispatch(program("stroke_expand", shader_defines(1)), groups_1d(V, self.LOCAL), uni)
        return T

    def _stroke_lines_gpu(self, fr: GLFrame, T: int, line_base: int, seg_base: int) -> None:
        """stroke_expand.comp's line pass: T outline lines into fr's line buffers from line_base."""
        if T:
            bind(stage("stroke_expand").bindings, fr.buffers)
            dispatch(program("stroke_expand", shader_defines(2)), groups_1d(T, self.LOCAL),
                     {"n_pts": T, "line_base": line_base, "seg_base": seg_base})

    def stroke_expand(self, **sx: np.ndarray) -> dict[str, np.ndarray]:
        """The stroke stage alone; same outputs as ``stroke_expand.stroke_expand`` (its twin)."""
        fr = self.new_frame(1, 1)
        T = self._stroke_points_gpu(fr, sx)
        fr.pool.get("lines", 16 * T)
        fr.pool.get("line_seg", 4 * T)
        fr.pool.get("line_flags", 4 * T)
        self._stroke_lines_gpu(fr, T, 0, 0)
        return {"lines": fr.read("lines", np.float32, (T, 4)),
                "line_poly": fr.read("line_seg", np.int32, (T,))}

    def _binning_gpu(self, fr: GLFrame) -> None:
        b, pool = fr.buffers, fr.pool
        L, I, W, H = fr.n_lines, fr.n_items, fr.width, fr.height
        uni = {"n_lines": L, "W": W, "H": H, "n_items": I}
        init = np.tile(np.array([_INT_MAX, _INT_MAX, _INT_MIN, _INT_MIN], np.int32), I)
        pool.put("item_bbox", init)
        count = stage("binning_count").bindings
        if L:
            bind(count[:6], b)  # PASS 0 reads the first six
            dispatch(program("binning_count", {"PASS": 0}), groups_1d(L, self.LOCAL), uni)
            bbox = read(b["item_bbox"], np.int32, (I, 4))
        else:
            bbox = init.reshape(I, 4)
        bbox = bbox.copy()
        empty = (bbox[:, 2] <= bbox[:, 0]) | (bbox[:, 3] <= bbox[:, 1])
        bbox[empty] = 0
        tiles = (bbox[:, 2] - bbox[:, 0]).astype(np.int64) * (bbox[:, 3] - bbox[:, 1])
        item_tile_offset, PT = _exclusive_sum(tiles)
        fr.n_path_tiles = PT
        fr.host["item_bbox"], fr.host["item_tile_offset"] = bbox, item_tile_offset
        pool.put("item_bbox", bbox)
        pool.put("item_tile_offset", item_tile_offset)
        pool.zeros("tile_count", 4 * PT)
        if L and PT:
            bind(count, b)
            dispatch(program("binning_count", {"PASS": 1}), groups_1d(L, self.LOCAL), uni)
            counts = read(b["tile_count"], np.int32, PT)
        else:
            counts = np.zeros(PT, np.int32)
        tile_start = np.zeros(PT + 1, np.int32)
        tile_start[:PT], R = _exclusive_sum(counts)
        tile_start[PT] = R
        fr.n_refs = R
        fr.host["tile_start"] = tile_start
        pool.put("tile_start", tile_start)
        pool.get("tile_refs", 4 * R)
        pool.get("tile_backdrop", 4 * TILE * PT)
        pool.get("tile_own", 8 * TILE * PT)
        if L and PT and R:
            pool.zeros("tile_count", 4 * PT)  # reused as the fill cursor
            bind(stage("binning_fill").bindings, {**b, "tile_cursor": b["tile_count"]})
            dispatch(program("binning_fill"), groups_1d(L, self.LOCAL), uni)
        if PT:
            bind(stage("backdrop").bindings, b)
            dispatch(program("backdrop", {"PASS": 0}), groups_1d(PT, self.LOCAL),
                     {**uni, "n_path_tiles": PT})
            dispatch(program("backdrop", {"PASS": 1}), groups_1d(I * fr.ty, self.LOCAL), uni)

    def _fine_gpu(self, fr: GLFrame, mode: int) -> np.ndarray:
        b, pool = fr.buffers, fr.pool
        W, H = fr.width, fr.height
        kinds = fr.host["items"][:, 0] if fr.n_items else np.zeros(0, np.int32)
        layered = bool(is_marker(kinds).any())
        if layered and mode != 0:
            raise ValueError("layer markers are drawn in mode 0 only")
        lists = layer_tile_lists if layered else tile_item_lists
        args = (fr.host["item_bbox"], fr.host["item_tile_offset"], fr.n_path_tiles, fr.tx, fr.ty)
        start, pairs = lists(fr.host["items"], *args) if layered else lists(*args)
        check_loop_budget(start, pairs, fr.host["tile_start"])
        pool.put("tile_item_start", start)
        pool.put("tile_items", pairs)
        out = "ids" if mode == 1 else "image"
        px_bytes = 4 if mode == 1 else (20 if mode == 2 else 16)
        # Bands of tile rows so that one output buffer stays under the SSBO size limit.
        band = max(1, min(fr.ty, max_ssbo_bytes() // (px_bytes * W * TILE)))
        pool.get(out, (4 if mode == 1 else 16) * W * min(H, band * TILE))
        fine_st = stage("fine")
        other = "image" if mode == 1 else "ids"  # a recycled pool may hold both
        bind(fine_st.bindings[:fine_st.binding("cov_image")], {k: v for k, v in b.items() if k != other})
        fr.mode = mode
        paint = fr.host["items"][:, 1] if fr.n_items else np.zeros(0, np.int32)
        defines = {"MODE": 1 if mode == 1 else 0, "HAS_STROKES": int(bool((kinds == KIND_STROKE).any())),
                   "HAS_PAINTS": int(bool((paint >= 0).any()) and fr.n_paints > 0)}
        if mode == 2:  # mode 2: the image plus cov_image, the opaque-white coverage alpha
            defines["COV_OUT"] = 1
            pool.get("cov_image", 4 * W * min(H, band * TILE), fine_st.binding("cov_image"))
        # The backward's pass 1 from this pass (fused forward only: its backward reuses exactly
        # these items and colours), when one band holds the canvas and there are no paints.
        fr.z_ready = bool(fr.want_z and mode != 1 and band >= fr.ty and not defines["HAS_PAINTS"]
                          and not layered)
        if layered:  # the blend stack's slots in shared memory
            defines["LAYER_DEPTH"] = stack_slots(fr.host["items"])
        if fr.z_ready:
            defines["Z_OUT"] = 1
            pool.get("z_out", 16 * W * H, fine_st.binding("z_out"))
        prog = program("fine", defines)
        shape_px = {0: (4,), 1: (), 2: (5,)}[mode]
        result = np.empty((H, W, *shape_px), np.int32 if mode == 1 else np.float32)
        for ty0 in range(0, fr.ty, band):
            nty = min(band, fr.ty - ty0)
            dispatch(prog, (fr.tx, nty, 1), {"W": W, "H": H, "ty_base": ty0})
            y0, y1 = ty0 * TILE, min(H, (ty0 + nty) * TILE)
            if mode == 1:
                result[y0:y1] = read(b[out], result.dtype, (y1 - y0, W))
            else:
                result[y0:y1, :, :4] = read(b[out], result.dtype, (y1 - y0, W, 4))
                if mode == 2:
                    result[y0:y1, :, 4] = read(b["cov_image"], result.dtype, (y1 - y0, W))
        return result

    # ------------------------------------------------------------------ uploads
    @staticmethod
    def _put_items(fr: GLFrame, items: Any, item_color: Any, item_width: Any, paints: Any) -> None:
        fr.z_ready = False  # new colours: a z_out of an earlier fine no longer holds
        items = _i32(items).reshape(-1, 4)
        fr.n_items = items.shape[0]
        fr.host["items"] = items
        fr.pool.put("items", items)
        fr.pool.put("item_color", _f32(item_color).reshape(-1, 4))
        fr.pool.put("item_width", _f32(item_width).reshape(-1))
        paints = _f32(paints if paints is not None else np.zeros((0, PAINT_STRIDE))).reshape(-1, PAINT_STRIDE)
        fr.n_paints = paints.shape[0]
        fr.pool.put("paints", paints)

    # ------------------------------------------------------------------ stage interface
    # The stage methods chain: each keeps its frame (``self._chain``) and the dicts it returned, so
    # when the next stage is called with those very arrays (``is``, as render.py does) it reuses
    # the buffers already on the GPU instead of uploading them again. Stage outputs are therefore
    # treated as immutable. Anything else (arrays from the twin, modified copies) is uploaded.

    def _chained(self, W: int, H: int, **same: Any) -> GLFrame | None:
        fr = self._chain
        if fr is None or fr._released or (fr.width, fr.height) != (W, H):
            return None
        for key, obj in same.items():
            if fr.refs.get(key) is not obj:
                return None
        return fr

    def _start_chain(self, fr: GLFrame) -> None:
        old, self._chain = self._chain, fr
        if old is not None and old is not fr:
            old.release()

    def tessellate(self, cubics: np.ndarray, seg_flags: np.ndarray, width: int, height: int
                   ) -> dict[str, np.ndarray]:
        """Stage 1 on the GPU; same outputs as ``svgshade.raster.tessellate.tessellate``."""
        W, H = _check_size(width, height)
        fr = self.new_frame(W, H)
        cubics = _f32(cubics).reshape(-1, 8)
        fr.n_segs = cubics.shape[0]
        fr.pool.put("cubics", cubics)
        fr.pool.put("seg_flags", _i32(seg_flags).reshape(-1))
        self._tessellate_gpu(fr)
        L = fr.n_lines
        out = {
            "seg_count": fr.host["seg_count"], "line_offset": fr.host["line_offset"],
            "lines": fr.read("lines", np.float32, (L, 4)),
            "line_seg": fr.read("line_seg", np.int32, (L,)),
            "line_t": fr.read("line_t", np.float32, (L, 2)),
            "line_flags": fr.read("line_flags", np.int32, (L,)),
        }
        fr.refs = {"lines": out["lines"], "line_seg": out["line_seg"], "line_flags": out["line_flags"]}
        self._start_chain(fr)
        return out

    def _put_binned(self, fr: GLFrame, binned: Mapping[str, np.ndarray]) -> None:
        bbox = _i32(binned["item_bbox"]).reshape(-1, 4)
        tile_start = _i32(binned["tile_start"]).reshape(-1)
        fr.n_path_tiles = tile_start.shape[0] - 1
        fr.n_refs = int(tile_start[-1])
        fr.host.update(item_bbox=bbox, tile_start=tile_start,
                       item_tile_offset=_i32(binned["item_tile_offset"]).reshape(-1))
        fr.pool.put("item_bbox", bbox)
        fr.pool.put("item_tile_offset", fr.host["item_tile_offset"])
        fr.pool.put("tile_start", tile_start)
        fr.pool.put("tile_refs", _i32(binned["tile_refs"]).reshape(-1))
        fr.pool.put("tile_backdrop", _f32(binned["tile_backdrop"]).reshape(-1))
        fr.refs["binned"] = binned

    def _put_lines(self, fr: GLFrame, lines: Any, line_flags: Any, line_seg: Any = None) -> None:
        la = _f32(lines).reshape(-1, 4)
        fr.n_lines = la.shape[0]
        fr.pool.put("lines", la)
        fr.pool.put("line_flags", _i32(line_flags).reshape(-1))
        fr.refs = {"lines": lines, "line_flags": line_flags}
        if line_seg is not None:
            fr.pool.put("line_seg", _i32(line_seg).reshape(-1))
            fr.refs["line_seg"] = line_seg

    def binning(self, lines: np.ndarray, line_seg: np.ndarray, line_flags: np.ndarray,
                seg_item: np.ndarray, items: np.ndarray, item_width: np.ndarray, width: int,
                height: int) -> dict[str, np.ndarray]:
        """Stage 2 on the GPU; same outputs as ``svgshade.raster.binning.binning``."""
        W, H = _check_size(width, height)
        fr = self._chained(W, H, lines=lines, line_seg=line_seg, line_flags=line_flags)
        if fr is None:
            fr = self.new_frame(W, H)
            self._put_lines(fr, lines, line_flags, line_seg)
            self._start_chain(fr)
        fr.refs.pop("binned", None)
        fr.pool.put("seg_item", _i32(seg_item).reshape(-1))
        items = _i32(items).reshape(-1, 4)
        self._put_items(fr, items, np.zeros((items.shape[0], 4)), item_width, None)
        self._binning_gpu(fr)
        out = {
            "item_bbox": fr.host["item_bbox"], "item_tile_offset": fr.host["item_tile_offset"],
            "tile_start": fr.host["tile_start"],
            "tile_refs": fr.read("tile_refs", np.int32, (fr.n_refs,)),
            "tile_backdrop": fr.read("tile_backdrop", np.float32, (fr.n_path_tiles, TILE)),
        }
        fr.refs["binned"] = out
        return out

    def _frame_for(self, binned: Mapping[str, np.ndarray], lines: Any, line_flags: Any, W: int,
                   H: int) -> GLFrame:
        """The chained frame if it holds exactly these stage outputs, else a new uploaded one."""
        fr = self._chained(W, H, binned=binned, lines=lines, line_flags=line_flags)
        if fr is None:
            fr = self.new_frame(W, H)
            self._put_lines(fr, lines, line_flags)
            self._put_binned(fr, binned)
            self._start_chain(fr)
        return fr

    def fine(self, binned: Mapping[str, np.ndarray], lines: np.ndarray, line_flags: np.ndarray,
             items: np.ndarray, item_color: np.ndarray, item_width: np.ndarray, paints: np.ndarray,
             width: int, height: int, mode: int = 0) -> np.ndarray:
        """Stage 3 on the GPU: premultiplied image [H, W, 4] (mode 0), ids [H, W] (mode 1), or the
        image with the opaque-white coverage alpha as a fifth channel [H, W, 5] (mode 2)."""
        W, H = _check_size(width, height)
        _check_mode(mode)
        fr = self._frame_for(binned, lines, line_flags, W, H)
        self._put_items(fr, items, item_color, item_width, paints)
        return self._fine_gpu(fr, mode)

    def backward(self, binned: Mapping[str, np.ndarray], lines: np.ndarray, line_flags: np.ndarray,
                 items: np.ndarray, item_color: np.ndarray, item_width: np.ndarray,
                 paints: np.ndarray, width: int, height: int, grad_image: np.ndarray,
                 paint_grad: bool = False) -> dict[str, np.ndarray]:
        """Stage 4 on the GPU (``svgshade.raster.gl_backward``), on the chained frame if possible;
        ``paint_grad`` adds ``grad_paints``, dL/d(paint records)."""
        from svgshade.raster import gl_backward  # here, so that a forward-only render never loads it

        W, H = _check_size(width, height)
        fr = self._chained(W, H, binned=binned, lines=lines, line_flags=line_flags)
        if fr is None:
            return gl_backward.backward(self, binned, lines, line_flags, items, item_color, item_width,
                                        paints, width, height, grad_image, paint_grad=paint_grad)
        self._put_items(fr, items, item_color, item_width, paints)
        return gl_backward.backward_frame(self, fr, grad_image, paint_grad=paint_grad)

    # ------------------------------------------------------------------ fused path
    def backward_frame(self, frame: GLFrame, grad_image: np.ndarray, paint_grad: bool = False
                       ) -> dict[str, np.ndarray]:
        """The backward stage on a fused forward's frame (``gl_backward.backward_frame``): the
        public entry point of the backward for benchmarks and the render glue."""
        from svgshade.raster import gl_backward

        return gl_backward.backward_frame(self, frame, grad_image, paint_grad=paint_grad)

    def forward(self, cubics: np.ndarray, seg_flags: np.ndarray, seg_item: np.ndarray,
                items: np.ndarray, item_color: np.ndarray, item_width: np.ndarray,
                paints: np.ndarray | None, width: int, height: int, mode: int = 0,
                strokes: Mapping[str, np.ndarray] | None = None, stroke_item: np.ndarray | None = None,
                for_backward: bool = True) -> tuple[np.ndarray, GLFrame]:
        """All forward stages with the buffers kept on the GPU.

        Returns the premultiplied image [H, W, 4] (mode 0), ids [H, W] (mode 1) or the image
        and the opaque-white coverage alpha [H, W, 5] (mode 2), and the
        :class:`GLFrame`, whose buffers the backward reads (``gl_backward.backward_frame``).
        Reads back only seg_count [S], item_bbox [I, 4], tile counts [PT] and the output.
        ``strokes`` (``expand_packed(..., defer=True)``): polylines whose outlines the stroke
        stage writes after the fills' lines, each as a segment of item ``stroke_item``
        (forward only: their line_t is not written). ``for_backward=False``: no backward will
        run on the frame, so fine does not also write the backward's pass 1 (``Z_FROM_FINE``).
        """
        W, H = _check_size(width, height)
        _check_mode(mode)
        fr = self.new_frame(W, H)
        cubics = _f32(cubics).reshape(-1, 8)
        fr.n_segs = cubics.shape[0]
        fr.pool.put("cubics", cubics)
        fr.pool.put("seg_flags", _i32(seg_flags).reshape(-1))
        T = 0
        if strokes is not None and stroke_item is not None and len(stroke_item):
            T = self._stroke_points_gpu(fr, strokes)
            seg_item = np.r_[_i32(seg_item).reshape(-1), _i32(stroke_item)]
        fr.pool.put("seg_item", _i32(seg_item).reshape(-1))
        self._put_items(fr, items, item_color, item_width, paints)
        self._tessellate_gpu(fr, extra=T)
        self._stroke_lines_gpu(fr, T, fr.n_lines, fr.n_segs)
        fr.n_lines += T
        self._binning_gpu(fr)
        fr.want_z = Z_FROM_FINE and for_backward
        return self._fine_gpu(fr, mode), fr
