"""The forward-only render in numpy: ``render_array`` (``render_uint8``: its 8-bit pixels, what
``svgshade render`` writes).

Why a second entry beside ``svgshade.render``: rendering in CI needs no gradients, and importing
torch costs about 2 s of a 3 s one-file render. This module never imports torch. It packs a
Scene (numpy arrays from ``load_svg(..., tensors=False)``, or torch tensors, read as arrays)
with the same float32 arithmetic as ``pack.pack``, runs the same backend stages, and composites
as ``render`` does, so its pixels equal ``svgshade.render``'s (``tests/test_render_cli.py``).

It also owns the process's backends (``get_backend``): one GL context with its compiled shaders
serves ``render``, ``render_ids`` and ``render_array`` alike.
"""

from __future__ import annotations

import threading
import types
from typing import Any

import numpy as np

from ..backends import check_backend
from ..errors import LoopBudgetError, RenderError
from ..scene import Gradient, Scene
from .composite import NumpyOps, composite, needs_compositor
from .contract import (
    CAPS,
    ITEM_ALIASED,
    KIND_EVENODD,
    KIND_NONZERO,
    KIND_STROKE,
    LINE_END_CAP,
    LINE_START_CAP,
    PAINT_STRIDE,
    aliased,
)
from .layer_items import Marker, flatten, insert_markers
from .pack import cubic_rows, paint_record, viewbox_transform

_REFERENCE: Any = None  # the numpy twin's stages, imported on first use (the shader path needs none)
_shader: Any = None
_lock = threading.Lock()
#: Layers on the shader backend by the fine stage's blend stack (False: composite.py's passes).
LAYER_STACK = True


def get_backend(name: str) -> Any:
    """The stage functions of a backend; the shader one is created once per process, lazily."""
    global _shader, _REFERENCE
    if name == "reference":
        if _REFERENCE is None:
            from .backward import backward
            from .binning import binning
            from .fine import fine
            from .tessellate import tessellate

            _REFERENCE = types.SimpleNamespace(tessellate=tessellate, binning=binning, fine=fine,
                                               backward=backward)
        return _REFERENCE
    if name == "shader":
        with _lock:
            if _shader is None:
                from .gl import GLRasterizer

                _shader = GLRasterizer()
        return _shader
    check_backend(name, error=RenderError)  # raises: every render backend is handled above
    raise AssertionError(name)


def _arr(x: Any) -> np.ndarray:
    """A numpy view of a Scene value: numpy already, or a (CPU, detached) torch tensor."""
    if isinstance(x, np.ndarray):
        return x
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def pack_arrays(scene: Scene, width: int, height: int) -> dict[str, np.ndarray]:
    """``pack.pack`` in numpy float32: the same buffers, value for value, without autograd."""
    s, tx, ty = viewbox_transform(scene, width, height)
    f32 = np.float32
    pts_all: list[np.ndarray] = []
    idx_all: list[list[int]] = []
    counts: list[int] = []
    flag_at: list[tuple[int, int]] = []
    items: list[tuple[int, int, int, int]] = []
    colors: list[np.ndarray] = []
    paints: list[np.ndarray] = []
    paint_ids: dict[int, int] = {}
    stroke_pos: list[int] = []
    stroke_w: list[np.float32] = []
    base = 0
    n_seg = 0

    def paint_index(g: Gradient | None) -> int:
        if g is None:
            return -1
        if id(g) not in paint_ids:
            paint_ids[id(g)] = len(paints)
            paints.append(paint_record(g, s, tx, ty))
        return paint_ids[id(g)]

    for pi, p in enumerate(scene.paths):
        pts = _arr(p.points).astype(f32, copy=False)
        pts_all.append(pts)
        if p.fill is not None or p.fill_paint is not None:
            idx, _ = cubic_rows(p, close_open=True, base=base)
            if len(idx):
                kind = KIND_EVENODD if p.fill_rule == "evenodd" else KIND_NONZERO
                items.append((kind, paint_index(p.fill_paint), ITEM_ALIASED if aliased(p) else 0, pi))
                col = (_arr(p.fill).astype(f32, copy=False) if p.fill is not None
                       else np.array([0.0, 0.0, 0.0, 1.0], f32))
                colors.append(col)
                idx_all.extend(idx)
                counts.append(len(idx))
                n_seg += len(idx)
        st = p.stroke
        if st is not None and float(_arr(st.width)) > 0:
            idx, spans = cubic_rows(p, close_open=False, base=base)
            if len(idx):
                stroke_pos.append(len(items))
                items.append((KIND_STROKE, paint_index(st.paint), CAPS.get(st.linecap, 0), pi))
                colors.append(_arr(st.color).astype(f32, copy=False))
                stroke_w.append(_arr(st.width).astype(f32).reshape(()) * f32(s))
                idx_all.extend(idx)
                counts.append(len(idx))
                for first, count, is_open in spans:
                    if is_open and count > 0:
                        flag_at.append((n_seg + first, LINE_START_CAP))
                        flag_at.append((n_seg + first + count - 1, LINE_END_CAP))
                n_seg += len(idx)
        base += pts.shape[0]

    n_items = len(items)
    if pts_all:
        pts = np.concatenate(pts_all, 0) * f32(s) + np.array([tx, ty], f32)
    else:
        pts = np.zeros((0, 2), f32)
    if idx_all:
        idx = np.array(idx_all, np.int64)
        gathered = pts[np.maximum(idx, 0)]
        straight = (idx[:, 1] < 0)[:, None]
        p0, p3 = gathered[:, 0], gathered[:, 3]
        p1 = np.where(straight, p0 + (p3 - p0) / f32(3), gathered[:, 1])
        p2 = np.where(straight, p0 + (p3 - p0) * f32(2.0 / 3.0), gathered[:, 2])
        cubics = np.stack([p0, p1, p2, p3], 1).reshape(-1, 8)
    else:
        cubics = np.zeros((0, 8), f32)
    seg_flags = np.zeros(n_seg, np.int32)
    for at, bit in flag_at:
        seg_flags[at] |= bit
    widths = np.zeros(n_items, f32)
    if stroke_w:
        widths[np.array(stroke_pos)] = np.array(stroke_w, f32)
    return {
        "cubics": cubics,
        "seg_item": np.repeat(np.arange(n_items, dtype=np.int32), counts),
        "seg_flags": seg_flags,
        "items": np.array(items, np.int32).reshape(n_items, 4),
        "item_color": np.clip(np.stack(colors), f32(0), f32(1)) if colors else np.zeros((0, 4), f32),
        "item_width": widths,
        "paints": np.array(paints, np.float32).reshape(len(paints), PAINT_STRIDE),
        "item_path": np.array([it[3] for it in items], np.int64),
    }


def _has_strokes(scene: Scene) -> bool:
    return any(p.stroke is not None and float(_arr(p.stroke.width)) > 0 for p in scene.paths)


def _stroke_stage() -> bool:
    """Strokes expanded by the shader stage in the fused forward (stroke_expand.shader_stage)."""
    from . import stroke_expand

    return stroke_expand.shader_stage()


def _pack_for_forward(scene: Scene, w: int, h: int, defer: bool = False,
                      markers: list[Marker] | None = None) -> dict[str, np.ndarray]:
    """``pack_arrays``, with stroke items expanded into fill outlines as ``pack.pack`` does.

    Why here: ``stroke_expand`` is written once over an array namespace, so the same expansion
    runs on these numpy buffers (float32) without importing torch; the values are pack's up to
    float32 rounding, so the pixels match ``render``'s (tests/test_raster_stroke_twin.py).
    ``defer``: the outlines are left to the shader stage (``expand_packed(..., defer=True)``).
    ``markers``: the layer markers of a flattened scene (``layer_items.flatten``), inserted as items.
    """
    packed = pack_arrays(scene, w, h)
    if markers:
        packed = insert_markers(packed, markers)
    if not _has_strokes(scene):
        return packed
    from . import stroke_expand

    if not stroke_expand.enabled():
        return packed
    return stroke_expand.expand_packed(packed, scene, viewbox_transform(scene, w, h)[0], defer=defer)


def check_size(width: int, height: int) -> tuple[int, int]:
    """The canvas size as ints; RenderError unless both are positive integers (at most 16384²)."""
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError) as exc:
        raise RenderError(f"width and height must be integers, got {width!r} x {height!r}") from exc
    if w != width or h != height or w <= 0 or h <= 0 or w * h > 16384 * 16384:
        raise RenderError(f"canvas size must be positive integers (at most 16384²), got {width} x {height}")
    return w, h


def background_rgba(background: Any) -> np.ndarray | None:
    """A colour name / hex / CSS string or an RGB(A) sequence in [0, 1] → float32 RGBA (as
    ``render.parse_background`` reads it)."""
    if background is None:
        return None
    return np.clip(np.array(background_values(background), np.float32), np.float32(0), np.float32(1))


def background_values(background: Any) -> list[float]:
    """The four RGBA components of a background (not clamped), checked: the one reading of a
    background colour for the numpy forward and the torch render."""
    if isinstance(background, str):
        from PIL import ImageColor

        try:
            rgba = ImageColor.getcolor(background.strip(), "RGBA")
        except ValueError as exc:
            raise RenderError(f"unknown background colour {background!r}") from exc
        vals = [v / 255.0 for v in rgba]
    else:
        try:
            vals = [float(v) for v in np.asarray(_arr(background), np.float64).reshape(-1)]
        except (TypeError, ValueError) as exc:
            raise RenderError(
                f"background must be a colour string or an RGB(A) tuple, got {background!r}") from exc
    if len(vals) == 3:
        vals.append(1.0)
    if len(vals) != 4 or not all(np.isfinite(vals)):
        raise RenderError(f"background must have 3 or 4 finite components, got {background!r}")
    return vals


def _unpremultiply(img: np.ndarray) -> np.ndarray:
    """``render._unpremultiply`` in place of ``torch.where``: the same float32 divisions.

    One channel at a time over flat pixels: numpy runs an [H, W, 3] view's innermost loop 3
    elements long, which made this 8x slower than the four long loops here (15 ms of a 256 px
    frame; ``tools/bench_render_cli.py``). Alpha <= 0 divides by 1 and is then set to 0.
    """
    src = img.reshape(-1, 4)
    a = src[:, 3]
    off = ~(a > 0)
    safe = np.where(off, np.float32(1), a)
    out = np.empty_like(img)
    dst = out.reshape(-1, 4)
    for c in range(3):
        ch = dst[:, c]
        np.divide(src[:, c], safe, out=ch)
        ch[off] = 0
        np.clip(ch, 0, 1, out=ch)
    dst[:, 3] = a
    return out


def warn_loop_budget(exc: Exception) -> None:
    """Why a frame ran on the numpy twin instead of the shaders (once per message)."""
    import warnings

    warnings.warn(f"{exc}; this frame is drawn by the numpy twin instead", RuntimeWarning, stacklevel=3)


def _premult(scene: Scene, w: int, h: int, backend: str, markers: list[Marker] | None = None) -> np.ndarray:
    """The premultiplied float32 image of ``scene``'s paths in one pass of the stages (with the
    layer ``markers`` of a flattened scene: its layers too, by the fine stage's blend stack)."""
    fused = backend == "shader"  # the GLRasterizer's fused forward, stroke stage included
    packed = _pack_for_forward(scene, w, h, defer=fused and _stroke_stage(), markers=markers)
    if packed["items"].shape[0] == 0:
        return np.zeros((h, w, 4), np.float32)
    be = get_backend(backend)
    args = (packed["cubics"], packed["seg_flags"], packed["seg_item"], packed["items"],
            packed["item_color"], packed["item_width"], packed["paints"])
    if fused:
        try:
            premult, _frame = be.forward(*args, w, h, strokes=packed.get("strokes"),
                                         stroke_item=packed.get("stroke_item"), for_backward=False)
            del _frame
        except LoopBudgetError as exc:
            warn_loop_budget(exc)
            return _premult(scene, w, h, "reference", markers)
    else:
        cub, flags, seg_item, items, col, wid, paints = args
        tess = be.tessellate(cub, flags, w, h)
        binned = be.binning(tess["lines"], tess["line_seg"], tess["line_flags"], seg_item, items,
                            wid, w, h)
        premult = be.fine(binned, tess["lines"], tess["line_flags"], items, col, wid, paints, w, h)
    return np.ascontiguousarray(premult, dtype=np.float32)


def premult_array(scene: Scene, w: int, h: int, backend: str) -> np.ndarray:
    """The premultiplied float32 [h, w, 4] image of a whole scene (layers and images too).

    Layers: on the shader backend (``LAYER_STACK``) one pass with the fine stage's blend stack
    where ``layer_items.flatten`` takes the scene (no raster images, nesting within
    LAYER_DEPTH_MAX); else, and on the reference backend, ``composite.py``'s passes."""
    if needs_compositor(scene):
        flat = flatten(scene) if LAYER_STACK and backend == "shader" else None
        if flat is not None:
            return _premult(flat[0], w, h, backend, flat[1])

        def draw(paths: list) -> np.ndarray:
            return _premult(Scene(scene.canvas, paths), w, h, backend)

        def tile(sub: Scene, tw: int, th: int) -> np.ndarray:
            return premult_array(sub, tw, th, backend)

        return np.asarray(composite(scene, w, h, draw, NumpyOps(np.float32), tile))
    return _premult(scene, w, h, backend)


def render_array(scene: Scene, width: int, height: int, *, background: Any = None,
                 backend: str = "shader") -> np.ndarray:
    """``svgshade.render`` forward only, as a float32 numpy [H, W, 4] (straight RGBA, or
    composited over ``background``); equal pixel for pixel, and no torch import."""
    w, h = check_size(width, height)
    check_backend(backend, error=RenderError)
    bg = background_rgba(background)
    return _finish(premult_array(scene, w, h, backend), bg)


def _finish(premult: np.ndarray, bg: np.ndarray | None) -> np.ndarray:
    """Straight RGBA of a premultiplied image, or RGBA over ``bg`` (opaque: alpha is 1)."""
    if bg is None:
        return _unpremultiply(premult)
    a = premult[..., 3:4]
    out_a = a + (1 - a) * bg[3]
    out_rgb = premult[..., :3] + (1 - a) * bg[:3] * bg[3]
    if float(bg[3]) >= 1.0:
        return np.concatenate([np.clip(out_rgb, 0, 1), np.ones_like(out_a)], axis=-1)
    return _unpremultiply(np.concatenate([out_rgb, out_a], axis=-1))


def to_uint8(img: np.ndarray, opaque: bool) -> np.ndarray:
    """The 8-bit PNG pixels of a [0, 1] image (RGB only when ``opaque``), rounded half up."""
    arr = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(arr[..., :3]) if opaque else arr


def render_uint8(scene: Scene, width: int, height: int, *, background: Any = None,
                 backend: str = "shader") -> np.ndarray:
    """``to_uint8(render_array(...), opaque)``, value for value, without the float image: the
    pixels ``svgshade render`` writes (RGB when ``background`` is opaque, else RGBA).

    Why: numpy runs an [H, W, 4] image's channel slices with 3- or 4-long inner loops, and the
    float intermediates of un-premultiplying and rounding were ~15 ms of a 256 px file's ~50 ms
    in the CLI. Here every channel is one flat strided loop of the same float32 operations
    (``tests/test_render_cli_speed.py`` checks the equality with and without backgrounds).
    """
    w, h = check_size(width, height)
    check_backend(backend, error=RenderError)
    bg = background_rgba(background)
    opaque = bg is not None and float(bg[3]) >= 1.0
    premult = premult_array(scene, w, h, backend)
    if premult.dtype != np.float32 or premult.shape != (h, w, 4):
        return to_uint8(_finish(premult, bg), opaque)
    src = np.ascontiguousarray(premult).reshape(-1, 4)
    n = src.shape[0]
    a = src[:, 3]
    rgb = [src[:, c] for c in range(3)]
    if bg is not None:  # the same float32 operations, in the same order, as _finish
        one_minus_a = 1 - a
        rgb = [rgb[c] + (one_minus_a * bg[c]) * bg[3] for c in range(3)]
        a = a + one_minus_a * bg[3]
    out = np.empty((n, 3 if opaque else 4), np.uint8)
    tmp = np.empty(n, np.float32)
    off = None if opaque else ~(a > 0)
    safe = None if opaque else np.where(off, np.float32(1), a)
    for c in range(3):
        if opaque:
            np.clip(rgb[c], 0, 1, out=tmp)
        else:
            np.divide(rgb[c], safe, out=tmp)
            tmp[off] = 0
            np.clip(tmp, 0, 1, out=tmp)
        _quantize(tmp, out[:, c])
    if not opaque:
        np.copyto(tmp, a)
        _quantize(tmp, out[:, 3])
    return out.reshape(h, w, out.shape[1])


def _quantize(x: np.ndarray, dst: np.ndarray) -> None:
    """``to_uint8``'s rounding of one channel, in place in ``x``, written to ``dst``."""
    x *= np.float32(255)
    x += np.float32(0.5)
    np.clip(x, 0, 255, out=x)
    dst[...] = x
