"""The Scene: the plain data every stage of svgshade passes to the next.

A Scene is an ordered list of filled (and optionally stroked) paths made of cubic Bézier
segments. Control points live in torch tensors so that the rasterizer's autograd reaches them.
Coordinates are the SVG's user units (the coordinate system of the root ``viewBox``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # torch is imported where a tensor is made: a render-only load stays torch-free
    import torch

FillRule = Literal["nonzero", "evenodd"]
LineCap = Literal["butt", "round", "square"]
LineJoin = Literal["miter", "miter-clip", "round", "bevel", "arcs"]  # arcs: drawn as miter


@dataclass
class GradientStop:
    offset: float
    color: tuple[float, float, float, float]  # straight RGBA in [0, 1]


@dataclass
class Gradient:
    """A linear or radial gradient paint, already resolved to user space.

    ``transform`` is the affine (a, b, c, d, e, f), SVG order, mapping gradient coordinates to
    the root user space (gradientTransform, objectBoundingBox and element transforms composed).
    Linear: ``coords = (x1, y1, x2, y2)``; radial: ``coords = (cx, cy, r, fx, fy)``.
    Gradients render forward only: they carry no gradients.
    """

    kind: Literal["linear", "radial"]
    coords: tuple[float, ...]
    stops: list[GradientStop]
    spread: Literal["pad", "reflect", "repeat"] = "pad"
    transform: tuple[float, float, float, float, float, float] = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    id: str | None = None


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
class ImageLayer:
    """A raster ``<image>`` (drawn by svgshade/raster/image_layer.py).

    ``transform`` (a, b, c, d, e, f) maps image pixel coordinates (0..W, 0..H) to root user
    space; ``index`` is its place in the paint order: it is drawn after ``paths[:index]``.
    Forward only: no gradients.
    """

    pixels: Any  # numpy uint8 [H, W, 4], straight RGBA
    transform: tuple[float, float, float, float, float, float]
    opacity: float = 1.0
    index: int = 0
    id: str | None = None
    rendering: str = "auto"  # image-rendering: auto / optimizeQuality / optimizeSpeed / pixelated ...
    clip: tuple[float, float, float, float] | None = None  # the viewport rect (x, y, w, h) in image pixels


@dataclass
class Scene:
    canvas: Canvas
    paths: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # unsupported features skipped on load
    images: list[ImageLayer] = field(default_factory=list)  # raster <image>s

    def clone(self) -> Scene:
        """A deep copy whose tensors are detached leaf copies (for a fresh optimization)."""
        memo: dict[int, object] = {}
        out = copy.copy(self)
        out.canvas = copy.deepcopy(self.canvas, memo)
        out.paths = []
        for p in self.paths:
            q = copy.copy(p)
            q.points = p.points.detach().clone()
            q.fill = None if p.fill is None else p.fill.detach().clone()
            q.attrs = dict(p.attrs)
            if p.stroke is not None:
                q.stroke = copy.copy(p.stroke)
                q.stroke.color = p.stroke.color.detach().clone()
                q.stroke.width = p.stroke.width.detach().clone()
            out.paths.append(q)
        out.warnings = list(self.warnings)
        out.images = list(self.images)
        return out

    def parameters(self, *, points: bool = True, colors: bool = True) -> list[torch.Tensor]:
        """The tensors an optimizer would update, in path order."""
        out: list[torch.Tensor] = []
        for p in self.paths:
            if points:
                out.append(p.points)
            if colors and p.fill is not None:
                out.append(p.fill)
            if colors and p.stroke is not None:
                out.append(p.stroke.color)
        return out
