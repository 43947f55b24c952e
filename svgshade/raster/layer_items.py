"""Layers as items: a Scene's layer tree flattened into begin / end markers between its paths,
so that the fine stage composites every layer in one pass with its blend stack.

Why: ``composite.py`` draws each run of paths between layer boundaries as a pass of its own and
blends the images on the host; the stack (``fine.comp``, twin ``fine.py``) does the same per tile
in the shader, Vello's BeginClip / EndClip way (docs/rendering.md, "Layers in the shaders").

The marker order mirrors ``composite.Compositor`` exactly (its arithmetic is the reference):
a layer is ``BEGIN_LAYER, content, [mask], END_LAYER(opacity, blend)``; a mask is
``BEGIN_MASK, its content, [BEGIN_MASK, region rectangle, END_MASK(alpha)], [its own mask],
END_MASK(kind)``. The value of a mask is linear in its premultiplied content, so multiplying
the region and the mask's own mask into the content first equals composite's product of
values. The backward goes through the same markers (twin ``backward.py``, ``backward.comp``
BW_LAYERS). Raster images (``<image>``, patterns) are not items: a scene that holds any stays on
``composite.py``, as do deeper nestings than LAYER_DEPTH_MAX.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..scene import Mask, Path, Scene
from .composite import LayerNode, layer_tree, region_path
from .contract import (
    BLEND_CODES,
    KIND_BEGIN_LAYER,
    KIND_BEGIN_MASK,
    KIND_END_LAYER,
    KIND_END_MASK,
    LAYER_DEPTH_MAX,
    MASK_ALPHA,
    MASK_LUMINANCE,
)


@dataclass
class Marker:
    """A marker drawn before ``paths[at]`` of the flattened path list."""

    at: int
    kind: int
    code: int = 0  # blend code (END_LAYER) or mask kind (END_MASK)
    opacity: Any = 1.0  # a float or the layer's 0-d opacity tensor (render's gradients reach it)


class _Unsupported(Exception):
    pass


class _Flat:
    def __init__(self) -> None:
        self.paths: list[Path] = []
        self.markers: list[Marker] = []
        self.depth = self.max_depth = 0

    def begin(self, kind: int) -> None:
        self.markers.append(Marker(len(self.paths), kind))
        self.depth += 1
        self.max_depth = max(self.max_depth, self.depth)
        if self.depth > LAYER_DEPTH_MAX:
            raise _Unsupported

    def end(self, kind: int, code: int = 0, opacity: Any = 1.0) -> None:
        self.markers.append(Marker(len(self.paths), kind, code, opacity))
        self.depth -= 1

    def group(self, paths: list[Path], node: LayerNode) -> None:
        p = node.start
        for kid in node.kids:
            self.paths.extend(paths[p:kid.start])
            self.layer(paths, kid)
            p = kid.stop
        self.paths.extend(paths[p:node.stop])

    def layer(self, paths: list[Path], node: LayerNode) -> None:
        la = node.layer
        assert la is not None
        if node.start == node.stop:  # composite draws nothing for it either
            return
        self.begin(KIND_BEGIN_LAYER)
        self.group(paths, node)
        if la.mask is not None:
            self.mask(la.mask)
        self.end(KIND_END_LAYER, BLEND_CODES[la.blend], la.opacity)

    def mask(self, m: Mask) -> None:
        if m.images:
            raise _Unsupported
        self.begin(KIND_BEGIN_MASK)
        self.group(m.paths, layer_tree(m.layers, len(m.paths), len(m.images)))
        if m.region is not None:
            self.begin(KIND_BEGIN_MASK)
            rect = region_path(m.region, m.transform)
            if rect is not None:
                self.paths.append(rect)
            self.end(KIND_END_MASK, MASK_ALPHA)
        if m.mask is not None:
            self.mask(m.mask)
        self.end(KIND_END_MASK, MASK_ALPHA if m.kind == "alpha" else MASK_LUMINANCE)


def flatten(scene: Scene) -> tuple[Scene, list[Marker]] | None:
    """(the Scene of every drawn path in draw order, the markers between them), or None where the
    blend stack cannot draw the scene (raster images, malformed nesting, too deep)."""
    if scene.images:
        return None
    fl = _Flat()
    try:
        fl.group(scene.paths, layer_tree(scene.layers, len(scene.paths), 0))
    except (_Unsupported, ValueError):
        return None
    return Scene(scene.canvas, fl.paths), fl.markers


def insert_markers(packed: dict[str, np.ndarray], markers: list[Marker]) -> dict[str, np.ndarray]:
    """pack_arrays' buffers with the marker items inserted in draw order (each before the first
    item of the path it precedes); segments keep their items (seg_item renumbered)."""
    if not markers:
        return packed
    item_path = np.asarray(packed["item_path"], np.int64)
    at = np.searchsorted(item_path, [m.at for m in markers], side="left")
    n = len(markers)
    rows = np.array([(m.kind, -1, m.code, m.at) for m in markers], np.int32).reshape(n, 4)
    color = np.zeros((n, 4), np.float32)
    color[:, 0] = [_float(m.opacity) for m in markers]
    out = dict(packed)
    out["items"] = np.insert(np.asarray(packed["items"], np.int32).reshape(-1, 4), at, rows, axis=0)
    out["item_color"] = np.insert(np.asarray(packed["item_color"], np.float32).reshape(-1, 4), at, color,
                                  axis=0)
    out["item_width"] = np.insert(np.asarray(packed["item_width"], np.float32), at, np.float32(0))
    out["item_path"] = np.insert(item_path, at, rows[:, 3])
    seg_item = np.asarray(packed["seg_item"], np.int64)
    out["seg_item"] = (seg_item + np.searchsorted(at, seg_item, side="right")).astype(np.int32)
    return out


def insert_markers_torch(packed: dict[str, Any], markers: list[Marker]) -> dict[str, Any]:
    """:func:`insert_markers` on ``pack.pack``'s torch buffers: the markers' item_color rows
    hold the layers' opacities (tensors keep autograd, so dL/d(item_color[:, 0]) of an
    END_LAYER reaches ``Layer.opacity``)."""
    import torch

    if not markers:
        return packed
    host = {k: packed[k].detach().cpu().numpy() for k in ("items", "item_path", "seg_item")}
    host.update(item_color=np.zeros((host["items"].shape[0], 4), np.float32),
                item_width=np.zeros(host["items"].shape[0], np.float32))
    out = insert_markers(host, markers)
    n_old, n = host["items"].shape[0], len(markers)
    at = np.searchsorted(host["item_path"], [m.at for m in markers], side="left")
    old_pos = np.arange(n_old) + np.searchsorted(at, np.arange(n_old), side="right")
    new_pos = at + np.arange(n)
    color, width = packed["item_color"], packed["item_width"]
    dt, dev = color.dtype, color.device
    ops = [m.opacity.to(dt).reshape(()) if isinstance(m.opacity, torch.Tensor)
           else torch.tensor(float(m.opacity), dtype=dt, device=dev) for m in markers]
    mrows = torch.stack([torch.stack([o, *(torch.zeros((), dtype=dt, device=dev),) * 3]) for o in ops])
    n_new = n_old + n
    oi, mi = torch.from_numpy(old_pos).to(dev), torch.from_numpy(new_pos).to(dev)
    res = dict(packed)
    res["item_color"] = torch.zeros((n_new, 4), dtype=dt, device=dev).index_put((oi,), color).index_put(
        (mi,), mrows)
    res["item_width"] = torch.zeros(n_new, dtype=width.dtype, device=dev).index_put((oi,), width)
    res["items"] = torch.from_numpy(out["items"])
    res["item_path"] = torch.from_numpy(out["item_path"])
    res["seg_item"] = torch.from_numpy(out["seg_item"])
    return res


def _float(v: Any) -> float:
    return float(v.detach()) if hasattr(v, "detach") else float(v)


def stack_depth(items: np.ndarray) -> int:
    """The most markers open at once in an item list (0: no layers)."""
    kind = np.asarray(items, np.int64).reshape(-1, 4)[:, 0]
    step = np.where((kind == KIND_BEGIN_LAYER) | (kind == KIND_BEGIN_MASK), 1,
                    np.where((kind == KIND_END_LAYER) | (kind == KIND_END_MASK), -1, 0))
    return int(np.cumsum(step).max(initial=0))


def stack_slots(items: np.ndarray) -> int:
    """The stack depth the shaders compile for (their LAYER_DEPTH / BW_LAYERS): the most markers
    open at once rounded up to 2^k - 1 (1, 3, 7), so that a few variants cover every scene."""
    return (1 << stack_depth(items).bit_length()) - 1


def is_marker(kind: Any) -> Any:
    """Whether item kinds are layer markers (elementwise)."""
    return (np.asarray(kind) >= KIND_BEGIN_LAYER) & (np.asarray(kind) <= KIND_END_MASK)


def layer_tile_lists(items: np.ndarray, bbox: np.ndarray, tile_offset: np.ndarray, n_pt: int,
                     tiles_x: int, tiles_y: int) -> tuple[np.ndarray, np.ndarray]:
    """``gl_frame.tile_item_lists`` with the markers: per canvas tile, (item, path-tile) pairs in
    draw order, a marker as (item, -1).

    A marker pair is listed in every tile of its layer's box: the union of the layer's content
    boxes (not its mask's), within every enclosing marker's box; a mask's markers take the box
    of the layer they mask. Elsewhere the layer would draw nothing (blending a transparent
    buffer is the identity), so both markers and everything between them are left out there,
    the mask's content included (drawn outside its layer it would land in the wrong buffer).
    """
    items = np.asarray(items, np.int64).reshape(-1, 4)
    bbox = np.asarray(bbox, np.int64).reshape(-1, 4)
    n_items = items.shape[0]
    kind = items[:, 0]
    empty = np.array([tiles_x, tiles_y, 0, 0], np.int64)
    box = np.tile(empty, (n_items, 1))  # each marker's box (BEGIN and END alike)
    parent = np.full(n_items, -1, np.int64)  # innermost open BEGIN of every item
    stack: list[int] = []
    for k in range(n_items):
        kd = int(kind[k])
        if stack:
            parent[k] = stack[-1]
        if kd in (KIND_BEGIN_LAYER, KIND_BEGIN_MASK):
            if kd == KIND_BEGIN_MASK and stack:
                box[k] = box[stack[-1]]  # the masked layer's content is complete here
            stack.append(k)
        elif kd in (KIND_END_LAYER, KIND_END_MASK):
            b = stack.pop()
            box[k] = box[b]
            up = stack[-1] if stack else -1
            if kd == KIND_END_LAYER and up >= 0 and kind[up] == KIND_BEGIN_LAYER:
                box[up] = _union(box[up], box[b])  # (inside a mask's content: not its layer's box)
        elif stack and kind[stack[-1]] == KIND_BEGIN_LAYER:
            if bbox[k, 2] > bbox[k, 0] and bbox[k, 3] > bbox[k, 1]:
                box[stack[-1]] = _union(box[stack[-1]], bbox[k])
    # Clip every marker's box to its enclosing markers' (outer first: parents precede).
    marker = is_marker(kind)
    for k in np.nonzero(marker)[0]:
        k = int(k)
        if kind[k] in (KIND_BEGIN_LAYER, KIND_BEGIN_MASK) and parent[k] >= 0:
            box[k] = _intersect(box[k], box[parent[k]])
        elif kind[k] in (KIND_END_LAYER, KIND_END_MASK):
            box[k] = box[parent[k]]  # the BEGIN it closes
    # Path-tile pairs, kept inside their innermost marker's box.
    w = (bbox[:, 2] - bbox[:, 0]).astype(np.int64)
    n = w * (bbox[:, 3] - bbox[:, 1])
    item_of = np.repeat(np.arange(n_items, dtype=np.int64), n)
    local = np.arange(n_pt, dtype=np.int64) - np.asarray(tile_offset, np.int64)[item_of]
    wi = np.maximum(w[item_of], 1)
    tyy = bbox[item_of, 1] + local // wi
    txx = bbox[item_of, 0] + local % wi
    par = parent[item_of]
    pb = box[np.maximum(par, 0)]
    keep = (par < 0) | ((txx >= pb[:, 0]) & (txx < pb[:, 2]) & (tyy >= pb[:, 1]) & (tyy < pb[:, 3]))
    pt_ids = np.nonzero(keep)[0]
    tile = (tyy * tiles_x + txx)[pt_ids]
    m_item, m_tile = [], []
    for k in np.nonzero(marker)[0]:
        x0, y0, x1, y1 = (int(v) for v in box[k])
        if x1 <= x0 or y1 <= y0:
            continue
        ys, xs = np.mgrid[y0:y1, x0:x1]
        m_tile.append((ys * tiles_x + xs).ravel())
        m_item.append(np.full(m_tile[-1].shape, k, np.int64))
    all_item = np.concatenate([item_of[pt_ids], *m_item])
    all_pt = np.concatenate([pt_ids, *(np.full(t.shape, -1, np.int64) for t in m_tile)])
    all_tile = np.concatenate([tile, *m_tile])
    order = np.lexsort((all_item, all_tile))
    pairs = np.empty((len(order), 2), np.int32)
    pairs[:, 0] = all_item[order]
    pairs[:, 1] = all_pt[order]
    ntiles = tiles_x * tiles_y
    start = np.zeros(ntiles + 1, np.int32)
    np.cumsum(np.bincount(all_tile, minlength=ntiles), out=start[1:])
    return start, pairs


def _union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])], np.int64)


def _intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])], np.int64)


__all__ = ["Marker", "flatten", "insert_markers", "insert_markers_torch", "is_marker", "layer_tile_lists",
           "stack_depth", "stack_slots"]
