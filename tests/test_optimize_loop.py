"""The optimization loop on hand-built Scenes, through a small soft torch rasterizer.

The soft rasterizer (sigmoid of the signed distance to the sampled outline) keeps these tests
independent of the GLSL backend; the pipeline tests use ``svgshade.render`` itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from PIL import Image

from svgshade.errors import InputError
from svgshade.fileio import contact_sheet
from svgshade.optimize.optimizer import OptimizeConfig, optimize
from svgshade.scene import Canvas, Path, Scene, Stroke

pytestmark = pytest.mark.usefixtures("one_thread")


def soft_render(scene: Scene, w: int, h: int, tau: float = 0.6) -> torch.Tensor:
    """Premultiplied [H, W, 4]: each path's outline sampled at 8 points per cubic."""
    _, _, vw, vh = scene.canvas.view_box
    sx, sy = w / vw, h / vh
    ys, xs = torch.meshgrid(torch.arange(h) + 0.5, torch.arange(w) + 0.5, indexing="ij")
    pix = torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1)
    out = torch.zeros(h * w, 4)
    t = torch.linspace(0, 1, 9)[:-1, None]
    for p in scene.paths:
        if p.fill is None:
            continue
        idx, _ = p.cubic_index(close_open=True)
        pts = p.points * torch.tensor([sx, sy], dtype=p.points.dtype)
        p0, p3 = pts[idx[:, 0]], pts[idx[:, 3]]
        p1 = torch.where((idx[:, 1:2] >= 0), pts[idx[:, 1].clamp_min(0)], p0 + (p3 - p0) / 3)
        p2 = torch.where((idx[:, 2:3] >= 0), pts[idx[:, 2].clamp_min(0)], p0 + 2 * (p3 - p0) / 3)
        b = ((1 - t) ** 3)[None] * p0[:, None] + (3 * (1 - t) ** 2 * t)[None] * p1[:, None] \
            + (3 * (1 - t) * t**2)[None] * p2[:, None] + (t**3)[None] * p3[:, None]
        poly = b.reshape(-1, 2).float()
        a, c = poly, torch.roll(poly, -1, 0)
        d = c - a
        rel = pix[:, None, :] - a[None]
        u = ((rel * d[None]).sum(-1) / (d * d).sum(-1).clamp_min(1e-9)[None]).clamp(0, 1)
        dist = (rel - u[..., None] * d[None]).norm(dim=-1).min(dim=1).values
        with torch.no_grad():  # even-odd crossing test
            cond = (a[None, :, 1] > pix[:, None, 1]) != (c[None, :, 1] > pix[:, None, 1])
            xint = a[None, :, 0] + (pix[:, None, 1] - a[None, :, 1]) * d[None, :, 0] / \
                torch.where(d[None, :, 1] == 0, torch.ones(()), d[None, :, 1])
            inside = ((cond & (pix[:, None, 0] < xint)).sum(1) % 2) == 1
        cov = torch.sigmoid(torch.where(inside, dist, -dist) / tau)
        alpha = (p.fill[3] * cov)[:, None]
        src = torch.cat([p.fill[:3].expand(h * w, 3), torch.ones(h * w, 1)], dim=1)
        out = alpha * src + (1 - alpha) * out
    return out.reshape(h, w, 4)


def _square(cx: float, cy: float, r: float, colour: tuple[float, ...], n: int = 4) -> Path:
    """A closed path of n cubic segments on a square's outline (straight handles)."""
    corners = [(cx - r, cy - r), (cx + r, cy - r), (cx + r, cy + r), (cx - r, cy + r)]
    pts = []
    for k in range(n):
        a, b = np.array(corners[k % 4]), np.array(corners[(k + 1) % 4])
        pts += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
    return Path(points=torch.tensor(np.array(pts), dtype=torch.float32), segments=[n], closed=[True],
                fill=torch.tensor(colour, dtype=torch.float32), id=f"sq{cx}")


def _scene(shift: float = 0.0, scale: float = 1.0, colour: tuple[float, ...] = (0.9, 0.2, 0.2, 1.0)) -> Scene:
    paths = [_square(14 + shift, 15, 7 * scale, colour), _square(24, 22 + shift, 5, (0.1, 0.3, 0.8, 1.0))]
    return Scene(canvas=Canvas(36, 36, (0, 0, 36, 36)), paths=paths)


def _target(scene: Scene, size: int = 32) -> np.ndarray:
    with torch.no_grad():
        prem = soft_render(scene, size, size).numpy()
    a = prem[..., 3:]
    return np.concatenate([np.where(a > 0, prem[..., :3] / np.maximum(a, 1e-6), 0), a], axis=-1)


CFG = OptimizeConfig(iterations=40, size=32, progress=False, backend="none")


def test_loop_moves_points_and_colours_towards_a_known_target() -> None:
    start = _scene()
    goal = _scene(shift=2.0, scale=1.15, colour=(0.2, 0.8, 0.3, 1.0))
    # The paper's sum over windows: with the (default) mean, one corner of the small square gets
    # caught on the big square's edge in this toy (a local minimum; image loss 0.06 vs 0.008).
    res = optimize(start, _target(goal), config=CFG, render_fn=soft_render, iterations=80, lr_colors=0.03,
                   procrustes_reduction="sum")

    def err(sc: Scene) -> list[float]:
        # On-curve points only: handles on straight edges may slide along them without any change.
        pairs = zip(sc.paths, goal.paths, strict=True)
        return [(a.points[::3] - b.points[::3]).norm(dim=1).mean().item() for a, b in pairs]

    before, after = err(start), err(res.scene)
    assert after[0] < 0.5 * before[0] and after[1] < 0.5 * before[1], (before, after)
    assert res.history[-1]["image"] < 0.2 * res.history[0]["image"]
    assert (res.scene.paths[0].fill[:3] - goal.paths[0].fill[:3]).abs().max() < 0.15
    assert start.paths[0].points[0].tolist() == [7.0, 8.0]  # the input Scene is untouched
    assert res.scene.paths[0].id == "sq14.0"


def test_schedules_clamping_and_fixed_alpha() -> None:
    start = _scene(colour=(0.98, 0.02, 0.5, 0.8))
    goal = _scene(colour=(1.0, 0.0, 0.5, 0.8))
    tgt = _target(goal)
    tgt[..., 0] = np.where(tgt[..., 3] > 0.5, 1.0, tgt[..., 0])  # push red beyond reach
    res = optimize(start, tgt, config=CFG, render_fn=soft_render, iterations=11, lr_colors=0.2,
                   lambda_start=0.01, lambda_end=0.04)  # the paper's ramp
    lam = [r["lambda"] for r in res.history]
    lrf = [r["lr_factor"] for r in res.history]
    assert lam[0] == pytest.approx(0.01) and lam[-1] == pytest.approx(0.04) and lam[5] == pytest.approx(0.025)
    assert lrf[0] == pytest.approx(1.0) and lrf[-1] == pytest.approx(0.4)
    fill = res.scene.paths[0].fill
    assert fill.min() >= 0.0 and fill.max() <= 1.0 and fill[0] == 1.0
    assert fill[3].item() == pytest.approx(0.8)  # alpha kept


def test_points_lr_is_one_pixel_at_224_whatever_the_viewbox() -> None:
    # Adam's first step moves every point that has a gradient by lr; in user units lr = extent/224.
    for vb in (36.0, 360.0):
        sc = _scene()
        for p in sc.paths:
            p.points = p.points * (vb / 36)
        sc.canvas = Canvas(vb, vb, (0, 0, vb, vb))
        goal = sc.clone()
        for p in goal.paths:
            p.points = p.points + vb / 36 * 1.5
        res = optimize(sc, _target(goal), config=CFG, render_fn=soft_render, iterations=1,
                       optimize_colors=False, lambda_start=0.0, lambda_end=0.0)
        step = (res.scene.paths[0].points - sc.paths[0].points).abs().max().item()
        assert step == pytest.approx(vb / 224, rel=1e-3)


class RaiseAt(Exception):
    pass


def _with_clip_loss() -> tuple[dict, torch.nn.Module]:
    from test_optimize_losses import TinyClip

    return {"pyramid": 1.0, "clip": 0.5}, TinyClip()


def test_killed_run_resumed_from_checkpoint_matches_uninterrupted(tmp_path) -> None:
    start = _scene()
    tgt = _target(_scene(shift=2.0, colour=(0.2, 0.8, 0.3, 1.0)))
    loss, clip = _with_clip_loss()  # random augmentations: the RNG state must be restored too
    kw = dict(config=CFG, render_fn=soft_render, iterations=12, checkpoint_every=4, loss=loss, clip=clip)
    full = optimize(start, tgt, checkpoint=tmp_path / "a.pt", **kw)

    def die(i: int, record: dict) -> None:
        if i == 9:
            raise RaiseAt()

    with pytest.raises(RaiseAt):
        optimize(start, tgt, checkpoint=tmp_path / "b.pt", callback=die, **kw)
    ck = torch.load(tmp_path / "b.pt", weights_only=False)
    assert ck["iteration"] == 8
    resumed = optimize(start, tgt, checkpoint=tmp_path / "b.pt", **kw)
    assert resumed.resumed_from == 8
    for a, b in zip(full.scene.paths, resumed.scene.paths, strict=True):
        assert torch.equal(a.points, b.points) or (a.points - b.points).abs().max() < 1e-6
        assert (a.fill - b.fill).abs().max() < 1e-6
    assert [r["loss"] for r in full.history] == pytest.approx([r["loss"] for r in resumed.history], abs=1e-6)
    # Without restoring the augmentation RNG the continuation differs (the test can fail).
    ck["rng"]["generators"] = [torch.Generator().manual_seed(123).get_state()]
    torch.save(ck, tmp_path / "c.pt")
    other = optimize(start, tgt, checkpoint=tmp_path / "c.pt", **kw)
    assert any((a.points - b.points).abs().max() > 1e-6
               for a, b in zip(full.scene.paths, other.scene.paths, strict=True))
    # A checkpoint of another scene is refused.
    three = _scene()
    three.paths.append(_square(10, 10, 2, (0, 0, 0, 1)))
    with pytest.raises(InputError):
        optimize(three, tgt, checkpoint=tmp_path / "b.pt", **kw)


def test_snapshots_gif_and_contact_sheet(tmp_path) -> None:
    res = optimize(_scene(), _target(_scene(shift=2.0)), config=CFG, render_fn=soft_render, iterations=10,
                   snapshot_every=3, gif=True, snapshots=tmp_path)
    frames = sorted(p.name for p in tmp_path.glob("iter_*.png"))
    assert frames == ["iter_0000.png", "iter_0003.png", "iter_0006.png", "iter_0009.png", "iter_0010.png"]
    gif = Image.open(tmp_path / "optimization.gif")
    assert gif.n_frames == 5
    last = np.asarray(Image.open(tmp_path / "iter_0010.png")).astype(float) / 255
    assert np.abs(last - res.final_image).max() < 1 / 255 + 1e-6
    red = np.zeros((32, 32, 3))
    red[..., 0] = 1
    sheet = contact_sheet([("a", red), ("b", res.final_image)], tmp_path / "sheet.png", cell=64)
    assert sheet.shape == (64 + 18, 128, 3)
    assert tuple(sheet[32, 32]) == (255, 0, 0)
    assert math.isclose(np.asarray(Image.open(tmp_path / "sheet.png")).mean(), sheet.mean())


def test_curvature_term_and_traced_weight_act_in_the_loop() -> None:
    """smooth_weight raises the Smooth metric of the result; a stiffer traced path keeps its shape."""
    from svgshade.metrics import smoothness
    from svgshade.optimize.procrustes import LocalProcrustes

    start = _scene()
    goal = _scene(shift=2.0, scale=1.15)
    # A bumpy target outline: the image term alone bends the square's edges.
    goal.paths[0].points = goal.paths[0].points + 1.2 * torch.sin(3 * goal.paths[0].points.flip(1))
    tgt = _target(goal)
    kw = dict(config=CFG, render_fn=soft_render, iterations=60, lambda_start=0.0, lambda_end=0.0)
    plain = optimize(start, tgt, smooth_weight=0.0, **kw).scene
    smooth = optimize(start, tgt, smooth_weight=1.0, **kw).scene
    assert smoothness(smooth) > smoothness(plain) + 0.01, (smoothness(plain), smoothness(smooth))

    traced = _scene()
    traced.paths[0].attrs = {"data-source": "traced"}
    kw = dict(config=CFG, render_fn=soft_render, iterations=60, lambda_start=0.05, lambda_end=0.05,
              smooth_weight=0.0)
    # Free (weight 0) against held (weight 5). Not a huge weight: Adam's steps are about lr
    # whatever the gradient's size, so a term weighted 50x is held only to the jitter of those
    # steps, and where that jitter ends depends on the CPU's float rounding (on an AVX2 machine
    # weight 50 ended at 2.7 and weight 1 at 4.4, against 39 for weight 0 and 0.16 for weight 5).
    loose = optimize(traced, tgt, traced_procrustes_weight=0.0, **kw).scene
    stiff = optimize(traced, tgt, traced_procrustes_weight=5.0, **kw).scene
    pro = LocalProcrustes(Scene(canvas=traced.canvas, paths=traced.paths[:1]))
    assert float(pro([stiff.paths[0].points])) < 0.25 * float(pro([loose.paths[0].points]))


def test_small_paths_take_smaller_steps_and_points_warm_up() -> None:
    # Adam's first step moves every coordinate with a nonzero gradient by exactly its lr, so the
    # largest first-step displacement of each path is its points lr
    red, blue = (0.9, 0.2, 0.2, 1.0), (0.1, 0.3, 0.8, 1.0)
    start = Scene(canvas=Canvas(36, 36, (0, 0, 36, 36)),
                  paths=[_square(14, 15, 7, red), _square(26, 26, 0.5, blue)])
    goal = Scene(canvas=start.canvas, paths=[_square(15, 16, 7, red), _square(27, 27, 0.5, blue)])
    target = _target(goal)
    lr = 36 / 224  # 1 px at 224² in scene units

    def first_step(**kw) -> list[float]:
        res = optimize(start, target, config=CFG, render_fn=soft_render, iterations=1, lr_colors=0.0,
                       lambda_start=0.0, lambda_end=0.0, smooth_weight=0.0, **kw)
        return [(a.points - b.points).abs().max().item() for a, b in zip(res.scene.paths, start.paths,
                                                                          strict=True)]

    big, small = first_step(points_warmup=0.0, size_lr_ref=0.0)
    assert big == pytest.approx(lr, rel=1e-3) and small == pytest.approx(lr, rel=1e-3)
    ref_px = 32.0
    factor = round(1.0 / (ref_px * 36 / 224), 3)  # the small square is 1 unit wide
    big, small = first_step(points_warmup=0.0, size_lr_ref=ref_px)
    assert big == pytest.approx(lr, rel=1e-3)
    assert small == pytest.approx(lr * factor, rel=1e-3)
    # warm-up over 10 iterations' worth: the first step is a tenth of the lr
    big, _ = first_step(points_warmup=10.0, size_lr_ref=0.0)
    assert big == pytest.approx(lr / 10, rel=1e-3)


def test_path_lr_factors() -> None:
    from svgshade.optimize.optimizer import path_lr_factors

    sc = Scene(canvas=Canvas(100, 100, (0, 0, 100, 100)),
               paths=[_square(50, 50, 20, (1, 0, 0, 1)), _square(10, 10, 1, (1, 0, 0, 1)),
                      _square(80, 80, 0.01, (1, 0, 0, 1))])
    assert path_lr_factors(sc, 8.0) == [1.0, 0.25, 0.1]  # 40 wide: 1; 2 wide: 2/8; a dot: the floor
    assert path_lr_factors(sc, 0.0) == [1.0, 1.0, 1.0]


def test_the_loop_runs_with_the_fixed_order_reduction(glr, monkeypatch) -> None:
    """Float atomics made two runs of one customization differ (Sim_s per pair by up to 0.1): the
    loop runs inside gl.reproducible(), and leaves it on the way out."""
    from svgshade.raster import gl

    monkeypatch.delenv("SVGSHADE_FLOAT_ATOMICS", raising=False)
    outside = gl.has_float_atomics()
    seen: list[bool] = []
    optimize(_scene(), _target(_scene(shift=2.0)), config=CFG, render_fn=soft_render, iterations=3,
             callback=lambda i, r: seen.append(gl.has_float_atomics()))
    assert seen == [False, False, False]
    assert gl.has_float_atomics() == outside


def _ring(width: float) -> Scene:
    """A black stroked circle (4 cubics, no fill) on a 36-unit canvas."""
    k, r, c = 0.5523, 10.0, 18.0
    pts = [(c + r, c), (c + r, c + k * r), (c + k * r, c + r), (c, c + r), (c - k * r, c + r),
           (c - r, c + k * r), (c - r, c), (c - r, c - k * r), (c - k * r, c - r), (c, c - r),
           (c + k * r, c - r), (c + r, c - k * r)]
    stroke = Stroke(color=torch.tensor([0.0, 0.0, 0.0, 1.0]), width=torch.tensor(width))
    path = Path(points=torch.tensor(pts, dtype=torch.float32), segments=[4], closed=[True], fill=None,
                stroke=stroke, id="ring")
    return Scene(canvas=Canvas(36, 36, (0, 0, 36, 36)), paths=[path])


def test_stroke_widths_move_towards_the_target_and_stay_with_lr_zero(tmp_path) -> None:
    """A stroke reused under a scale comes in thinner than the designer's line (reuse.moved_path
    scales widths by sqrt|det|): the loop mends the width, and lr_widths=0 keeps it."""
    from svgshade.raster.forward import render_array

    target = render_array(_ring(2.4), 48, 48, background=(1, 1, 1), backend="reference")[..., :3]
    cfg = OptimizeConfig(iterations=30, size=48, progress=False, backend="reference", lr_colors=0.0,
                         lr_widths=0.5)  # 0.08 units a step here, so that 30 steps can get there
    res = optimize(_ring(1.2), target, config=cfg)
    width = float(res.scene.paths[0].stroke.width)
    assert abs(width - 2.4) < 0.25, width
    fixed = optimize(_ring(1.2), target, config=cfg, lr_widths=0.0)
    assert float(fixed.scene.paths[0].stroke.width) == pytest.approx(1.2)
    # A stroke already right stays right.
    same = optimize(_ring(2.4), target, config=cfg)
    assert abs(float(same.scene.paths[0].stroke.width) - 2.4) < 0.1
    # The widths' Adam group is part of a checkpoint: resuming with another lr_widths is refused.
    optimize(_ring(1.2), target, config=cfg, iterations=2, lr_widths=0.0, checkpoint=tmp_path / "w.pt",
             checkpoint_every=1)
    with pytest.raises(InputError, match="optimizer does not fit"):
        optimize(_ring(1.2), target, config=cfg, iterations=2, checkpoint=tmp_path / "w.pt")
