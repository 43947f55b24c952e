"""The Scene: the plain data every stage of svgshade passes to the next.

A Scene is an ordered list of filled (and optionally stroked) paths made of cubic Bézier
segments. Control points live in torch tensors so that the rasterizer's autograd reaches them.
Coordinates are the SVG's user units (the coordinate system of the root ``viewBox``).

``Scene.layers`` marks the groups that must be composited as a unit (group opacity over
overlapping children, masks, blend modes, isolation) as intervals over ``paths``; a Scene
without layers is the flat list it always was (``svgshade/raster/composite.py`` draws layers).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # torch is imported where a tensor is made: a render-only load stays torch-free
    import torch

FillRule = Literal["nonzero", "evenodd"]
LineCap = Literal["butt", "round", "square"]
LineJoin = Literal["miter", "miter-clip", "round", "bevel", "arcs"]  # arcs: drawn as miter
BlendMode = Literal["normal", "multiply", "screen", "overlay", "darken", "lighten", "color-dodge",
                    "color-burn", "hard-light", "soft-light", "difference", "exclusion", "hue",
                    "saturation", "color", "luminosity"]
BLEND_MODES: tuple[str, ...] = ("normal", "multiply", "screen", "overlay", "darken", "lighten",
                                "color-dodge", "color-burn", "hard-light", "soft-light", "difference",
                                "exclusion", "hue", "saturation", "color", "luminosity")
Affine = tuple[float, float, float, float, float, float]


@dataclass
class GradientStop:
    offset: Any  # float, or a 0-d tensor (then differentiable)
    color: Any  # straight RGBA in [0, 1]: a 4-tuple, or a [4] tensor (then differentiable)


@dataclass
class Gradient:
    """A linear or radial gradient paint, already resolved to user space.

    ``transform`` is the affine (a, b, c, d, e, f), SVG order, mapping gradient coordinates to
    the root user space (gradientTransform, objectBoundingBox and element transforms composed).
    Linear: ``coords = (x1, y1, x2, y2)``; radial: ``coords = (cx, cy, r, fx, fy[, fr])``.

    Differentiable: ``coords`` (a 1-D tensor or a tuple of 0-d tensors), each stop's ``offset``
    (0-d tensor) and ``color`` ([4] tensor) and ``transform`` ([6] tensor) may be torch tensors;
    ``render`` then carries gradients to them (``requires_grad_`` makes them leaf tensors,
    ``Scene.parameters(paints=True)`` lists them). Floats render exactly as before.
    """

    kind: Literal["linear", "radial"]
    coords: Any  # tuple of floats / 0-d tensors, or a 1-D tensor
    stops: list[GradientStop]
    spread: Literal["pad", "reflect", "repeat"] = "pad"
    transform: Any = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)  # a 6-tuple or a [6] tensor
    id: str | None = None

    def tensors(self) -> list[torch.Tensor]:
        """The tensor fields (coords, transform, stop offsets and colours), in that order."""
        out: list[Any] = []
        for v in (self.coords, self.transform):
            if hasattr(v, "detach"):
                out.append(v)
            elif isinstance(v, tuple | list):
                out.extend(x for x in v if hasattr(x, "detach"))
        for st in self.stops:
            out.extend(v for v in (st.offset, st.color) if hasattr(v, "detach"))
        return out

    def as_floats(self) -> Gradient:
        """This Gradient with every field as plain floats (self when it holds no tensors): what
        writers and float code (SVG output, colour statistics) read."""
        if not self.has_tensors():
            return self

        def fl(v: Any) -> tuple[float, ...]:
            return tuple(float(x) for x in (v.detach().reshape(-1) if hasattr(v, "detach") else v))

        stops = [GradientStop(float(st.offset.detach()) if hasattr(st.offset, "detach") else float(st.offset),
                              fl(st.color)) for st in self.stops]  # type: ignore[arg-type]
        return dataclasses.replace(self, coords=fl(self.coords), stops=stops, transform=fl(self.transform))

    def has_tensors(self) -> bool:
        """Whether any field is a tensor (then pack builds a differentiable record)."""
        return bool(self.tensors())

    def requires_grad_(self, transform: bool = False, dtype: Any = None) -> Gradient:
        """Make coords, stop offsets and colours (and ``transform`` if asked) leaf tensors that
        require grad, in place; returns self. Why: a loaded SVG's gradients hold floats."""
        import torch

        dt = dtype or torch.float32

        def leaf(v: Any, shape: tuple[int, ...]) -> torch.Tensor:
            if hasattr(v, "detach"):
                t = v.detach().to(dt).reshape(shape).clone()
            else:
                t = torch.tensor([float(x) for x in v] if shape else float(v), dtype=dt).reshape(shape)
            return t.requires_grad_()

        self.coords = leaf(self.coords if hasattr(self.coords, "detach") else [float(x) for x in self.coords],
                           (len(self.coords),))
        if transform:
            self.transform = leaf(self.transform if hasattr(self.transform, "detach")
                                  else [float(x) for x in self.transform], (6,))
        for st in self.stops:
            st.offset = leaf(st.offset, ())
            st.color = leaf(st.color if hasattr(st.color, "detach") else [float(x) for x in st.color], (4,))
        return self


@dataclass
class Stroke:
    color: torch.Tensor  # [4] straight RGBA in [0, 1]
    width: torch.Tensor  # scalar, user units
    linecap: LineCap = "butt"
    linejoin: LineJoin = "miter"
    miterlimit: float = 4.0
    paint: Gradient | None = None
    dasharray: tuple[float, ...] | None = None  # user units, validated (no negatives, sum > 0)
    dashoffset: float = 0.0  # user units


@dataclass
class Path:
    """One SVG path: subpaths of cubic segments sharing one fill and one stroke.

    ``points`` holds every control point of every subpath, in order. A subpath with ``n``
    segments uses ``3n`` points when closed (segment j is points 3j..3j+3, the last one wrapping
    to the subpath's first point) and ``3n + 1`` when open. Fills close open subpaths with a
    straight line, as SVG does; strokes leave them open.
    """

    points: torch.Tensor  # [K, 2] float32
    segments: list[int]  # segments per subpath
    closed: list[bool]  # per subpath
    fill: torch.Tensor | None = None  # [4] straight RGBA, None for fill="none"
    fill_rule: FillRule = "nonzero"
    fill_paint: Gradient | None = None  # overrides ``fill`` when rendering
    stroke: Stroke | None = None
    id: str | None = None
    attrs: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.segments) != len(self.closed):
            raise ValueError("segments and closed must have one entry per subpath")
        expected = sum(3 * n + (0 if c else 1) for n, c in zip(self.segments, self.closed, strict=True))
        if self.points.ndim != 2 or self.points.shape[1] != 2 or self.points.shape[0] != expected:
            raise ValueError(
                f"points must have shape [{expected}, 2] for segments {self.segments}, "
                f"got {tuple(self.points.shape)}"
            )

    def subpath_offsets(self) -> list[int]:
        """Index of each subpath's first point in ``points``."""
        offsets, at = [], 0
        for n, c in zip(self.segments, self.closed, strict=True):
            offsets.append(at)
            at += 3 * n + (0 if c else 1)
        return offsets

    def cubic_index(self, close_open: bool) -> tuple[torch.Tensor, list[tuple[int, int, bool]]]:
        """Indices into ``points`` of each segment's four control points, shape [S, 4].

        With ``close_open`` (fills) an open subpath gets one more segment, a straight line back to
        its start, encoded with index -1 for its two handles (the packer turns those into the
        exact 1/3 and 2/3 points). Also returns per subpath (first segment, segment count, open).
        """
        rows: list[list[int]] = []
        spans: list[tuple[int, int, bool]] = []
        for off, n, c in zip(self.subpath_offsets(), self.segments, self.closed, strict=True):
            count = 3 * n + (0 if c else 1)
            first = len(rows)
            for j in range(n):
                rows.append([off + 3 * j, off + 3 * j + 1, off + 3 * j + 2, off + (3 * j + 3) % count])
            if not c and close_open:
                rows.append([off + 3 * n, -1, -1, off])
            spans.append((first, len(rows) - first, not c))
        import torch

        idx = torch.tensor(rows, dtype=torch.long).reshape(-1, 4)
        return idx, spans


@dataclass
class Canvas:
    width: float  # output size in CSS px the SVG asks for
    height: float
    view_box: tuple[float, float, float, float]  # (min_x, min_y, width, height), user units


@dataclass
class PatternTile:
    """One ``<pattern>`` tile as vector content (paths, layers, images, like a Scene's) in tile
    space: the tile is (0, 0)–``size``, and a tile unit is as long as a root user unit along
    each axis of the pattern (resvg's tile scale), so that the drawer renders it once into a
    pixmap at device resolution (``round(size · view scale)`` pixels) and repeats that.

    ``shape`` is the painted shape in root user space (white fills, or a white stroke): the
    repeats are seen through its exact coverage (an alpha mask), so a pattern paint is one
    self-contained ``ImageLayer`` that survives ``flatten_layers``; ``bounds`` (x0, y0, x1, y1,
    root user space) holds where that shape can be, and the repeats are drawn only there.
    """

    paths: list[Path] = field(default_factory=list)
    layers: list[Layer] = field(default_factory=list)
    images: list[ImageLayer] = field(default_factory=list)
    size: tuple[float, float] = (1.0, 1.0)
    bounds: tuple[float, float, float, float] | None = None
    shape: list[Path] = field(default_factory=list)


@dataclass
class ImageLayer:
    """A raster ``<image>``, or a ``<pattern>`` tile repeated (drawn by svgshade/raster/image_layer.py).

    ``transform`` (a, b, c, d, e, f) maps image pixel coordinates (0..W, 0..H) to root user
    space (for a ``tile``: tile units, whose pixels are made at draw time); ``index`` is its
    place in the paint order: it is drawn after ``paths[:index]``. Forward only: no gradients.
    """

    pixels: Any  # numpy uint8 [H, W, 4], straight RGBA (None for a tile)
    transform: tuple[float, float, float, float, float, float]
    opacity: float = 1.0
    index: int = 0
    id: str | None = None
    rendering: str = "auto"  # image-rendering: auto / optimizeQuality / optimizeSpeed / pixelated ...
    clip: tuple[float, float, float, float] | None = None  # the viewport rect (x, y, w, h) in image pixels
    tile: PatternTile | None = None  # a pattern tile: rendered at draw time, repeated (SpreadMode::Repeat)


@dataclass
class Mask:
    """An SVG ``<mask>`` as drawn: its content (paths, layers, images, like a Scene's, in root
    user space), how it becomes coverage (``kind``: luminance or alpha) and its region.

    ``region`` is the mask rectangle (x, y, w, h) after maskUnits, in the space that
    ``transform`` maps to root user space (the referencing element's user space); None: no
    region clip. ``mask`` is the mask's own mask (SVG lets a ``<mask>`` be masked).
    """

    paths: list[Path] = field(default_factory=list)
    layers: list[Layer] = field(default_factory=list)
    images: list[ImageLayer] = field(default_factory=list)
    kind: Literal["luminance", "alpha"] = "luminance"
    region: tuple[float, float, float, float] | None = None
    transform: Affine = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    mask: Mask | None = None
    id: str | None = None


@dataclass
class Layer:
    """A group composited as a unit: ``paths[start:stop]`` and ``images[image_start:image_stop]``
    are drawn into their own transparent buffer, masked, faded by ``opacity`` and blended onto
    what lies below with ``blend``.

    Layers nest as intervals and are listed outer before inner (pre-order), so two layers over
    the same range are told apart by their order. Every layer is an isolated group (SVG: opacity,
    mask and blend isolate; ``isolate`` marks one made by ``isolation: isolate`` alone).
    ``opacity`` is a float or a 0-d tensor (then it can be optimized).
    """

    start: int
    stop: int
    image_start: int = 0
    image_stop: int = 0
    opacity: Any = 1.0
    blend: BlendMode = "normal"
    isolate: bool = False
    mask: Mask | None = None
    id: str | None = None


def _clone_gradient(g: Gradient | None, memo: dict[int, Any]) -> Gradient | None:
    """A copy with detached tensors (one copy per Gradient, so shared paints stay shared);
    a Gradient of floats is returned as it is."""
    if g is None or not g.has_tensors():
        return g
    if id(g) not in memo:
        q = copy.copy(g)
        q.coords = _clone_seq(g.coords)
        q.transform = _clone_seq(g.transform)
        q.stops = [GradientStop(_clone_value(st.offset), _clone_seq(st.color)) for st in g.stops]
        memo[id(g)] = q
    return memo[id(g)]


def _clone_seq(v: Any) -> Any:
    if hasattr(v, "detach"):
        return v.detach().clone()
    return tuple(_clone_value(x) for x in v)


def _clone_path(p: Path, memo: dict[int, Any] | None = None) -> Path:
    memo = {} if memo is None else memo
    q = copy.copy(p)
    q.points = p.points.detach().clone()
    q.fill = None if p.fill is None else p.fill.detach().clone()
    q.fill_paint = _clone_gradient(p.fill_paint, memo)
    q.attrs = dict(p.attrs)
    if p.stroke is not None:
        q.stroke = copy.copy(p.stroke)
        q.stroke.color = p.stroke.color.detach().clone()
        q.stroke.width = p.stroke.width.detach().clone()
        q.stroke.paint = _clone_gradient(p.stroke.paint, memo)
    return q


def _clone_value(v: Any) -> Any:
    return v.detach().clone() if hasattr(v, "detach") else v


def _clone_mask(m: Mask | None) -> Mask | None:
    if m is None:
        return None
    out = copy.copy(m)
    out.paths = [_clone_path(p) for p in m.paths]
    out.layers = [_clone_layer(la) for la in m.layers]
    out.images = list(m.images)
    out.mask = _clone_mask(m.mask)
    return out


def _clone_layer(la: Layer) -> Layer:
    out = copy.copy(la)
    out.opacity = _clone_value(la.opacity)
    out.mask = _clone_mask(la.mask)
    return out


def _scale_alpha(c: Any, k: Any) -> Any:
    """``c`` (RGBA) with its alpha times ``k``, as the same kind of array (autograd kept)."""
    if hasattr(c, "detach"):
        import torch

        return torch.cat([c[:3], c[3:4] * k])
    import numpy as np

    return np.concatenate([c[:3], c[3:4] * np.float32(float(k))]).astype(c.dtype)


@dataclass
class Scene:
    canvas: Canvas
    paths: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # unsupported features skipped on load
    images: list[ImageLayer] = field(default_factory=list)  # raster <image>s, in paint order
    layers: list[Layer] = field(default_factory=list)  # groups composited as a unit (pre-order)

    def clone(self) -> Scene:
        """A deep copy whose tensors are detached leaf copies (for a fresh optimization)."""
        memo: dict[int, object] = {}
        out = copy.copy(self)
        out.canvas = copy.deepcopy(self.canvas, memo)
        grads: dict[int, Any] = {}
        out.paths = [_clone_path(p, grads) for p in self.paths]
        out.warnings = list(self.warnings)
        out.images = list(self.images)
        out.layers = [_clone_layer(la) for la in self.layers]
        return out

    def flatten_layers(self) -> Scene:
        """This Scene without layers: each layer's opacity folded into the alpha of the paths
        (and images) in it, masks and blend modes dropped.

        Why: stages that reorder or add paths (alignment, repair) need a flat list; this is the
        approximation the loader made before layers existed (exact where nothing overlaps).
        Returns ``self`` when there are no layers; otherwise a shallow copy whose changed paths
        are new Path objects (tensors shared, autograd kept).
        """
        if not self.layers:
            return self
        k_path: list[Any] = [1.0] * len(self.paths)
        k_image: list[Any] = [1.0] * len(self.images)
        for la in self.layers:
            op = la.opacity
            if not hasattr(op, "detach") and float(op) == 1.0:
                continue
            for i in range(max(la.start, 0), min(la.stop, len(self.paths))):
                k_path[i] = k_path[i] * op
            for i in range(max(la.image_start, 0), min(la.image_stop, len(self.images))):
                k_image[i] = k_image[i] * op
        out = copy.copy(self)
        out.layers = []
        out.paths = []
        for p, k in zip(self.paths, k_path, strict=True):
            if not hasattr(k, "detach") and k == 1.0:
                out.paths.append(p)
                continue
            q = copy.copy(p)
            if p.fill is not None:
                q.fill = _scale_alpha(p.fill, k)
            if p.stroke is not None:
                q.stroke = copy.copy(p.stroke)
                q.stroke.color = _scale_alpha(p.stroke.color, k)
            out.paths.append(q)
        out.images = []
        for im, k in zip(self.images, k_image, strict=True):
            if not hasattr(k, "detach") and k == 1.0:
                out.images.append(im)
            else:
                out.images.append(dataclasses.replace(im, opacity=im.opacity * float(k)))
        return out

    def parameters(self, *, points: bool = True, colors: bool = True, paints: bool = False
                   ) -> list[torch.Tensor]:
        """The tensors an optimizer would update, in path order; with ``paints`` also the tensor
        fields of the gradient paints (``Gradient.tensors``, each shared Gradient once; call
        ``Gradient.requires_grad_`` first to turn a loaded SVG's floats into tensors)."""
        out: list[torch.Tensor] = []
        seen: set[int] = set()  # ids of the paint tensors listed
        for p in self.paths:
            if points:
                out.append(p.points)
            if colors and p.fill is not None:
                out.append(p.fill)
            if colors and p.stroke is not None:
                out.append(p.stroke.color)
            if paints:
                for g in (p.fill_paint, p.stroke.paint if p.stroke is not None else None):
                    for t in g.tensors() if g is not None else []:
                        if id(t) not in seen:  # a Gradient (or tensor) shared by paths: once
                            seen.add(id(t))
                            out.append(t)
        return out

    def gradients(self) -> list[Gradient]:
        """The gradient paints of the paths (fills then strokes, each shared Gradient once)."""
        out: list[Gradient] = []
        for p in self.paths:
            for g in (p.fill_paint, p.stroke.paint if p.stroke is not None else None):
                if g is not None and all(g is not h for h in out):
                    out.append(g)
        return out
