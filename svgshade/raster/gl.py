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
    Compiles ``shaders/<name>.comp`` (found next to the installed package) with ``common.glsl``
    prepended, cached per (name, defines). The ``.comp`` file has no ``#version`` line: the loader
    writes ``#version 430``, then every ``#extension`` line of the file (hoisted, so they precede
    common.glsl), then ``#define KEY VALUE`` for each entry of ``defines``, then common.glsl, then
    the file. Compile errors become ``RenderError("shaders/NAME.comp:LINE: ...")``.
``compile_source(source, name="<string>", defines=None) -> moderngl.ComputeShader``
    The same for a source string (used by ``program`` and by the compile-error test).
``has_float_atomics() -> bool``
    ``GL_NV_shader_atomic_float`` or ``GL_EXT_shader_atomic_float`` is present and the environment
    variable ``SVGSHADE_NO_FLOAT_ATOMICS`` is not ``1``. Read the env variable on every call so a
    test can flip it.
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
"""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import svgshade
from svgshade.errors import RenderError

__all__ = [
    "BufferPool", "GLRasterizer", "compile_source", "context", "dispatch", "groups_1d",
    "has_float_atomics", "program", "read", "shader_dir", "upload",
]

_MISSING_GL = (
    "cannot create a headless OpenGL 4.3 context over EGL ({err}); install the Debian packages "
    "libegl1 libgl1-mesa-dri libegl-mesa0 (Mesa llvmpipe works without a GPU) or use "
    "backend='reference'"
)

_ctx: Any = None
_ctx_lock = threading.Lock()
_programs: dict[tuple[str, tuple[tuple[str, str], ...]], Any] = {}
MAX_GROUPS = 65535


def shader_dir() -> Path:
    """The ``shaders/`` folder shipped inside the installed package."""
    return Path(svgshade.__file__).parent / "shaders"


def context() -> Any:
    """The process-wide moderngl context, created on first use (EGL, OpenGL >= 4.3)."""
    global _ctx
    if _ctx is not None:
        return _ctx
    with _ctx_lock:
        if _ctx is None:
            try:
                import moderngl
            except ImportError as exc:  # pragma: no cover - moderngl is a hard dependency
                raise RenderError(_MISSING_GL.format(err=f"moderngl not importable: {exc}")) from None
            try:
                _ctx = moderngl.create_standalone_context(backend="egl", require=430)
            except Exception as exc:  # moderngl raises its own Error or plain Exceptions
                msg = " ".join(str(exc).split()) or type(exc).__name__
                raise RenderError(_MISSING_GL.format(err=msg)) from None
    return _ctx


def has_float_atomics() -> bool:
    """Whether the fast backward path may ``atomicAdd`` floats (vendor extension, env override)."""
    if os.environ.get("SVGSHADE_NO_FLOAT_ATOMICS", "") == "1":
        return False
    ext = context().extensions
    return "GL_NV_shader_atomic_float" in ext or "GL_EXT_shader_atomic_float" in ext


# ----------------------------------------------------------------------------------------------
# Programs

_ERR_LINE = re.compile(r"^\s*(\d+)\s*[:(]\s*(\d+)\s*\)?")


def _assemble(
    source: str, name: str, defines: Mapping[str, Any] | None
) -> tuple[str, list[tuple[int, str, int]]]:
    """Concatenate header, common.glsl and ``source``; return it with a line map.

    The line map lists (first concatenated line, file name, first line in that file) per chunk,
    so compiler messages, which count lines of the whole string, can be mapped back.
    """
    common_path = shader_dir() / "common.glsl"
    common = common_path.read_text(encoding="utf-8") if common_path.is_file() else ""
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
    chunks = [("<header>", header), ("shaders/common.glsl", common.splitlines()),
              (name, body_lines)]
    out: list[str] = []
    line_map: list[tuple[int, str, int]] = []
    for fname, lines in chunks:
        line_map.append((len(out) + 1, fname, 1))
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
        buf = self.buffers.get(name)
        if buf is None or buf.size < nbytes:
            if buf is not None:
                buf.release()
                nbytes = max(nbytes, int(buf.size * 1.5))
            nbytes = (nbytes + 255) // 256 * 256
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
    set_uniforms(prog, uniforms)
    g = (groups, 1, 1) if isinstance(groups, int) else tuple(groups) + (1,) * (3 - len(groups))
    if min(g) <= 0:
        return
    prog.run(*g)
    context().memory_barrier()


class GLRasterizer:
    """The shader backend: the stage functions of ``svgshade.raster`` on the GPU (filled in below)."""

    def __init__(self) -> None:
        self.pool = BufferPool()
