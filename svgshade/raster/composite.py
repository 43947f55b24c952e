"""Layers drawn: group opacity, masks, the 16 blend modes and raster images, composited over
the premultiplied images of runs of paths.

One job: walk ``scene.layers`` (intervals over ``scene.paths`` and ``scene.images``), ask the
caller's ``draw(paths)`` for the premultiplied image of each run of paths between layer
boundaries, and composite. ``render`` (torch, differentiable: gradients reach the runs' points,
a layer's opacity tensor, a mask's own paths) and ``render_array`` (numpy, no torch import) both
call :func:`composite`; the arithmetic is written once over a tiny array namespace (``Ops``).

Every layer is an isolated group (SVG: opacity < 1, a mask, a blend mode or ``isolation:
isolate`` isolate), so a layer's content is drawn into a transparent buffer of its own, and its
blend mode mixes it with the content its parent layer (or the root) has drawn so far: the
nearest isolated ancestor's backdrop, as W3C Compositing 1 defines it. Masks follow resvg:
luminance is ``0.2125 R + 0.7154 G + 0.0721 B`` of the premultiplied (sRGB) mask content, i.e.
the straight colour's luminance times its alpha; alpha masks use alpha. The mask region and
the mask's own mask multiply the coverage.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..scene import ImageLayer, Layer, Mask, Path, Scene
from .blend import LUMA, NumpyOps, TorchOps, blend, mask_value, over

__all__ = ["LUMA", "NumpyOps", "TorchOps", "blend", "mask_value", "over", "composite", "Compositor",
           "layer_tree", "needs_compositor", "region_path"]


# -- the layer walk ----------------------------------------------------------------------------
Draw = Callable[[list[Path]], Any]
DrawImage = Callable[[ImageLayer], Any]


@dataclass
class LayerNode:
    layer: Layer | None
    start: int
    stop: int
    image_start: int
    image_stop: int
    kids: list[LayerNode] = field(default_factory=list)


def layer_tree(layers: Sequence[Layer], n_paths: int, n_images: int) -> LayerNode:
    """The layer intervals as a tree; layers are listed outer before inner."""
    root = LayerNode(None, 0, n_paths, 0, n_images)
    stack = [root]
    for la in layers:
        node = LayerNode(la, la.start, la.stop, la.image_start, la.image_stop)
        while len(stack) > 1 and not _inside(node, stack[-1]):
            stack.pop()
        if not _inside(node, stack[-1]):
            raise ValueError(f"layer [{la.start}, {la.stop}) does not nest in its parent")
        stack[-1].kids.append(node)
        stack.append(node)
    return root


def _inside(a: LayerNode, b: LayerNode) -> bool:
    return (b.start <= a.start <= a.stop <= b.stop
            and b.image_start <= a.image_start <= a.image_stop <= b.image_stop)


@dataclass
class _Content:
    paths: list[Path]
    images: list[ImageLayer]
    root: LayerNode


class Compositor:
    """Draws a Scene's layers with the caller's run renderer. ``draw_image`` may be None (then
    raster images are skipped, as before there was a raster layer)."""

    def __init__(self, scene: Scene, width: int, height: int, draw: Draw, ops: Any,
                 draw_image: DrawImage | None = None) -> None:
        self.scene, self.w, self.h = scene, width, height
        self.draw, self.o, self.draw_image = draw, ops, draw_image

    def run(self) -> Any:
        s = self.scene
        return self._content(_Content(s.paths, s.images, layer_tree(s.layers, len(s.paths), len(s.images))))

    def _content(self, c: _Content) -> Any:
        return self._group(c, c.root)

    def _group(self, c: _Content, node: LayerNode) -> Any:
        buf = None
        p, j = node.start, node.image_start
        for kid in node.kids:
            buf = self._flat(c, buf, p, kid.start, j, kid.image_start)
            assert kid.layer is not None
            buf = self._layer(c, kid, buf)
            p, j = kid.stop, kid.image_stop
        buf = self._flat(c, buf, p, node.stop, j, node.image_stop)
        return self.o.zeros(self.h, self.w) if buf is None else buf

    def _layer(self, c: _Content, node: LayerNode, below: Any) -> Any:
        la = node.layer
        assert la is not None
        if node.start == node.stop and node.image_start == node.image_stop:
            return below
        content = self._group(c, node)
        if la.mask is not None:
            content = content * self._mask(la.mask)
        op = la.opacity
        if hasattr(op, "detach") or float(op) != 1.0:
            content = content * self.o.scalar(op)
        if below is None:
            below = self.o.zeros(self.h, self.w)
        return blend(self.o, content, below, la.blend)

    def _mask(self, m: Mask) -> Any:
        """The [H, W, 1] coverage of a mask: its content's luminance or alpha, times the region
        and the mask's own mask."""
        sub = _Content(m.paths, m.images, layer_tree(m.layers, len(m.paths), len(m.images)))
        value = mask_value(self._content(sub), m.kind)
        if m.region is not None:
            value = value * self._region(m.region, m.transform)
        if m.mask is not None:
            value = value * self._mask(m.mask)
        return value

    def _region(self, rect: tuple[float, float, float, float], affine: tuple[float, ...]) -> Any:
        """Coverage [H, W, 1] of the rectangle (x, y, w, h) under ``affine``, by the rasterizer."""
        path = region_path(rect, affine)
        if path is None:
            return self.o.zeros(self.h, self.w)[..., 3:4]
        path.points, path.fill = self.o.asarray(path.points), self.o.asarray(path.fill)
        return self.draw([path])[..., 3:4]

    def _flat(self, c: _Content, buf: Any, p0: int, p1: int, j0: int, j1: int) -> Any:
        """Paths p0..p1 and the images j0..j1 between them, in paint order, over ``buf``."""
        for j in range(j0, j1):
            im = c.images[j]
            k = min(max(int(im.index), p0), p1)
            buf = self._run(c, buf, p0, k)
            p0 = k
            if self.draw_image is not None:
                top = self.draw_image(im)
                if im.tile is not None:  # a pattern paint: seen through its shape's coverage
                    top = top * self._mask(Mask(paths=im.tile.shape, kind="alpha"))
                buf = top if buf is None else over(top, buf)
        return self._run(c, buf, p0, p1)

    def _run(self, c: _Content, buf: Any, p0: int, p1: int) -> Any:
        if p1 <= p0:
            return buf
        top = self.draw(c.paths[p0:p1])
        return top if buf is None else over(top, buf)


def needs_compositor(scene: Scene) -> bool:
    """Whether ``scene`` has something the single-pass render cannot draw (layers, or raster
    images when a raster layer is available); if not, the renders take today's single pass."""
    return bool(scene.layers) or (bool(scene.images) and image_drawer() is not None)


def image_drawer() -> Callable[..., np.ndarray] | None:
    """``svgshade.raster.image_layer.draw_image`` where that module exists, else None."""
    try:
        from .image_layer import draw_image  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return None
    return draw_image  # type: ignore[no-any-return, unused-ignore]


def composite(scene: Scene, width: int, height: int, draw: Draw, ops: Any,
              render_tile: Callable[[Scene, int, int], np.ndarray] | None = None) -> Any:
    """The premultiplied [H, W, 4] image of ``scene`` with its layers and raster images;
    ``draw(paths)`` renders a run of paths (a sub-list of a Scene's or a mask's paths), and
    ``render_tile(scene, w, h)`` a pattern tile's content, forward only (numpy premultiplied;
    needed where the scene has pattern paints)."""
    from .pack import viewbox_transform

    fn = image_drawer()
    draw_image: DrawImage | None = None
    if fn is not None and (scene.images or _mask_images(scene.layers)):
        view = viewbox_transform(scene, width, height)

        def draw_image(layer: ImageLayer) -> Any:
            return ops.asarray(fn(layer, width, height, view, render_tile))

    return Compositor(scene, width, height, draw, ops, draw_image).run()


def _mask_images(layers: Sequence[Layer]) -> bool:
    for la in layers:
        m = la.mask
        while m is not None:
            if m.images or _mask_images(m.layers):
                return True
            m = m.mask
    return False


def region_path(rect: tuple[float, float, float, float], affine: tuple[float, ...]) -> Path | None:
    """The mask rectangle (x, y, w, h) under ``affine`` as an opaque white fill (None: empty):
    the compositor draws it as the mask's region, the blend stack (``layer_items``) emits it."""
    x, y, w, h = (float(v) for v in rect)
    if not (w > 0 and h > 0):
        return None
    a, b, c, d, e, f = (float(v) for v in affine)
    corners = np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], np.float64)
    pts = corners @ np.array([[a, b], [c, d]]) + np.array([e, f])
    cubic = []
    for i in range(4):
        p0, p3 = pts[i], pts[(i + 1) % 4]
        cubic += [p0, p0 + (p3 - p0) / 3, p0 + (p3 - p0) * (2 / 3)]
    return Path(points=np.array(cubic, np.float32), segments=[4], closed=[True],
                fill=np.array([1.0, 1.0, 1.0, 1.0], np.float32))
