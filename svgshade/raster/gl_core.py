"""The lower room of the shader backend: GL context, shader loader and compiler, buffers, dispatch.

Why a room of its own: the rasterizer host (``gl.py``) and its backward (``gl_backward.py``)
need the same four things, one GL context per process, shader programs compiled from the
installed ``shaders/`` folder with errors that point at the right file and line, SSBOs that are
reused between frames instead of reallocated, and a portable way to dispatch more than 65535
workgroups. Both sit above this module and neither imports the other's internals.

Helper API (all module level; the context is created lazily on first use):

``context() -> moderngl.Context``
    The process-wide standalone EGL context (OpenGL 4.3 core). Raises
    :class:`svgshade.errors.RenderError` naming the Debian packages ``libegl1 libgl1-mesa-dri
    libegl-mesa0`` when EGL or OpenGL 4.3 is missing.
``program(name, defines=None) -> moderngl.ComputeShader``
    Compiles ``shaders/<name>.comp`` (found next to the installed package), cached per (name,
    defines). The ``.comp`` file has no ``#version`` line: the loader writes ``#version 430``, then
    every ``#extension`` line of the file (hoisted, so they come first), then the contract's
    ``#define`` block (``svgshade.raster.contract.glsl_defines``: TILE, item kinds, caps,
    tolerances, ...), then ``#define KEY VALUE`` for each entry of ``defines``, then the file
    with each ``#include "X.glsl"`` line replaced by ``shaders/X.glsl``; a file with no
    ``#include`` gets ``common.glsl`` prepended. (So a shader can ``#define`` switches, e.g.
    ``PAINTS_BINDING``, before including common.glsl.) Compile errors become
    ``RenderError("shaders/NAME.comp:LINE: ...")`` with the file and line mapped back through
    the concatenation.
``compile_source(source, name="<string>", defines=None) -> moderngl.ComputeShader``
    The same for a source string (used by ``program`` and by the compile-error test).
``has_float_atomics() -> bool``
    ``GL_NV_shader_atomic_float`` or ``GL_EXT_shader_atomic_float`` is present, and neither the
    environment (``SVGSHADE_FLOAT_ATOMICS=0``) nor a :func:`reproducible` block forbids it
    (``SVGSHADE_FLOAT_ATOMICS=1`` allows it even there). Float atomics add in whatever order the
    threads arrive, so a backward differs from run to run in the last bits; the slot reduction
    adds in a fixed order (bit-identical, a little slower: ``docs/architecture.md`` gives the
    measured cost and its command). Read on every call so a test can flip it.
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
``bind(bindings, buffers)``
    Binds each buffer of a stage's binding list (``svgshade.raster.stages``) to its index.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import svgshade
from svgshade.errors import RenderError
from svgshade.raster import contract

__all__ = [
    "MAX_GROUPS", "BufferPool", "bind", "compile_source", "context", "dispatch", "groups_1d",
    "has_float_atomics", "max_ssbo_bytes", "program", "read", "reproducible", "set_uniforms",
    "shader_dir", "upload",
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

                _ctx = _create(moderngl, context_kwargs())
                _ctx_thread = threading.get_ident()
            except Exception as exc:  # moderngl raises its own Error or plain Exceptions
                msg = " ".join(str(exc).split()) or type(exc).__name__
                raise RenderError(_MISSING_GL.format(err=msg)) from None
    return _ctx


_SONAMES = {"libgl": "libGL.so.1", "libegl": "libEGL.so.1"}


def is_llvmpipe() -> bool:
    """Whether the context runs on Mesa's llvmpipe, whose loop cap (contract.LLVMPIPE_LOOP_LIMIT)
    the rasterizer has to respect."""
    return "llvmpipe" in str(context().info.get("GL_RENDERER", "")).lower()


def _create(moderngl: Any, kwargs: dict[str, Any]) -> Any:
    """The standalone EGL context; on Linux with the libraries named by their sonames first.

    Why: without names glcontext looks both up with ``ctypes.util.find_library``, which runs
    ``ldconfig -p`` twice (15 to 35 ms of a one-file ``svgshade render``), and its EGL factory
    imports ``ctypes.util`` (and with it subprocess, ~5 ms) even when given the names, so
    glcontext's EGL backend is called directly unless a ``GLCONTEXT_*`` variable is set (those
    are read by the factory, so then it runs). Where the sonames do not load, the lookup runs as
    before.
    """
    if sys.platform.startswith("linux"):
        try:
            if not any(k.startswith("GLCONTEXT_") for k in os.environ):
                from glcontext import egl

                raw = egl.create_context(glversion=430, mode="standalone", **_SONAMES, **kwargs)
                try:
                    return moderngl.create_context(require=430, standalone=True, context=raw)
                except Exception:
                    raw.release()  # the fallback below makes its own context: none left behind
                    raise
            return moderngl.create_standalone_context(backend="egl", require=430, **_SONAMES, **kwargs)
        except Exception:  # any failure: let glcontext find the libraries itself
            pass
    return moderngl.create_standalone_context(backend="egl", require=430, **kwargs)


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
    """Concatenate header (version, extensions, the contract's defines, ``defines``), common.glsl
    and ``source``; return it with a line map.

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
    header = ["#version 430", *hoisted, *contract.glsl_defines()]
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
    out = np.empty(shape, dtype=dt)
    buffer.read_into(out, size=count * dt.itemsize, offset=offset)  # one copy (read() makes two)
    return out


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


def bind(bindings: tuple[str, ...], buffers: Mapping[str, Any]) -> None:
    """Bind ``buffers[name]`` to binding ``k`` for each ``name`` at index ``k`` of ``bindings``
    (a stage's binding list in ``svgshade.raster.stages``; of ``a|b`` the one in ``buffers``)."""
    for k, entry in enumerate(bindings):
        for name in entry.split("|"):
            if name in buffers:
                buffers[name].bind_to_storage_buffer(k)
                break
        else:
            raise RenderError(f"no buffer for binding {k} ({entry})")
