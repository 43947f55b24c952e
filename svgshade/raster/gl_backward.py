"""The backward stage of the shader backend: ``shaders/backward.comp`` plus ``shaders/reduce.comp``.

Why two reduction paths: float ``atomicAdd`` (``GL_NV_shader_atomic_float`` /
``GL_EXT_shader_atomic_float``) is the cheapest way to sum per-pixel gradients into lines, but it is
a vendor extension. Without it (or with ``SVGSHADE_NO_FLOAT_ATOMICS=1``) every workgroup writes one
slot per (path-tile, reference) and per path-tile, and ``reduce.comp`` sums the slots per line and
per item, so every output element has one writer and no extension is needed. Both paths share
the per-pixel math and the backdrop reduction (docs/architecture.md, "Stage 4: backward").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svgshade.errors import RenderError
from svgshade.raster import gl

__all__ = ["backward"]

TILE = 16
_EXT_MARKER = "// @float-atomics-extension@"
_programs: dict[tuple[str, str, int], Any] = {}
_own_pool: gl.BufferPool | None = None


def _float_atomic_extension() -> str | None:
    """The float-atomics extension to enable, or None for the portable fallback."""
    if not gl.has_float_atomics():
        return None
    ext = gl.context().extensions
    return "GL_NV_shader_atomic_float" if "GL_NV_shader_atomic_float" in ext else "GL_EXT_shader_atomic_float"


def _backward_program(ext: str | None, cache: int) -> Any:
    """backward.comp compiled with or without the float-atomics extension (cached)."""
    key = ("backward", ext or "", cache)
    prog = _programs.get(key)
    if prog is None:
        path = gl.shader_dir() / "backward.comp"
        if not path.is_file():
            raise RenderError(f"shader shaders/backward.comp not found in {gl.shader_dir()}")
        lines = path.read_text(encoding="utf-8").split("\n")
        defines: dict[str, Any] = {"PAINTS_BINDING": 5, "BW_CACHE": cache}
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
    *,
    cache: int = 32,
) -> dict[str, np.ndarray]:
    """Gradients of the loss w.r.t. lines [L,4], item colours [I,4] and stroke widths [I].

    ``grad_image`` is dL/d(premultiplied image) [H, W, 4]. Uses the float-atomics fast path when
    :func:`svgshade.raster.gl.has_float_atomics` allows it, else the slot fallback. ``cache`` is the
    number of items per tile whose per-pixel coverage is kept between the two passes.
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
    grad_a = np.ascontiguousarray(np.asarray(grad_image, dtype=np.float32))
    if grad_a.shape != (height, width, 4):
        raise RenderError(f"backward: grad_image must have shape ({height}, {width}, 4), got {grad_a.shape}")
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

    out = {
        "grad_lines": np.zeros((n_lines, 4), np.float32),
        "grad_color": np.zeros((n_items, 4), np.float32),
        "grad_width": np.zeros(n_items, np.float32),
    }
    if n_items == 0 or n_lines == 0 or n_pt == 0:
        return out

    tiles_x, tiles_y = -(-width // TILE), -(-height // TILE)
    ext = _float_atomic_extension()
    fast = ext is not None
    pool = _pool(rasterizer)
    put = pool.put
    put("bw_lines", lines_a, 0)
    put("bw_line_flags", flags_a, 1)
    put("bw_items", items_a, 2)
    put("bw_item_color", color_a, 3)
    put("bw_item_width", width_a, 4)
    put("bw_paints", paints_a if paints_a.size else np.zeros(96, np.float32), 5)
    put("bw_item_bbox", bbox, 6)
    put("bw_item_tile_offset", tile_offset, 7)
    put("bw_tile_start", tile_start, 8)
    put("bw_tile_refs", tile_refs, 9)
    put("bw_tile_backdrop", backdrop, 10)
    put("bw_grad_image", grad_a, 11)
    if fast:
        out_lines = pool.zeros("bw_out_lines", n_lines * 16, 12)
        out_items = pool.zeros("bw_out_items", n_items * 20, 13)
        width_base = n_items * 4
    else:
        out_lines = pool.zeros("bw_out_lines", n_refs * 16, 12)
        out_items = pool.zeros("bw_out_items", n_pt * 20, 13)
        width_base = n_pt * 4
    row_grad = pool.zeros("bw_row_grad", n_pt * TILE * 4, 14)
    line_item = put("bw_line_item", np.full(n_lines, -1, np.int32), 15)

    prog = _backward_program(ext, int(cache))
    gl.dispatch(prog, (tiles_x, tiles_y, 1), {
        "u_width": width, "u_height": height, "u_items": n_items, "u_width_base": width_base,
    })

    # reduce.comp: backdrop gradients per line, plus the slot sums in the fallback
    red = gl.program("reduce")
    pool.buffers["bw_lines"].bind_to_storage_buffer(0)
    line_item.bind_to_storage_buffer(1)
    pool.buffers["bw_items"].bind_to_storage_buffer(2)
    pool.buffers["bw_item_bbox"].bind_to_storage_buffer(3)
    pool.buffers["bw_item_tile_offset"].bind_to_storage_buffer(4)
    row_grad.bind_to_storage_buffer(5)
    if fast:
        grad_lines = out_lines
        grad_items = out_items
        grad_lines.bind_to_storage_buffer(6)
        for name, b in (("bw_dummy7", 7), ("bw_dummy8", 8), ("bw_dummy9", 9), ("bw_dummy10", 10)):
            pool.get(name, 16, b)
        grad_items.bind_to_storage_buffer(11)
        n_inv = n_lines
    else:
        grad_lines = pool.get("bw_grad_lines", n_lines * 16, 6)
        out_lines.bind_to_storage_buffer(7)
        order = np.argsort(tile_refs, kind="stable").astype(np.int32)
        start = np.zeros(n_lines + 1, np.int32)
        np.cumsum(np.bincount(tile_refs, minlength=n_lines), out=start[1:])
        put("bw_ref_order", order, 8)
        put("bw_line_ref_start", start, 9)
        out_items.bind_to_storage_buffer(10)
        grad_items = pool.get("bw_grad_items", n_items * 20, 11)
        n_inv = n_lines + n_items
    gl.dispatch(red, gl.groups_1d(n_inv, 64), {
        "u_lines": n_lines, "u_items": n_items, "u_fallback": 0 if fast else 1,
        "u_width": width, "u_height": height, "u_tiles_x": tiles_x, "u_tiles_y": tiles_y,
        "u_width_base": n_items * 4, "u_slot_width_base": n_pt * 4,
    })

    out["grad_lines"] = gl.read(grad_lines, np.float32, (n_lines, 4))
    out["grad_color"] = gl.read(grad_items, np.float32, (n_items, 4))
    out["grad_width"] = gl.read(grad_items, np.float32, n_items, offset=n_items * 16)
    return out
