"""The drop-in's packer builds its segment table in numpy (``convert._segment_rows``): against a
per-segment loop written out here, on closed and open fills, open and closed strokes and the
variable-width pieces, through ``to_packed`` itself."""

from __future__ import annotations

import numpy as np
import torch

from svgshade import pydiffvg
from svgshade.pydiffvg import convert


def _loop_rows(runs):
    rows_out, items, flags = [], [], []
    for b, rows, n, closed, stroke, item in runs:
        for j in range(n):
            rows_out.append([b + 3 * j, b + 3 * j + 1, b + 3 * j + 2, b + (3 * j + 3) % rows])
            items.append(item)
            is_open = stroke and not closed
            flags.append((1 if is_open and j == 0 else 0) | (2 if is_open and j == n - 1 else 0))
        if not stroke and not closed:
            rows_out.append([b + 3 * n, -1, -1, b])
            items.append(item)
            flags.append(0)
    return np.array(rows_out).reshape(-1, 4), np.array(items), np.array(flags)


def test_segment_rows_match_a_per_segment_loop():
    runs = [(0, 12, 4, 1, 0, 0), (12, 7, 2, 0, 0, 1), (12, 7, 2, 0, 1, 2), (19, 9, 3, 1, 1, 3),
            (40, 4, 1, 0, 1, 4), (44, 4, 1, 0, 1, 5), (0, 12, 4, 1, 1, 6)]
    seg, item, flags = convert._segment_rows(runs)
    ref = _loop_rows(runs)
    np.testing.assert_array_equal(seg, ref[0])
    np.testing.assert_array_equal(item, ref[1])
    np.testing.assert_array_equal(flags, ref[2])
    assert (seg[:, 1] < 0).sum() == 1 and set(flags.tolist()) == {0, 1, 2, 3}
    empty = convert._segment_rows([])
    assert empty[0].shape == (0, 4) and empty[1].shape == (0,)


def test_to_packed_segments_of_mixed_shapes():
    """Open fill + stroke of one path, a closed stroked circle, a variable-width open path."""
    pts = torch.tensor([[10.0, 10], [20, 5], [30, 15], [40, 10], [45, 20], [50, 30], [40, 40]])
    opened = pydiffvg.Path(torch.tensor([2, 2]), pts, False, stroke_width=torch.tensor(1.5))
    circle = pydiffvg.Circle(torch.tensor(8.0), torch.tensor([30.0, 30.0]))
    thick = pydiffvg.Path(torch.tensor([0, 0]), torch.tensor([[5.0, 50], [25, 55], [45, 50]]), False,
                          stroke_width=torch.tensor([1.0, 2.0, 3.0]))
    groups = [
        pydiffvg.ShapeGroup(torch.tensor([0]), torch.tensor([0.1, 0.2, 0.3, 0.5]),
                            stroke_color=torch.tensor([0.9, 0.1, 0.1, 1.0])),
        pydiffvg.ShapeGroup(torch.tensor([1]), None, stroke_color=torch.tensor([0.0, 0.0, 1.0, 1.0])),
        pydiffvg.ShapeGroup(torch.tensor([2]), None, stroke_color=torch.tensor([0.0, 1.0, 0.0, 0.7])),
    ]
    packed, _ = convert.to_packed(64, 64, 64.0, 64.0, [opened, circle, thick], groups)
    kinds = packed["items"][:, 0].tolist()
    pieces = 2 * convert.THICKNESS_PIECES
    assert kinds == [1, 2, 2] + [2] * pieces  # ShapeGroup fills even-odd by default, as diffvg
    item = packed["seg_item"].numpy()
    flags = packed["seg_flags"].numpy()
    # the open fill: 2 cubics and its straight closing segment (handles at 1/3, 2/3 of the chord)
    cub = packed["cubics"].detach().reshape(-1, 4, 2)
    fill = np.nonzero(item == 0)[0]
    assert len(fill) == 3 and not flags[fill].any()
    np.testing.assert_allclose(cub[fill[2], 0].numpy(), pts[6].numpy())
    np.testing.assert_allclose(cub[fill[2], 3].numpy(), pts[0].numpy())
    np.testing.assert_allclose(cub[fill[2], 1].numpy(), (pts[6] + (pts[0] - pts[6]) / 3).numpy(), rtol=1e-6)
    # its open stroke: caps at both ends; the circle's closed stroke: none, and it wraps to row 0
    np.testing.assert_array_equal(flags[item == 1], [1, 2])
    circ = np.nonzero(item == 2)[0]
    assert len(circ) == 4 and not flags[circ].any()
    np.testing.assert_allclose(cub[circ[3], 3].numpy(), cub[circ[0], 0].numpy())
    # each variable-width piece: one capped cubic
    for k in range(3, 3 + pieces):
        np.testing.assert_array_equal(flags[item == k], [3])


def test_render_batch_of_spilling_strokes_matches_apply():
    """Scenes whose strokes leave the canvas are rendered one by one, each with its coverage from
    the same pass: output and gradients as ``RenderFunction.apply`` per scene."""
    from svgshade.errors import RenderError
    from svgshade.raster import batch, gl

    try:
        gl.context()
    except RenderError:
        import pytest

        pytest.skip("no OpenGL 4.3 context (EGL) here")
    torch.manual_seed(3)
    scenes = []
    for k in range(2):
        pts = (torch.rand(4, 2) * 60 - 6).requires_grad_(True)  # past the edges of 48 x 48
        path = pydiffvg.Path(torch.tensor([2]), pts, False, stroke_width=torch.tensor(2.0 + k))
        grp = pydiffvg.ShapeGroup(torch.tensor([0]), None,
                                  stroke_color=torch.tensor([0.3, 0.6 * k, 0.9, 0.5 + 0.2 * k]))
        scenes.append((path, grp))
    args = [pydiffvg.RenderFunction.serialize_scene(48, 48, [p], [g]) for p, g in scenes]
    assert not batch._fits(convert.to_packed(48, 48, 48.0, 48.0, [scenes[0][0]], [scenes[0][1]])[0], 48, 48)
    target = torch.rand(2, 48, 48, 4, generator=torch.Generator().manual_seed(0))
    out = pydiffvg.render_batch(48, 48, args)
    ((out - target) ** 2).sum().backward()
    batched = [p.points.grad.clone() for p, _ in scenes]
    for b, (p, _) in enumerate(scenes):
        p.points.grad = None
        one = pydiffvg.RenderFunction.apply(48, 48, 2, 2, 0, None, *args[b])
        np.testing.assert_allclose(out[b].detach().numpy(), one.detach().numpy(), atol=1e-6)
        ((one - target[b]) ** 2).sum().backward()
        assert batched[b].abs().sum() > 1e-3
        np.testing.assert_allclose(batched[b].numpy(), p.points.grad.numpy(), rtol=1e-4, atol=1e-4)
