"""The OpenGL layer of the shader backend, and :class:`GLRasterizer`, the GLSL twin of the numpy stages.

Why a thin layer of its own: every stage (and ``gl_backward.py``) needs the same four things, one
GL context per process, shader programs compiled from the installed ``shaders/`` folder with errors
that point at the right file and line, SSBOs that are reused between frames instead of reallocated,
and a portable way to dispatch more than 65535 workgroups.

Helper API (all module level; the context is created lazily on first use):

``context() -> moderngl.Context``
    The process-wide standalone EGL context (OpenGL 4.3 core). Raises
    :class:`svgshade.errors.RenderError` naming the Debian packages ``libegl1 libgl1-mesa-dri
    libegl-mesa0`` when EGL or OpenGL 4.3 is missing.
``program(name, defines=None) -> moderngl.ComputeShader``
    Compiles ``shaders/<name>.comp`` (found next to the installed package), cached per (name,
    defines). The ``.comp`` file has no ``#version`` line: the loader writes ``#version 430``, then
    every ``#extension`` line of the file (hoisted, so they come first), then ``#define KEY VALUE``
    for each entry of ``defines``, then the file with each ``#include "X.glsl"`` line replaced by
    ``shaders/X.glsl``; a file with no ``#include`` gets ``common.glsl`` prepended. (So a shader
    can ``#define`` switches, e.g. ``PAINTS_BINDING``, before including common.glsl.) Compile
    errors become ``RenderError("shaders/NAME.comp:LINE: ...")`` with the file and line mapped
    back through the concatenation.
``compile_source(source, name="<string>", defines=None) -> moderngl.ComputeShader``
    The same for a source string (used by ``program`` and by the compile-error test).
``has_float_atomics() -> bool``
    ``GL_NV_shader_atomic_float`` or ``GL_EXT_shader_atomic_float`` is present, and neither the
    environment (``SVGSHADE_FLOAT_ATOMICS=0``) nor a :func:`reproducible` block forbids it
    (``SVGSHADE_FLOAT_ATOMICS=1`` allows it even there). Float atomics add in whatever order the
    threads arrive, so a backward differs from run to run in the last bits; the slot reduction
    adds in a fixed order (bit-identical, about 2 ms more per backward on llvmpipe at 224², 30 ms
    more at 64 paths 256²). Read on every call so a test can flip it.
``reproducible()``
    Context manager: the slot reduction inside it. The optimizer runs its loop in one, so a
    customization repeats to the bit.
``upload(array, binding=None) -> moderngl.Buffer``
    A new SSBO holding ``array`` (converted to a C-contiguous 4-byte dtype; at least 16 bytes so
    empty arrays still bind), optionally bound to ``binding``.
``read(buffer, dtype, shape, offset=0) -> np.ndarray``
    Read back ``prod(shape)`` elements of ``dtype`` starting at byte ``offset`` (a copy).
``BufferPool``
    Named SSBOs that grow (never shrink) and are reused across calls: ``pool.put(name, array,
    binding)`` writes an array into the named buffer, ``pool.get(name, nbytes, binding)`` returns a
    buffer of at least ``nbytes`` (contents undefined), ``pool.zeros(name, nbytes, binding)`` the
    same cleared to zero.
``dispatch(prog, groups, uniforms=None)``
    Sets ``uniforms`` (those the compiler optimized away are ignored), runs ``prog`` over
    ``groups`` workgroups and issues a memory barrier so the next dispatch or readback sees the
    writes. ``groups`` is an int or (x, y, z) tuple.
``groups_1d(n, local_size) -> (gx, gy, 1)``
    Workgroups covering ``n`` invocations, folded into y past 65535; in GLSL use
    ``GLOBAL_INDEX_1D`` (common.glsl) for the flat index and compare it with your count uniform.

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

import contextlib
import os
import re
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import svgshade
from svgshade.errors import RenderError

__all__ = [
    "BufferPool", "GLFrame", "GLRasterizer", "compile_source", "context", "dispatch", "groups_1d",
    "has_float_atomics", "max_ssbo_bytes", "program", "read", "reproducible", "shader_dir", "upload",
]

_MISSING_GL = (
    "cannot create a headless OpenGL 4.3 context over EGL ({err}); install the Debian packages "
    "libegl1 libgl1-mesa-dri libegl-mesa0 (Mesa llvmpipe works without a GPU) or use "
    "backend='reference'"
)

_ctx: Any = None
_ctx_thread: int | None = None
_ctx_lock = threading.Lock()
_programs: dict[tuple[str, tuple[tuple[str, str], ...]], Any] = {}
MAX_GROUPS = 65535


def shader_dir() -> Path:
    """The ``shaders/`` folder shipped inside the installed package."""
    return Path(svgshade.__file__).parent / "shaders"


def context() -> Any:
    """The process-wide moderngl context, created on first use (EGL, OpenGL >= 4.3).

    The context is current on the thread that created it only (EGL allows one thread at a time);
    a call from another thread raises a RenderError saying so instead of moderngl's bare
    "cannot create buffer".
    """
    global _ctx, _ctx_thread
    if _ctx is not None:
        if _ctx_thread != threading.get_ident():
            raise RenderError(
                "the OpenGL context of the shader backend belongs to the thread that first rendered; "
                "call the shader backend from that thread (or use backend='reference')")
        return _ctx
    with _ctx_lock:
        if _ctx is None:
            try:
                import moderngl
            except ImportError as exc:  # pragma: no cover - moderngl is a hard dependency
                raise RenderError(_MISSING_GL.format(err=f"moderngl not importable: {exc}")) from None
            try:
                from .egl_device import context_kwargs  # SVGSHADE_EGL_DEVICE picks among several

                _ctx = moderngl.create_standalone_context(backend="egl", require=430, **context_kwargs())
                _ctx_thread = threading.get_ident()
            except Exception as exc:  # moderngl raises its own Error or plain Exceptions
                msg = " ".join(str(exc).split()) or type(exc).__name__
                raise RenderError(_MISSING_GL.format(err=msg)) from None
    return _ctx


_max_ssbo: int | None = None


def max_ssbo_bytes() -> int:
    """GL_MAX_SHADER_STORAGE_BLOCK_SIZE: the largest buffer one shader may address (cached)."""
    global _max_ssbo
    if _max_ssbo is None:
        v = context().info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE") or 2**27
        _max_ssbo = int(v)
    return _max_ssbo


_reproducible_depth = 0


@contextlib.contextmanager
def reproducible() -> Iterator[None]:
    """Inside this block the backward sums in a fixed order (the optimizer runs its loop in one):
    float atomics add in the threads' order, and 200 Adam steps grow those last-bit differences
    into visibly different results from one run to the next."""
    global _reproducible_depth
    _reproducible_depth += 1
    try:
        yield
    finally:
        _reproducible_depth -= 1


def has_float_atomics() -> bool:
    """Whether the backward may ``atomicAdd`` floats: allowed here (env, :func:`reproducible`) and
    offered (vendor extension)."""
    env = os.environ.get("SVGSHADE_FLOAT_ATOMICS", "")
    if env == "0" or (env != "1" and _reproducible_depth):
        return False
    ext = context().extensions
    return "GL_NV_shader_atomic_float" in ext or "GL_EXT_shader_atomic_float" in ext


# ----------------------------------------------------------------------------------------------
# Programs

_ERR_LINE = re.compile(r"^\s*(\d+)\s*[:(]\s*(\d+)\s*\)?")


_INCLUDE = re.compile(r'^\s*#\s*include\s+"([A-Za-z0-9_.\-]+\.glsl)"\s*$')


def _assemble(
    source: str, name: str, defines: Mapping[str, Any] | None
) -> tuple[str, list[tuple[int, str, int]]]:
    """Concatenate header, common.glsl and ``source``; return it with a line map.

    A line ``#include "X.glsl"`` in ``source`` is replaced by ``shaders/X.glsl`` (one level);
    without one, common.glsl is prepended. The line map lists (first concatenated line, file
    name, first line in that file) per chunk, so compiler messages, which count lines of the
    whole string, can be mapped back.
    """
    body_lines = source.splitlines()
    if body_lines and body_lines[0].lstrip().startswith("#version"):
        body_lines[0] = ""  # the loader writes its own #version
    hoisted = []
    for i, line in enumerate(body_lines):
        if line.lstrip().startswith("#extension"):
            hoisted.append(line.strip())
            body_lines[i] = ""  # keep numbering
    header = ["#version 430", *hoisted]
    for key, val in (defines or {}).items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", str(key)):
            raise RenderError(f"bad shader define name {key!r}")
        if isinstance(val, bool):
            val = int(val)
        header.append(f"#define {key} {val}")

    def include(fname: str) -> list[str]:
        path = shader_dir() / fname
        if not path.is_file():
            raise RenderError(f"{name}: included shader file shaders/{fname} not found")
        return path.read_text(encoding="utf-8").splitlines()

    chunks: list[tuple[str, list[str], int]] = [("<header>", header, 1)]
    if not any(_INCLUDE.match(line) for line in body_lines):
        chunks.append(("shaders/common.glsl", include("common.glsl"), 1))
        chunks.append((name, body_lines, 1))
    else:
        start = 0
        for i, line in enumerate(body_lines):
            m = _INCLUDE.match(line)
            if m:
                chunks.append((name, body_lines[start:i], start + 1))
                chunks.append((f"shaders/{m.group(1)}", include(m.group(1)), 1))
                start = i + 1
        chunks.append((name, body_lines[start:], start + 1))
    out: list[str] = []
    line_map: list[tuple[int, str, int]] = []
    for fname, lines, base in chunks:
        line_map.append((len(out) + 1, fname, base))
        out.extend(lines)
    return "\n".join(out) + "\n", line_map


def _map_line(line: int, line_map: list[tuple[int, str, int]]) -> tuple[str, int]:
    fname, first = line_map[0][1], line
    for start, f, base in line_map:
        if line >= start:
            fname, first = f, line - start + base
    return fname, first


def _compile_error(exc: Exception, name: str, line_map: list[tuple[int, str, int]]) -> RenderError:
    text = str(exc)
    msgs = []
    for raw in text.splitlines():
        m = _ERR_LINE.match(raw)
        if not m or "error" not in raw.lower():
            continue
        # Mesa: "0:12(3): error: ..."; NVIDIA: "0(12) : error C...". The second number is the line.
        fname, ln = _map_line(int(m.group(2)), line_map)
        detail = raw[m.end():].lstrip(" :()0123456789").strip()
        msgs.append(f"{fname}:{ln}: {detail}")
    if not msgs:
        flat = " ".join(text.split())
        return RenderError(f"{name}: shader failed to compile: {flat}")
    more = f" (and {len(msgs) - 1} more)" if len(msgs) > 1 else ""
    return RenderError(f"{msgs[0]}{more}")


def compile_source(source: str, name: str = "<string>", defines: Mapping[str, Any] | None = None) -> Any:
    """Compile a compute shader from source text with the loader's header and common.glsl."""
    full, line_map = _assemble(source, name, defines)
    ctx = context()
    try:
        return ctx.compute_shader(full)
    except Exception as exc:
        raise _compile_error(exc, name, line_map) from None


def program(name: str, defines: Mapping[str, Any] | None = None) -> Any:
    """The compiled ``shaders/<name>.comp`` (cached per name and defines)."""
    key = (name, tuple(sorted((str(k), str(v)) for k, v in (defines or {}).items())))
    prog = _programs.get(key)
    if prog is None:
        path = shader_dir() / f"{name}.comp"
        if not path.is_file():
            raise RenderError(f"shader shaders/{name}.comp not found in {shader_dir()}")
        prog = compile_source(path.read_text(encoding="utf-8"), f"shaders/{name}.comp", defines)
        _programs[key] = prog
    return prog


# ----------------------------------------------------------------------------------------------
# Buffers and dispatch

_DTYPES = {"f": np.float32, "i": np.int32, "u": np.uint32, "b": np.int32}


def _as_gl_array(array: np.ndarray) -> np.ndarray:
    a = np.asarray(array)
    kind = a.dtype.kind
    if kind not in _DTYPES:
        raise RenderError(f"cannot upload arrays of dtype {a.dtype} to the GPU")
    return np.ascontiguousarray(a, dtype=_DTYPES[kind])


def upload(array: np.ndarray, binding: int | None = None) -> Any:
    """A new SSBO holding ``array`` (4-byte dtype, at least 16 bytes)."""
    a = _as_gl_array(array)
    ctx = context()
    if a.nbytes == 0:
        buf = ctx.buffer(reserve=16)
    else:
        buf = ctx.buffer(a.tobytes())
    if binding is not None:
        buf.bind_to_storage_buffer(binding)
    return buf


def read(buffer: Any, dtype: Any, shape: tuple[int, ...] | int, offset: int = 0) -> np.ndarray:
    """A copy of ``prod(shape)`` elements of ``dtype`` read from ``buffer`` at byte ``offset``."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    count = int(np.prod(shape)) if shape else 1
    dt = np.dtype(dtype)
    if count == 0:
        return np.zeros(shape, dtype=dt)
    context()  # the calling thread must own the context
    raw = buffer.read(size=count * dt.itemsize, offset=offset)
    return np.frombuffer(raw, dtype=dt).reshape(shape).copy()


class BufferPool:
    """Named SSBOs reused between calls; a buffer is reallocated only when it must grow.

    Why: allocating a fresh GL buffer per dispatch costs more than the dispatch itself on small
    scenes (llvmpipe zero-fills new storage), and the optimization loop renders the same sizes
    over and over.
    """

    def __init__(self) -> None:
        self.buffers: dict[str, Any] = {}

    def get(self, name: str, nbytes: int, binding: int | None = None) -> Any:
        """A buffer of at least ``nbytes`` bytes (contents undefined), optionally bound."""
        nbytes = max(int(nbytes), 16)
        context()  # also: the calling thread owns the context
        limit = max_ssbo_bytes()
        if nbytes > limit:
            raise RenderError(f"buffer {name!r} needs {nbytes / 2**20:.0f} MiB, over this GPU's shader "
                              f"storage limit of {limit / 2**20:.0f} MiB; render a smaller canvas or scene")
        buf = self.buffers.get(name)
        if buf is None or buf.size < nbytes:
            if buf is not None:
                nbytes = min(max(nbytes, int(buf.size * 1.5)), limit)
                buf.release()
            nbytes = min((nbytes + 255) // 256 * 256, limit)
            buf = context().buffer(reserve=nbytes)
            self.buffers[name] = buf
        if binding is not None:
            buf.bind_to_storage_buffer(binding)
        return buf

    def put(self, name: str, array: np.ndarray, binding: int | None = None) -> Any:
        """Write ``array`` at the start of the named buffer (grown as needed)."""
        a = _as_gl_array(array)
        buf = self.get(name, a.nbytes, binding)
        if a.nbytes:
            buf.write(a.tobytes())
        return buf

    def zeros(self, name: str, nbytes: int, binding: int | None = None) -> Any:
        """The named buffer with its first ``nbytes`` (at least 16) bytes set to zero."""
        buf = self.get(name, nbytes, binding)
        buf.clear(size=max(int(nbytes), 16) // 4 * 4)
        return buf

    def release(self) -> None:
        for buf in self.buffers.values():
            buf.release()
        self.buffers.clear()


def groups_1d(n: int, local_size: int) -> tuple[int, int, int]:
    """Workgroups covering ``n`` invocations of ``local_size``, folded into y past 65535."""
    g = max(1, -(-int(n) // local_size))
    if g <= MAX_GROUPS:
        return (g, 1, 1)
    gy = -(-g // MAX_GROUPS)
    if gy > MAX_GROUPS:
        raise RenderError(f"too many workgroups for one dispatch ({g})")
    return (MAX_GROUPS, gy, 1)


def set_uniforms(prog: Any, uniforms: Mapping[str, Any] | None) -> None:
    """Set uniforms by name, skipping those the compiler removed as unused."""
    for key, val in (uniforms or {}).items():
        try:
            u = prog[key]
        except KeyError:
            continue
        u.value = val


def dispatch(prog: Any, groups: int | tuple[int, ...], uniforms: Mapping[str, Any] | None = None) -> None:
    """Run ``prog`` over ``groups`` workgroups, then a barrier so later work sees its writes."""
    context()  # the calling thread must own the context
    set_uniforms(prog, uniforms)
    g = (groups, 1, 1) if isinstance(groups, int) else tuple(groups) + (1,) * (3 - len(groups))
    if min(g) <= 0:
        return
    prog.run(*g)
    context().memory_barrier()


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


_INT_MAX = np.iinfo(np.int32).max
_INT_MIN = np.iinfo(np.int32).min


class GLFrame:
    """The GPU state of one forward pass, kept so the backward can reuse it without re-uploading.

    Buffers (``frame.buffers[name]``, std430, tightly packed, counts below): ``cubics`` f32 [S, 8],
    ``seg_flags`` i32 [S], ``seg_item`` i32 [S], ``seg_count`` / ``line_offset`` i32 [S],
    ``lines`` f32 [L, 4], ``line_seg`` i32 [L], ``line_t`` f32 [L, 2], ``line_flags`` i32 [L],
    ``items`` i32 [I, 4], ``item_color`` f32 [I, 4], ``item_width`` f32 [I], ``paints`` f32
    [G, 96], ``item_bbox`` i32 [I, 4], ``item_tile_offset`` i32 [I], ``tile_start`` i32 [PT + 1],
    ``tile_refs`` i32 [R] (ascending per tile), ``tile_backdrop`` f32 [PT, 16], fine's per-tile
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
        self.tx, self.ty = -(-width // 16), -(-height // 16)
        self.n_segs = self.n_lines = self.n_items = self.n_paints = 0
        self.n_path_tiles = self.n_refs = 0
        self.mode = 0
        self.host: dict[str, np.ndarray] = {}
        self.refs: dict[str, Any] = {}  # the numpy objects whose contents these buffers hold
        self._released = False
        self._recycle: Any = None

    def read(self, name: str, dtype: Any, shape: tuple[int, ...]) -> np.ndarray:
        """Read back the first ``prod(shape)`` elements of buffer ``name``."""
        return read(self.buffers[name], dtype, shape)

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


class GLRasterizer:
    """The shader backend: the numpy stage functions of ``svgshade.raster``, run as GLSL.

    The stage methods (numpy in, numpy out, same signatures as the twin) upload their inputs and
    read everything back, for tests; :meth:`forward` runs all stages keeping the buffers on the
    GPU and reads back only the small arrays needed to size the next dispatch and the image.
    """

    LOCAL = 64  # workgroup size of the per-cubic / per-line passes (common.glsl users)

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
    def _tessellate_gpu(self, fr: GLFrame) -> None:
        b = fr.buffers
        S = fr.n_segs
        fr.pool.get("seg_count", 4 * S)
        if S:
            b["cubics"].bind_to_storage_buffer(0)
            b["seg_count"].bind_to_storage_buffer(1)
            dispatch(program("tessellate_count"), groups_1d(S, self.LOCAL), {"n_segs": S})
            seg_count = read(b["seg_count"], np.int32, S)
        else:
            seg_count = np.zeros(0, np.int32)
        line_offset, L = _exclusive_sum(seg_count)
        fr.n_lines = L
        fr.host["seg_count"], fr.host["line_offset"] = seg_count, line_offset
        fr.pool.put("line_offset", line_offset)
        for name, nb in (("lines", 16), ("line_seg", 4), ("line_t", 8), ("line_flags", 4)):
            fr.pool.get(name, nb * L)
        if S:
            for k, name in enumerate(("cubics", "seg_count", "line_offset", "seg_flags", "lines",
                                      "line_seg", "line_t", "line_flags")):
                b[name].bind_to_storage_buffer(k)
            dispatch(program("tessellate_emit"), groups_1d(S, self.LOCAL), {"n_segs": S})

    def _binning_gpu(self, fr: GLFrame) -> None:
        b, pool = fr.buffers, fr.pool
        L, I, W, H = fr.n_lines, fr.n_items, fr.width, fr.height
        uni = {"n_lines": L, "W": W, "H": H, "n_items": I}
        init = np.tile(np.array([_INT_MAX, _INT_MAX, _INT_MIN, _INT_MIN], np.int32), I)
        pool.put("item_bbox", init)
        common = ("lines", "line_seg", "seg_item", "items", "item_width", "item_bbox")
        if L:
            for k, name in enumerate(common):
                b[name].bind_to_storage_buffer(k)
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
            for k, name in enumerate((*common, "item_tile_offset", "tile_count")):
                b[name].bind_to_storage_buffer(k)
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
        pool.get("tile_backdrop", 64 * PT)
        if L and PT and R:
            pool.zeros("tile_count", 4 * PT)  # reused as the fill cursor
            for k, name in enumerate((*common, "item_tile_offset", "tile_count", "tile_start",
                                      "tile_refs")):
                b[name].bind_to_storage_buffer(k)
            dispatch(program("binning_fill"), groups_1d(L, self.LOCAL), uni)
        if PT:
            for k, name in enumerate(("lines", "items", "item_width", "item_bbox", "item_tile_offset",
                                      "tile_start", "tile_refs", "tile_backdrop")):
                b[name].bind_to_storage_buffer(k)
            dispatch(program("backdrop"), groups_1d(I * fr.ty, self.LOCAL), uni)

    def _fine_gpu(self, fr: GLFrame, mode: int) -> np.ndarray:
        b, pool = fr.buffers, fr.pool
        W, H = fr.width, fr.height
        start, pairs = tile_item_lists(fr.host["item_bbox"], fr.host["item_tile_offset"], fr.n_path_tiles,
                                       fr.tx, fr.ty)
        pool.put("tile_item_start", start)
        pool.put("tile_items", pairs)
        out = "image" if mode == 0 else "ids"
        px_bytes = 16 if mode == 0 else 4
        # Bands of tile rows so that one output buffer stays under the SSBO size limit.
        band = max(1, min(fr.ty, max_ssbo_bytes() // (px_bytes * W * 16)))
        pool.get(out, px_bytes * W * min(H, band * 16))
        names = ("lines", "line_flags", "items", "item_color", "item_width", "tile_item_start",
                 "tile_items", "tile_start", "tile_refs", "tile_backdrop", "paints", out)
        for k, name in enumerate(names):
            b[name].bind_to_storage_buffer(k)
        fr.mode = mode
        kinds = fr.host["items"][:, 0] if fr.n_items else np.zeros(0, np.int32)
        paint = fr.host["items"][:, 1] if fr.n_items else np.zeros(0, np.int32)
        defines = {"MODE": mode, "HAS_STROKES": int(bool((kinds == 2).any())),
                   "HAS_PAINTS": int(bool((paint >= 0).any()) and fr.n_paints > 0)}
        prog = program("fine", defines)
        result = np.empty((H, W, 4) if mode == 0 else (H, W), np.float32 if mode == 0 else np.int32)
        for ty0 in range(0, fr.ty, band):
            nty = min(band, fr.ty - ty0)
            dispatch(prog, (fr.tx, nty, 1), {"W": W, "H": H, "ty_base": ty0})
            y0, y1 = ty0 * 16, min(H, (ty0 + nty) * 16)
            shape = (y1 - y0, W, 4) if mode == 0 else (y1 - y0, W)
            result[y0:y1] = read(b[out], result.dtype, shape)
        return result

    # ------------------------------------------------------------------ uploads
    @staticmethod
    def _put_items(fr: GLFrame, items: Any, item_color: Any, item_width: Any, paints: Any) -> None:
        items = _i32(items).reshape(-1, 4)
        fr.n_items = items.shape[0]
        fr.host["items"] = items
        fr.pool.put("items", items)
        fr.pool.put("item_color", _f32(item_color).reshape(-1, 4))
        fr.pool.put("item_width", _f32(item_width).reshape(-1))
        paints = _f32(paints if paints is not None else np.zeros((0, 96))).reshape(-1, 96)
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
            "tile_backdrop": fr.read("tile_backdrop", np.float32, (fr.n_path_tiles, 16)),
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
        """Stage 3 on the GPU: premultiplied image [H, W, 4] (mode 0) or ids [H, W] (mode 1)."""
        W, H = _check_size(width, height)
        if mode not in (0, 1):
            raise RenderError(f"fine mode must be 0 (image) or 1 (ids), got {mode!r}")
        fr = self._frame_for(binned, lines, line_flags, W, H)
        self._put_items(fr, items, item_color, item_width, paints)
        return self._fine_gpu(fr, mode)

    def backward(self, binned: Mapping[str, np.ndarray], lines: np.ndarray, line_flags: np.ndarray,
                 items: np.ndarray, item_color: np.ndarray, item_width: np.ndarray,
                 paints: np.ndarray, width: int, height: int, grad_image: np.ndarray
                 ) -> dict[str, np.ndarray]:
        """Stage 4 on the GPU (``svgshade.raster.gl_backward``), on the chained frame if possible."""
        from svgshade.raster import gl_backward

        W, H = _check_size(width, height)
        fr = self._chained(W, H, binned=binned, lines=lines, line_flags=line_flags)
        if fr is None:
            return gl_backward.backward(self, binned, lines, line_flags, items, item_color, item_width,
                                        paints, width, height, grad_image)
        self._put_items(fr, items, item_color, item_width, paints)
        return gl_backward.backward_frame(self, fr, grad_image)

    # ------------------------------------------------------------------ fused path
    def backward_frame(self, frame: GLFrame, grad_image: np.ndarray) -> dict[str, np.ndarray]:
        """The backward stage on a fused forward's frame (``gl_backward.backward_frame``)."""
        from svgshade.raster import gl_backward

        return gl_backward.backward_frame(self, frame, grad_image)

    def forward(self, cubics: np.ndarray, seg_flags: np.ndarray, seg_item: np.ndarray,
                items: np.ndarray, item_color: np.ndarray, item_width: np.ndarray,
                paints: np.ndarray | None, width: int, height: int, mode: int = 0
                ) -> tuple[np.ndarray, GLFrame]:
        """All forward stages with the buffers kept on the GPU.

        Returns the premultiplied image [H, W, 4] (mode 0) or ids [H, W] (mode 1) and the
        :class:`GLFrame`, whose buffers the backward reads (``gl_backward.backward_frame``).
        Reads back only seg_count [S], item_bbox [I, 4], tile counts [PT] and the output.
        """
        W, H = _check_size(width, height)
        if mode not in (0, 1):
            raise RenderError(f"fine mode must be 0 (image) or 1 (ids), got {mode!r}")
        fr = self.new_frame(W, H)
        cubics = _f32(cubics).reshape(-1, 8)
        fr.n_segs = cubics.shape[0]
        fr.pool.put("cubics", cubics)
        fr.pool.put("seg_flags", _i32(seg_flags).reshape(-1))
        fr.pool.put("seg_item", _i32(seg_item).reshape(-1))
        self._put_items(fr, items, item_color, item_width, paints)
        self._tessellate_gpu(fr)
        self._binning_gpu(fr)
        return self._fine_gpu(fr, mode), fr
