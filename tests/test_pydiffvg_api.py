"""svgshade.pydiffvg against closed forms, finite differences and svgshade's own Scene renders."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from svgshade import InputError
from svgshade import pydiffvg as pd
from svgshade.raster.render import render as ss_render
from svgshade.scene import Canvas, Path, Scene, Stroke

pytestmark = pytest.mark.usefixtures("glr", "one_thread")
W = 64


def _render(shapes, groups, w=W, h=W, bg=None, **kw):
    args = pd.RenderFunction.serialize_scene(w, h, shapes, groups, **kw)
    return pd.RenderFunction.apply(w, h, 2, 2, 0, bg, *args)


def _circle(r=20.0, c=(32.0, 32.0), color=(0.2, 0.6, 0.3, 1.0)):
    sh = pd.Circle(radius=torch.tensor(r), center=torch.tensor(list(c)))
    return [sh], [pd.ShapeGroup(shape_ids=torch.tensor([0]), fill_color=torch.tensor(list(color)))]


def test_opaque_circle_area_and_colour_convention():
    shapes, groups = _circle()
    img = _render(shapes, groups)
    assert img.shape == (W, W, 4)
    area = float(img[..., 3].sum())
    assert abs(area - math.pi * 400) < 0.01 * math.pi * 400
    # opaque paint: rgb = colour × covered fraction (diffvg averages straight per-sample colours)
    a = img[..., 3:4]
    edge = (a > 0.1) & (a < 0.9)
    assert edge.sum() > 20
    ratio = img[..., :3] / a.clamp_min(1e-6)
    np.testing.assert_allclose(
        ratio[edge[..., 0]].numpy(), np.tile([0.2, 0.6, 0.3], (int(edge.sum()), 1)), atol=2e-3
    )


def test_translucent_convention_rgb_is_colour_times_coverage():
    shapes, groups = _circle(color=(0.8, 0.4, 0.2, 0.5))
    groups[0].fill_color.requires_grad_(True)
    img = _render(shapes, groups)
    a = img[..., 3]
    inside = a > 0.49
    np.testing.assert_allclose(float(a[inside].max()), 0.5, atol=1e-3)
    # rgb is the straight colour where fully covered (not premultiplied by the paint's alpha) ...
    np.testing.assert_allclose(img[..., :3][a > 0.499].mean(0).detach().numpy(), [0.8, 0.4, 0.2], atol=2e-3)
    # ... and colour × coverage at the edges, while alpha is 0.5 × coverage
    edge = (a > 0.05) & (a < 0.45)
    np.testing.assert_allclose((img[..., 0][edge] / a[edge]).detach().numpy(), 0.8 / 0.5, rtol=5e-3)
    # the gradient of the rgb wrt the paint alpha vanishes, as in diffvg
    img[..., :3].sum().backward()
    assert abs(float(groups[0].fill_color.grad[3])) < 1e-3 * float(groups[0].fill_color.grad[0])


def _fd_check(make, params, eps=0.05, rtol=0.06):
    # a smooth target: a random one sums many opposite-signed edge terms, and small totals then
    # drown in the finite difference's own curvature error
    ys, xs = torch.meshgrid(torch.linspace(0, 1, W), torch.linspace(0, 1, W), indexing="ij")
    target = torch.stack([xs, ys, 0.5 * (xs + ys), torch.full_like(xs, 0.8)], -1)

    def loss():
        shapes, groups = make()
        return ((_render(shapes, groups) - target) ** 2).sum()

    for p in params:
        p.grad = None
    loss().backward()
    scale = max(float(p.grad.abs().max()) for p in params)
    for p in params:
        g = p.grad.detach().clone().reshape(-1)
        for k in range(g.numel()):
            with torch.no_grad():
                p.view(-1)[k] += eps
                lp = float(loss())
                p.view(-1)[k] -= 2 * eps
                lm = float(loss())
                p.view(-1)[k] += eps
            fd = (lp - lm) / (2 * eps)
            assert abs(g[k] - fd) <= rtol * max(abs(fd), 0.05 * scale), (p, k, float(g[k]), fd)


def _premult(scene):
    img = ss_render(scene, W, W)
    return torch.cat([img[..., :3] * img[..., 3:], img[..., 3:]], -1)


def _cubic_ellipse(c, r):
    k = 4.0 * (math.sqrt(2.0) - 1.0) / 3.0
    unit = torch.tensor(
        [
            [1, 0],
            [1, k],
            [k, 1],
            [0, 1],
            [-k, 1],
            [-1, k],
            [-1, 0],
            [-1, -k],
            [-k, -1],
            [0, -1],
            [k, -1],
            [1, -k],
        ],
        dtype=torch.float32,
    )
    return c + r * unit


def test_circle_radius_gradient_matches_finite_differences():
    r = torch.tensor(17.3, requires_grad=True)
    c = torch.tensor([30.2, 33.7])
    _fd_check(
        lambda: ([pd.Circle(r, c)], [pd.ShapeGroup(torch.tensor([0]), torch.tensor([0.9, 0.2, 0.1, 1.0]))]),
        [r],
        eps=0.02,
    )


def test_shape_parameter_gradients_equal_the_rasterizers_on_their_cubics():
    """Circle / ellipse / rect parameters and shape_to_canvas reach the control points through torch:
    their gradients equal those of svgshade's own render of the same cubics (built by hand here)."""
    target = torch.rand(W, W, 4, generator=torch.Generator().manual_seed(3))
    col = torch.tensor([0.9, 0.2, 0.1, 1.0])
    col2 = torch.tensor([0.1, 0.9, 0.2, 1.0])  # opaque: then diffvg's convention is the premultiplied image

    def leaves():
        return (
            torch.tensor(11.3, requires_grad=True),
            torch.tensor([20.2, 23.7], requires_grad=True),
            torch.tensor([9.2, 6.4], requires_grad=True),
            torch.tensor([40.1, 40.3], requires_grad=True),
            torch.tensor([30.3, 6.6], requires_grad=True),
            torch.tensor([58.2, 30.4], requires_grad=True),
            torch.tensor([1.5, -2.25], requires_grad=True),
        )

    r, c, er, ec, lo, hi, t = leaves()
    m = torch.cat([torch.cat([torch.eye(2), t[:, None]], 1), torch.tensor([[0.0, 0.0, 1.0]])], 0)
    shapes = [pd.Circle(r, c), pd.Ellipse(er, ec), pd.Rect(lo, hi)]
    groups = [
        pd.ShapeGroup(torch.tensor([0]), col, shape_to_canvas=m),
        pd.ShapeGroup(torch.tensor([1]), col * 0.5 + 0.5),
        pd.ShapeGroup(torch.tensor([2]), col2),
    ]
    ((_render(shapes, groups) - target) ** 2).sum().backward()
    got = [p.grad.clone() for p in (r, c, er, ec, lo, hi, t)]
    r2, c2, er2, ec2, lo2, hi2, t2 = leaves()

    def rect(lo, hi):
        pts = [lo, torch.stack([hi[0], lo[1]]), hi, torch.stack([lo[0], hi[1]])]
        out = []
        for a, b in zip(pts, pts[1:] + pts[:1], strict=True):
            out += [a, a + (b - a) / 3, a + (b - a) * 2 / 3]
        return torch.stack(out)

    sc = Scene(
        Canvas(W, W, (0, 0, W, W)),
        [
            Path(_cubic_ellipse(c2 + t2, r2), [4], [True], fill=col, fill_rule="evenodd"),
            Path(_cubic_ellipse(ec2, er2), [4], [True], fill=col * 0.5 + 0.5, fill_rule="evenodd"),
            Path(rect(lo2, hi2), [4], [True], fill=col2, fill_rule="evenodd"),
        ],
    )
    ((_premult(sc) - target) ** 2).sum().backward()
    for g, p in zip(got, (r2, c2, er2, ec2, lo2, hi2, t2), strict=True):
        np.testing.assert_allclose(g.numpy(), p.grad.numpy(), rtol=1e-3, atol=1e-3)
    assert float(got[-1].abs().sum()) > 1.0  # the translation got a gradient at all


def test_shape_to_canvas_moves_the_shape():
    m = torch.tensor([[1.0, 0.0, 3.5], [0.0, 1.0, -2.25], [0.0, 0.0, 1.0]])
    moved = _render(
        [pd.Circle(torch.tensor(15.0), torch.tensor([30.0, 34.0]))],
        [pd.ShapeGroup(torch.tensor([0]), torch.tensor([0.9, 0.2, 0.1, 1.0]), shape_to_canvas=m)],
    )
    ref_shapes, ref_groups = _circle(15.0, (33.5, 31.75), (0.9, 0.2, 0.1, 1.0))
    np.testing.assert_allclose(moved.numpy(), _render(ref_shapes, ref_groups).numpy(), atol=2e-3)


def test_path_segment_kinds_match_exact_cubics():
    # a closed path with a line, a quadratic and a cubic segment; the same shape as cubics in a Scene
    p = torch.tensor(
        [[10.0, 10.0], [50.0, 12.0], [60.0, 40.0], [40.0, 55.0], [30.0, 60.0], [20.0, 55.0], [12.0, 30.0]]
    )
    # segments: line 0→1, quadratic (1, 2)→3, cubic (3, 4, 5)→6, line 6→0
    ncp = torch.tensor([0, 1, 2, 0])
    path = pd.Path(ncp, p, is_closed=True)
    img = _render([path], [pd.ShapeGroup(torch.tensor([0]), torch.tensor([0.3, 0.4, 0.5, 1.0]))])

    def line(a, b):
        return [a, a + (b - a) / 3, a + (b - a) * 2 / 3]

    q0, q, q1 = p[1], p[2], p[3]
    cub = torch.stack(
        [
            *line(p[0], p[1]),
            q0,
            q0 + 2 / 3 * (q - q0),
            q1 + 2 / 3 * (q - q1),
            p[3],
            p[4],
            p[5],
            *line(p[6], p[0]),
        ]
    )
    sc = Scene(
        Canvas(W, W, (0, 0, W, W)),
        [Path(cub, [4], [True], fill=torch.tensor([0.3, 0.4, 0.5, 1.0]), fill_rule="evenodd")],
    )
    ref = ss_render(sc, W, W)
    np.testing.assert_allclose(
        img.numpy(), torch.cat([ref[..., :3] * ref[..., 3:], ref[..., 3:]], -1).numpy(), atol=1e-4
    )
    with pytest.raises(InputError, match="needs 8 points"):
        _render(
            [pd.Path(torch.tensor([0, 1, 2, 1]), p, True)], [pd.ShapeGroup(torch.tensor([0]), torch.ones(4))]
        )


def test_open_stroke_is_round_capped_with_width_twice_stroke_width():
    pts = torch.tensor([[16.0, 32.0], [48.0, 32.0]])
    poly = pd.Polygon(pts, is_closed=False, stroke_width=torch.tensor(4.0))
    img = _render([poly], [pd.ShapeGroup(torch.tensor([0]), None, stroke_color=torch.tensor([1.0, 0, 0, 1]))])
    # a 32 x 8 capsule: rectangle plus a disc of radius 4
    expect = 32 * 8 + math.pi * 16
    assert abs(float(img[..., 3].sum()) - expect) < 0.03 * expect


def test_per_point_stroke_width_matches_scalar_and_gets_gradients():
    pts = torch.tensor([[10.0, 40.0], [25.0, 10.0], [40.0, 60.0], [54.0, 30.0]])
    ncp = torch.tensor([2])
    col = torch.tensor([0.2, 0.3, 0.9, 1.0])
    scalar = _render(
        [pd.Path(ncp, pts, False, stroke_width=torch.tensor(3.0))],
        [pd.ShapeGroup(torch.tensor([0]), None, stroke_color=col)],
    )
    thick = torch.full((4,), 3.0, requires_grad=True)
    per_point = _render(
        [pd.Path(ncp, pts, False, stroke_width=thick)],
        [pd.ShapeGroup(torch.tensor([0]), None, stroke_color=col)],
    )
    # opaque pieces overlap only at their round joins: the same coverage to within the seams' AA
    assert float((scalar - per_point).abs().mean()) < 2e-3
    per_point[..., 3].sum().backward()
    # d(area)/d(half-width) ≈ 2 × length of the curve, split over the four point widths
    assert bool((thick.grad > 0).all())
    length = float(torch.linalg.vector_norm(pts[1:] - pts[:-1], dim=1).sum())
    assert 0.8 * length < float(thick.grad.sum()) < 2.4 * length


def _linear_scene(begin, end, offsets, stops):
    g = pd.LinearGradient(begin=begin, end=end, offsets=offsets, stop_colors=stops)
    return [pd.Rect(torch.tensor([-4.0, -4.0]), torch.tensor([W + 4.0, W + 4.0]))], [
        pd.ShapeGroup(torch.tensor([0]), g)
    ]


def test_linear_gradient_forward_matches_the_paint():
    stops = torch.tensor([[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]])
    img = _render(
        *_linear_scene(torch.tensor([8.0, 0.0]), torch.tensor([56.0, 0.0]), torch.tensor([0.0, 1.0]), stops)
    )
    xs = torch.arange(W) + 0.5
    t = ((xs - 8) / 48).clamp(0, 1)
    np.testing.assert_allclose(img[20, :, 0].numpy(), (1 - t).numpy(), atol=2e-3)
    np.testing.assert_allclose(img[20, :, 2].numpy(), t.numpy(), atol=2e-3)


def test_gradient_paint_parameters_match_finite_differences():
    begin = torch.tensor([10.0, 14.0], requires_grad=True)
    end = torch.tensor([50.0, 44.0], requires_grad=True)
    stops = torch.tensor([[0.9, 0.1, 0.2, 0.9], [0.1, 0.7, 0.4, 0.8]], requires_grad=True)
    c = torch.tensor([30.0, 31.0])

    def make():
        g = pd.LinearGradient(begin=begin, end=end, offsets=torch.tensor([0.0, 1.0]), stop_colors=stops)
        return [pd.Circle(torch.tensor(20.0), c)], [pd.ShapeGroup(torch.tensor([0]), g)]

    _fd_check(make, [begin, end], eps=0.05)
    _fd_check(make, [stops], eps=0.02)


def test_radial_gradient_is_elliptical():
    g = pd.RadialGradient(
        center=torch.tensor([32.0, 32.0]),
        radius=torch.tensor([24.0, 12.0]),
        offsets=torch.tensor([0.0, 1.0]),
        stop_colors=torch.tensor([[1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]),
    )
    img = _render(
        [pd.Rect(torch.tensor([0.0, 0.0]), torch.tensor([64.0, 64.0]))], [pd.ShapeGroup(torch.tensor([0]), g)]
    )
    # t = 0.5 at (32 ± 12, 32) and (32, 32 ± 6)
    assert abs(float(img[31, 43, 0]) - (1 - 11.5 / 24 - 0.0)) < 0.03
    assert abs(float(img[37, 31, 0]) - (1 - math.hypot(0.5 / 24, 5.5 / 12))) < 0.03


def test_background_image_composite_and_gradient():
    shapes, groups = _circle(color=(0.0, 0.0, 1.0, 0.5))
    bg = torch.zeros(W, W, 4)
    bg[..., 0] = 1.0
    bg[..., 3] = 1.0
    bg.requires_grad_(True)
    img = _render(shapes, groups, bg=bg)
    np.testing.assert_allclose(img[32, 32].detach().numpy(), [0.5, 0.0, 0.5, 1.0], atol=1e-3)
    np.testing.assert_allclose(img[0, 0].detach().numpy(), [1.0, 0.0, 0.0, 1.0], atol=1e-6)
    img[..., 0].sum().backward()
    assert abs(float(bg.grad[32, 32, 0]) - 0.5) < 1e-3 and abs(float(bg.grad[0, 0, 0]) - 1.0) < 1e-6
    with pytest.raises(InputError, match="4 channels"):
        _render(shapes, groups, bg=torch.ones(W, W, 3))


def test_sdf_matches_analytic_distances():
    r = torch.tensor(14.0, requires_grad=True)
    shapes = [
        pd.Circle(r, torch.tensor([20.0, 22.0])),
        pd.Path(
            torch.tensor([0, 0, 0, 0]),
            torch.tensor([[36.0, 8.0], [58.0, 8.0], [58.0, 40.0], [36.0, 40.0]]),
            True,
        ),
    ]
    groups = [
        pd.ShapeGroup(torch.tensor([0]), torch.ones(4)),
        pd.ShapeGroup(torch.tensor([1]), torch.ones(4)),
    ]
    args = pd.RenderFunction.serialize_scene(W, W, shapes, groups, output_type=pd.OutputType.sdf)
    d = pd.RenderFunction.apply(W, W, 2, 2, 0, None, *args)
    assert d.shape == (W, W, 1)
    ys, xs = torch.meshgrid(torch.arange(W) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    dc = torch.sqrt((xs - 20) ** 2 + (ys - 22) ** 2) - 14
    qx = (xs - 47).abs() - 11
    qy = (ys - 24).abs() - 16
    dr = torch.sqrt(qx.clamp_min(0) ** 2 + qy.clamp_min(0) ** 2) + torch.maximum(qx, qy).clamp_max(0)
    np.testing.assert_allclose(d[..., 0].detach().numpy(), torch.minimum(dc, dr).numpy(), atol=0.02)
    near = dc < dr
    d[..., 0][near].sum().backward()
    assert abs(float(r.grad) + float(near.sum())) < 1e-3  # d(|p − c| − r)/dr = −1 per pixel


def test_serialize_scene_has_diffvgs_layout():
    path = pd.Path(torch.tensor([2]), torch.rand(4, 2), False, stroke_width=torch.rand(4))
    lg = pd.LinearGradient(torch.zeros(2), torch.ones(2), torch.tensor([0.0, 1.0]), torch.rand(2, 4))
    groups = [pd.ShapeGroup(torch.tensor([0]), lg, stroke_color=torch.rand(4))]
    args = pd.RenderFunction.serialize_scene(W, W, [path], groups)
    # 7 header entries; path: type, ncp, points, thickness, is_closed, approx, width (0: per point);
    # group: ids, fill type + 4 tensors, stroke type + colour, even-odd, shape_to_canvas; filter type, radius
    assert len(args) == 7 + 7 + (1 + 5 + 2 + 2) + 2
    assert args[4] == pd.OutputType.color and args[13].item() == 0.0 and args[10] is not None


def test_errors_name_what_cannot_be_drawn():
    class Star:
        stroke_width = torch.tensor(1.0)

    with pytest.raises(InputError, match="Star"):
        pd.RenderFunction.serialize_scene(W, W, [Star()], [])
    with pytest.raises(InputError, match="ShapeGroup 0 names shape 3"):
        _render(
            [pd.Circle(torch.tensor(3.0), torch.zeros(2))], [pd.ShapeGroup(torch.tensor([3]), torch.ones(4))]
        )
    with pytest.raises(InputError, match="render_grad"):
        pd.RenderFunction.render_grad()


def test_devices_output_lands_on_the_chosen_device():
    shapes, groups = _circle()
    try:
        pd.set_device(torch.device("meta"))
        assert not pd.get_use_gpu()
        out = _render(shapes, groups)
        assert out.device.type == "meta" and out.shape == (W, W, 4)
        pd.set_use_gpu(False)
        assert pd.get_device() == torch.device("cpu")
    finally:
        pd.set_device(torch.device("cpu"))
    c = torch.tensor([32.0, 32.0], requires_grad=True)
    img = _render([pd.Circle(torch.tensor(10.0), c)], [pd.ShapeGroup(torch.tensor([0]), torch.ones(4))])
    img[:, :32, 3].sum().backward()
    assert c.grad.device == c.device and float(c.grad[0]) < 0


def test_imwrite_imread_gamma_round_trip(tmp_path):
    img = torch.rand(8, 9, 4)
    f = tmp_path / "sub" / "a.png"
    pd.imwrite(img, f, gamma=2.2)
    back = pd.imread(f, gamma=2.2)
    assert back.shape == (8, 9, 4)
    np.testing.assert_allclose(back[..., 3].numpy(), img[..., 3].numpy(), atol=1 / 255 + 1e-6)
    np.testing.assert_allclose(back[..., :3].numpy(), img[..., :3].numpy(), atol=0.03)
    pd.imwrite(torch.rand(8, 9, 1), tmp_path / "sdf.png")  # one channel: diffvg's own imwrite fails here
    assert pd.imread(tmp_path / "sdf.png").shape == (8, 9)


def test_save_svg_and_svg_to_scene_round_trip(tmp_path):
    shapes = [
        pd.Circle(torch.tensor(12.0), torch.tensor([20.0, 20.0])),
        pd.Path(
            torch.tensor([2, 0]),
            torch.tensor([[30.0, 30.0], [60.0, 30.0], [60.0, 60.0], [40.0, 60.0], [30.0, 50.0]]),
            False,
            stroke_width=torch.tensor(2.0),
        ),
    ]
    groups = [
        pd.ShapeGroup(torch.tensor([0]), torch.tensor([0.9, 0.1, 0.1, 1.0])),
        pd.ShapeGroup(torch.tensor([1]), None, stroke_color=torch.tensor([0.1, 0.2, 0.8, 1.0])),
    ]
    f = tmp_path / "out.svg"
    pd.save_svg(f, W, W, shapes, groups)
    w, h, shapes2, groups2 = pd.svg_to_scene(f)
    assert (w, h) == (W, W)
    a = _render(shapes, groups)
    b = _render(shapes2, groups2)
    assert float((a - b).abs().max()) < 0.02


def test_from_svg_path_uses_svgshades_parser():
    paths = pd.from_svg_path("M 10 10 L 50 10 L 50 50 Z M 20 20 h 5 v 5 z")
    assert len(paths) == 2 and all(p.is_closed for p in paths)
    assert paths[0].points.shape == (9, 2) and paths[0].num_control_points.tolist() == [2, 2, 2]
    with pytest.raises(InputError):
        pd.from_svg_path("M 10 10 L oops")


def test_stroke_matches_svgshade_scene_stroke():
    pts = torch.tensor([[10.0, 40.0], [25.0, 10.0], [40.0, 60.0], [54.0, 30.0]])
    img = _render(
        [pd.Path(torch.tensor([2]), pts, False, stroke_width=torch.tensor(2.5))],
        [pd.ShapeGroup(torch.tensor([0]), None, stroke_color=torch.tensor([0.2, 0.3, 0.9, 1.0]))],
    )
    sc = Scene(
        Canvas(W, W, (0, 0, W, W)),
        [
            Path(
                pts,
                [1],
                [False],
                fill=None,
                stroke=Stroke(torch.tensor([0.2, 0.3, 0.9, 1.0]), torch.tensor(5.0), "round", "round"),
            )
        ],
    )
    # diffvg strokes are round capsules judged by distance to the centre line: the drop-in draws
    # them as the rasterizer's distance-ramp stroke items, not as svgshade's exact outlines
    from svgshade.raster.stroke_expand import ramp_strokes

    with ramp_strokes():
        ref = ss_render(sc, W, W)
    np.testing.assert_allclose(
        img.numpy(), torch.cat([ref[..., :3] * ref[..., 3:], ref[..., 3:]], -1).numpy(), atol=1e-4
    )


def test_two_overlapping_gradient_paints_get_their_own_gradients():
    """Two painted items share one visibility pass (one colour channel each): the lower one's stop
    gradients are weighted by what the upper one leaves visible."""
    s1 = torch.tensor([[0.9, 0.1, 0.2, 1.0], [0.1, 0.7, 0.4, 1.0]], requires_grad=True)
    s2 = torch.tensor([[0.2, 0.8, 0.3, 0.7], [0.6, 0.2, 0.9, 0.7]], requires_grad=True)

    def make():
        g1 = pd.LinearGradient(
            torch.tensor([5.0, 5.0]), torch.tensor([60.0, 50.0]), torch.tensor([0.0, 1.0]), s1
        )
        g2 = pd.RadialGradient(
            torch.tensor([40.0, 36.0]), torch.tensor([20.0, 14.0]), torch.tensor([0.0, 1.0]), s2
        )
        shapes = [
            pd.Circle(torch.tensor(22.0), torch.tensor([28.0, 30.0])),
            pd.Rect(torch.tensor([30.0, 20.0]), torch.tensor([60.0, 56.0])),
        ]
        return shapes, [pd.ShapeGroup(torch.tensor([0]), g1), pd.ShapeGroup(torch.tensor([1]), g2)]

    target = torch.rand(W, W, 4, generator=torch.Generator().manual_seed(4))

    def loss():
        return ((_render(*make()) - target) ** 2).sum()

    loss().backward()
    for p in (s1, s2):
        for k in range(8):
            if k % 4 == 3:
                continue  # stop alphas: their effect on the layer below is not differentiated
            with torch.no_grad():
                p.view(-1)[k] += 0.02
                lp = float(loss())
                p.view(-1)[k] -= 0.04
                lm = float(loss())
                p.view(-1)[k] += 0.02
            fd = (lp - lm) / 0.04
            assert abs(float(p.grad.view(-1)[k]) - fd) <= 0.03 * max(abs(fd), 5.0), (
                k,
                float(p.grad.view(-1)[k]),
                fd,
            )


def test_svg_to_scene_renders_as_svgshade_does(shared_data):
    import svgshade

    f = shared_data / "twemoji" / "1f600.svg"
    if not f.is_file():
        pytest.skip("twemoji/1f600.svg is not present")
    w, h, shapes, groups = pd.svg_to_scene(f)
    assert (w, h) == (36, 36) and len(groups) == 5
    args = pd.RenderFunction.serialize_scene(w, h, shapes, groups)
    img = pd.RenderFunction.apply(96, 96, 2, 2, 0, None, *args)  # canvas 36 → 96 px: scaled as diffvg does
    ref = svgshade.render(svgshade.load_svg(f), 96, 96)
    np.testing.assert_allclose(
        img.numpy(), torch.cat([ref[..., :3] * ref[..., 3:], ref[..., 3:]], -1).numpy(), atol=1e-5
    )
