"""pydiffvg's shapes and shape groups: plain holders whose tensors an optimizer updates.

Conventions (diffvg's): ``stroke_width`` is half the stroke's width (the distance from the
centreline), strokes have round caps and joins; a Path's ``num_control_points[i]`` is 0 (line),
1 (quadratic) or 2 (cubic) for segment i, and ``points`` lists the first point, then per segment
its control points and end point (a closed path's last segment ends on ``points[0]``);
``stroke_width`` of a Path may hold one width per point.
"""

from __future__ import annotations

import torch

from ..errors import InputError


class Circle:
    def __init__(
        self,
        radius: torch.Tensor,
        center: torch.Tensor,
        stroke_width: torch.Tensor | None = None,
        id: str = "",
    ) -> None:  # noqa: A002
        self.radius = radius
        self.center = center
        self.stroke_width = torch.tensor(1.0) if stroke_width is None else stroke_width
        self.id = id


class Ellipse:
    def __init__(
        self,
        radius: torch.Tensor,
        center: torch.Tensor,
        stroke_width: torch.Tensor | None = None,
        id: str = "",
    ) -> None:  # noqa: A002
        self.radius = radius
        self.center = center
        self.stroke_width = torch.tensor(1.0) if stroke_width is None else stroke_width
        self.id = id


class Path:
    def __init__(
        self,
        num_control_points: torch.Tensor,
        points: torch.Tensor,
        is_closed: bool,
        stroke_width: torch.Tensor | None = None,
        id: str = "",  # noqa: A002
        use_distance_approx: bool = False,
    ) -> None:
        self.num_control_points = num_control_points
        self.points = points
        self.is_closed = is_closed
        self.stroke_width = torch.tensor(1.0) if stroke_width is None else stroke_width
        self.id = id
        self.use_distance_approx = use_distance_approx


class Polygon:
    def __init__(
        self, points: torch.Tensor, is_closed: bool, stroke_width: torch.Tensor | None = None, id: str = ""
    ) -> None:  # noqa: A002
        self.points = points
        self.is_closed = is_closed
        self.stroke_width = torch.tensor(1.0) if stroke_width is None else stroke_width
        self.id = id


class Rect:
    def __init__(
        self, p_min: torch.Tensor, p_max: torch.Tensor, stroke_width: torch.Tensor | None = None, id: str = ""
    ) -> None:  # noqa: A002
        self.p_min = p_min
        self.p_max = p_max
        self.stroke_width = torch.tensor(1.0) if stroke_width is None else stroke_width
        self.id = id


class ShapeGroup:
    """Shapes filled together (one winding count over all of them) and stroked each with its width.

    ``use_even_odd_rule`` defaults to True, as in diffvg. ``shape_to_canvas`` is a 3x3 affine.
    """

    def __init__(
        self,
        shape_ids: torch.Tensor,
        fill_color,
        use_even_odd_rule: bool = True,
        stroke_color=None,
        shape_to_canvas: torch.Tensor | None = None,
        id: str = "",
    ) -> None:  # noqa: A002
        self.shape_ids = shape_ids
        self.fill_color = fill_color
        self.use_even_odd_rule = use_even_odd_rule
        self.stroke_color = stroke_color
        self.shape_to_canvas = torch.eye(3) if shape_to_canvas is None else shape_to_canvas
        self.id = id


def from_svg_path(
    path_str: str, shape_to_canvas: torch.Tensor | None = None, force_close: bool = False
) -> list[Path]:
    """Paths (one per subpath, all segments cubic) of an SVG ``d`` string, through svgshade's
    strict parser; ``shape_to_canvas`` is applied to the points, as diffvg does."""
    from ..errors import SvgParseError
    from ..svg.shapes import parse_path_data

    try:
        subpaths = parse_path_data(path_str)
    except SvgParseError as exc:
        raise InputError(str(exc)) from exc
    m = torch.eye(3) if shape_to_canvas is None else shape_to_canvas.detach().to(torch.float64).cpu()
    out: list[Path] = []
    for pts_np, closed in subpaths:
        pts = torch.as_tensor(pts_np, dtype=torch.float64)
        if not closed and pts.shape[0] >= 4 and torch.allclose(pts[0], pts[-1], atol=1e-5):
            pts, closed = pts[:-1], True
        elif not closed and force_close and pts.shape[0] >= 4:
            a, b = pts[-1], pts[0]
            pts = torch.cat([pts, torch.stack([a + (b - a) / 3, a + (b - a) * 2 / 3])])
            closed = True
        n_seg = pts.shape[0] // 3
        if n_seg == 0:
            continue
        hom = torch.cat([pts, torch.ones(pts.shape[0], 1, dtype=pts.dtype)], 1) @ m.to(pts.dtype).T
        pts = (hom[:, :2] / hom[:, 2:3]).to(torch.float32).contiguous()
        out.append(Path(torch.full((n_seg,), 2, dtype=torch.int32), pts, closed))
    return out
