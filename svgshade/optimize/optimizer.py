"""The optimization loop: Adam on control points and fill colours, image loss + λ·Procrustes.

Defaults follow the paper and the released code: 224² working size, 200 iterations, points lr
1 px at 224² (expressed in user units as ``extent / 224`` so that it scales with resolution:
2 px at 448²), colours lr 0.01, both decaying linearly to 0.4× at the last iteration, λ rising
linearly over the run (0.05 → 0.2 on the window-averaged Procrustes loss; the paper's 0.01 → 0.04
is ``lambda_start=0.01, lambda_end=0.04``), colours clamped to [0, 1] after every step. Alpha is kept (the
exemplar's opacity is part of its layer structure); gradient paints are not optimized.

This module is the loop only: checkpoints are :mod:`.checkpoint`, the images it compares
:mod:`svgshade.images`, the snapshot PNGs and GIF :mod:`svgshade.fileio`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from ..backends import REFERENCE, check_backend
from ..errors import InputError
from ..fileio import atomic_write_png as save_png
from ..fileio import image_to_uint8, write_gif
from ..images import prepare_target, to_rgb, working_size
from ..scene import Scene
from . import checkpoint as ck
from .adam import Adam
from .losses import CombinedLoss, build_image_loss
from .procrustes import LocalProcrustes
from .smoothness import CurvatureVariation

RenderFn = Callable[[Scene, int, int], torch.Tensor]
Callback = Callable[[int, dict[str, float]], None]


@dataclass
class OptimizeConfig:
    """Every knob of the loop; ``dataclasses.asdict`` of it goes into checkpoints and reports."""

    iterations: int = 200
    size: int = 224  # working resolution of the longer side
    loss: str | dict[str, float] = "pyramid"
    lr_points: float = 1.0  # pixels at 224²
    lr_colors: float = 0.01
    # stroke widths lr (px at 224², with the points' warm-up; 0: fixed, the paper): a reused stroke
    # moved by a scale comes in with its width scaled, where a designer keeps one line weight, and
    # nothing else can mend that; 0.02 with align's follow_any (docs/optimization.md, "Stroke widths")
    lr_widths: float = 0.0
    lr_final: float = 0.4  # learning-rate factor reached at the last iteration
    # a path smaller than this (px at 224², geometric mean of its initial bounding box) moves with
    # its lr scaled by size / this (at least 0.1): Adam takes ~lr steps whatever the gradient's
    # size, so a 6 px spot on a flat region otherwise random-walks off its place; 0 disables
    size_lr_ref: float = 32.0
    # the points' lr ramps up over this share of the iterations while colours already move: a path
    # whose colour is still the exemplar's (a recoloured part) otherwise shrinks or slides to hide
    # its wrong colour before the colour has caught up; 0 disables
    points_warmup: float = 0.1
    # 5x the paper's 0.01 -> 0.04 because the loss averages over windows (the paper sums); measured
    # in docs/optimization.md: smoother paths at the same Sim_cus.
    lambda_start: float = 0.05
    lambda_end: float = 0.2
    procrustes_window: int = 4
    # "mean" as the released code: with its 300x pyramid loss and lambda 0.01-0.04 the paper's sum
    # over windows outweighs the image term and the fit oscillates (docs/optimization.md).
    procrustes_reduction: str = "mean"
    # Procrustes weight of paths the tracer made (attrs data-source="traced"): above 1 it pins the
    # tracer's roughness in place once the curvature term below is on, so 1 by default
    # (docs/optimization.md, "Per-path Procrustes weight").
    traced_procrustes_weight: float = 1.0
    # weight of the mean curvature variation per segment (the Smooth metric's v_path, made
    # differentiable in smoothness.py): the image term bends reused shapes and refits traced ones
    # with wiggles the Procrustes windows do not see; 0 disables it
    smooth_weight: float = 0.3
    optimize_points: bool = True
    optimize_colors: bool = True
    backend: str = "shader"
    background: tuple[float, float, float] = (1.0, 1.0, 1.0)
    seed: int = 0
    checkpoint_every: int = 0  # 0: no checkpoints
    snapshot_every: int = 0  # 0: no snapshots
    gif: bool = False
    progress: bool = True
    threads: int = 1  # torch intra-op threads during the loop (0: leave torch's setting); small
    # tensors: one thread is faster and does not fight the rasterizer for the 2 cores


@dataclass
class OptimizeResult:
    scene: Scene
    initial: Scene
    history: list[dict[str, float]]
    timings: dict[str, float]
    resumed_from: int | None = None
    final_image: np.ndarray | None = None  # [H, W, 3] float RGB of the result
    extra: dict[str, Any] = field(default_factory=dict)


def procrustes_path_weights(scene: Scene, traced_weight: float) -> list[float]:
    """Per-path Procrustes weights: ``traced_weight`` for traced paths, 1 for reused ones."""
    return [traced_weight if (p.attrs or {}).get("data-source") == "traced" else 1.0 for p in scene.paths]


def path_lr_factors(scene: Scene, ref: float, floor: float = 0.1) -> list[float]:
    """Per-path factor on the points' learning rate: min(1, size / ``ref``), at least ``floor``,
    size being the geometric mean of the path's bounding box (scene units); all 1 when ``ref`` <= 0."""
    out = []
    for p in scene.paths:
        pts = p.points.detach()
        if ref <= 0 or pts.numel() == 0:
            out.append(1.0)
            continue
        wh = (pts.max(0).values - pts.min(0).values).clamp_min(0).double()
        size = float(torch.sqrt(wh[0] * wh[1]))
        out.append(round(float(min(1.0, max(floor, size / ref))), 3))
    return out


def default_render_fn(backend: str, background: Sequence[float]) -> RenderFn:
    """``svgshade.render`` with the chosen backend, composited over an opaque ``background``."""
    bg = tuple(float(c) for c in background)[:3]

    def fn(scene: Scene, w: int, h: int) -> torch.Tensor:
        from .. import render

        return render(scene, w, h, background=bg, backend=backend)

    return fn


def _loop_render(render_fn: RenderFn | None, cfg: OptimizeConfig) -> RenderFn:
    """The loop's render as [1, 3, H, W] RGB over ``cfg.background``: ``to_rgb`` of
    ``render_fn``, or without one the rasterizer's ``render_planes`` (the same bits as
    ``to_rgb(svgshade.render(...))``, with less glue per iteration)."""
    if render_fn is not None:
        return lambda scene, w, h: to_rgb(render_fn(scene, w, h), cfg.background)
    from ..raster.render import render_planes

    bg = tuple(float(c) for c in cfg.background)[:3]
    return lambda scene, w, h: render_planes(scene, w, h, bg, cfg.backend)


def _colour_tensors(scene: Scene) -> list[torch.Tensor]:
    out = []
    for p in scene.paths:
        if p.fill is not None and p.fill_paint is None:
            out.append(p.fill)
        if p.stroke is not None and p.stroke.paint is None:
            out.append(p.stroke.color)
    return out


def optimize(
    scene: Scene,
    target: np.ndarray | torch.Tensor,
    *,
    config: OptimizeConfig | None = None,
    clip: torch.nn.Module | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    resume: bool = True,
    snapshots: str | os.PathLike[str] | None = None,
    render_fn: RenderFn | None = None,
    callback: Callback | None = None,
    **overrides: Any,
) -> OptimizeResult:
    """Optimize a copy of ``scene`` towards ``target`` and return it with history and timings.

    ``checkpoint``: file to write every ``checkpoint_every`` iterations and, with ``resume``, to
    continue from when it exists. ``snapshots``: folder for ``iter_NNNN.png`` frames (and
    ``optimization.gif`` with ``gif``). ``render_fn(scene, W, H)`` replaces ``svgshade.render``
    (it must return [H, W, 3] or premultiplied [H, W, 4]). ``callback(i, record)`` runs after
    every iteration. Keyword overrides set fields of ``config``.
    """
    cfg = dataclasses.replace(config or OptimizeConfig(), **overrides)
    if render_fn is None:  # the backend renders; with a render_fn it only names the caller's
        check_backend(cfg.backend)
    old = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        with _reproducible(cfg.backend):
            return _optimize(scene, target, cfg, clip, checkpoint, resume, snapshots, render_fn, callback)
    finally:
        torch.set_num_threads(old)


def _reproducible(backend: str) -> contextlib.AbstractContextManager[None]:
    """The shader backward's fixed-order reduction for the loop (``svgshade.raster.gl``): with
    float atomics two runs of one customization came out different (docs/optimization.md,
    "Reproducible")."""
    if backend == REFERENCE:
        return contextlib.nullcontext()
    try:
        from ..raster import gl
    except ImportError:  # pragma: no cover - no moderngl: only the reference backend exists
        return contextlib.nullcontext()
    return gl.reproducible()


def _param_groups(current: Scene, initial: Scene, cfg: OptimizeConfig,
                  extent: float) -> tuple[Adam | None, list[torch.Tensor]]:
    """Adam over the points (one group per distinct size factor) and the plain colours."""
    lr_points = cfg.lr_points * extent / 224.0
    point_params = [p.points.requires_grad_(True) for p in current.paths] if cfg.optimize_points else []
    colour_params = [c.requires_grad_(True) for c in _colour_tensors(current)] if cfg.optimize_colors else []
    groups = []
    if point_params:
        factors = path_lr_factors(initial, cfg.size_lr_ref * extent / 224.0)
        for f in sorted(set(factors)):  # one group per distinct factor (usually a handful)
            ps = [q for q, g in zip(point_params, factors, strict=True) if g == f]
            groups.append({"params": ps, "lr": lr_points * f, "base_lr": lr_points * f, "points": True})
    if colour_params:
        groups.append({"params": colour_params, "lr": cfg.lr_colors, "base_lr": cfg.lr_colors})
    widths = _width_tensors(current) if cfg.lr_widths > 0 else []
    if widths:
        lr_w = cfg.lr_widths * extent / 224.0
        groups.append({"params": [t.requires_grad_(True) for t in widths], "lr": lr_w, "base_lr": lr_w,
                       "points": True, "widths": True})
    return (Adam(groups) if groups else None), colour_params


def _width_tensors(scene: Scene) -> list[torch.Tensor]:
    """The stroke widths the loop may move: floating-point leaves of stroked paths."""
    return [p.stroke.width for p in scene.paths
            if p.stroke is not None and isinstance(p.stroke.width, torch.Tensor)
            and p.stroke.width.is_floating_point() and float(p.stroke.width) > 0]


@dataclass
class _Terms:
    """The objective: image loss + λ·Procrustes (+ the curvature term)."""

    image: CombinedLoss
    procrustes: LocalProcrustes
    curvature: CurvatureVariation | None


def _step(i: int, cfg: OptimizeConfig, current: Scene, tgt: torch.Tensor, size: tuple[int, int],
          render: RenderFn, terms: _Terms, opt: Adam | None, colour_params: list[torch.Tensor],
          timings: dict[str, float]) -> tuple[dict[str, float], torch.Tensor]:
    """One iteration: schedules, render, loss, backward, Adam step; returns (record, image)."""
    n = cfg.iterations
    w, h = size
    frac = i / max(n - 1, 1)
    lam = cfg.lambda_start + (cfg.lambda_end - cfg.lambda_start) * frac
    lr_factor = 1.0 + (cfg.lr_final - 1.0) * frac
    n_warm = cfg.points_warmup * n
    warm = min(1.0, (i + 1) / n_warm) if n_warm > 0 else 1.0
    if opt is not None:
        for g in opt.param_groups:
            g["lr"] = g["base_lr"] * lr_factor * (warm if g.get("points") else 1.0)
        opt.zero_grad(set_to_none=True)

    t0 = time.perf_counter()
    img = render(current, w, h)
    t1 = time.perf_counter()
    l_img = terms.image(img, tgt)
    l_pro = terms.procrustes(current) if lam else img.new_zeros(())
    total = l_img + lam * l_pro
    l_smooth = terms.curvature([p.points for p in current.paths]) if terms.curvature else img.new_zeros(())
    if cfg.smooth_weight:
        total = total + cfg.smooth_weight * l_smooth
    t2 = time.perf_counter()
    finite = bool(torch.isfinite(total))
    if opt is not None and finite and total.requires_grad:
        total.backward()
    t3 = time.perf_counter()
    if opt is not None and finite:
        for c in colour_params:
            if c.grad is not None:
                c.grad[..., 3:] = 0  # keep alpha
        opt.step()
        with torch.no_grad():
            for c in colour_params:
                c.clamp_(0.0, 1.0)
            for g in opt.param_groups:
                if g.get("widths"):
                    for t in g["params"]:
                        t.clamp_(min=0.0)
    t4 = time.perf_counter()
    timings["render"] += t1 - t0
    timings["loss"] += t2 - t1
    timings["backward"] += t3 - t2
    timings["step"] += t4 - t3

    record = {"iteration": i, "loss": float(total.detach()), "image": float(l_img.detach()),
              "procrustes": float(l_pro.detach()), "curvature": float(l_smooth.detach()),
              "lambda": lam, "lr_factor": lr_factor}
    record.update({f"image_{k}": v for k, v in terms.image.last.items()})
    return record, img


def _start(state: dict[str, Any] | None, opt: Adam | None, terms: _Terms,
           seed: int) -> tuple[int, list[dict[str, float]]]:
    """(first iteration, history so far): Adam's and every RNG's state from the checkpoint, or
    the seeds of a fresh run."""
    if state is None:
        torch.manual_seed(seed)
        np.random.seed(seed)
        random.seed(seed)
        return 0, []
    if opt is not None:
        try:
            opt.load_state_dict(state["optimizer"])
        except ValueError as exc:  # e.g. made with lr_widths=0 and resumed with widths moving
            raise InputError(f"the checkpoint's optimizer does not fit this configuration: {exc}") from exc
    ck.restore_rng(state, terms.image.generators())
    return int(state["iteration"]), list(state["history"])


def _optimize(
    scene: Scene,
    target: np.ndarray | torch.Tensor,
    cfg: OptimizeConfig,
    clip: torch.nn.Module | None,
    checkpoint: str | os.PathLike[str] | None,
    resume: bool,
    snapshots: str | os.PathLike[str] | None,
    render_fn: RenderFn | None,
    callback: Callback | None,
) -> OptimizeResult:
    if cfg.iterations < 0:
        raise InputError(f"iterations must be >= 0, got {cfg.iterations}")
    if cfg.size < 8:
        raise InputError(f"size must be at least 8, got {cfg.size}")
    t_start = time.perf_counter()
    timings = {"render": 0.0, "loss": 0.0, "backward": 0.0, "step": 0.0, "checkpoint": 0.0, "snapshot": 0.0}
    w, h = working_size(scene, cfg.size)
    render = _loop_render(render_fn, cfg)
    tgt = prepare_target(target, w, h, cfg.background)

    initial = scene.clone()
    current = scene.clone()
    ckpt_path = FsPath(checkpoint) if checkpoint is not None else None
    resuming = ckpt_path is not None and resume and ckpt_path.exists()
    state = ck.load_checkpoint(ckpt_path) if resuming else None
    if state is not None:
        ck.check_checkpoint(state, ckpt_path, scene, cfg.iterations)
        ck.restore_scenes(state, initial, current)

    _, _, vw, vh = scene.canvas.view_box
    extent = max(vw, vh)
    opt, colour_params = _param_groups(current, initial, cfg, extent)
    pro_weights = procrustes_path_weights(initial, cfg.traced_procrustes_weight)
    terms = _Terms(
        image=build_image_loss(cfg.loss, clip=clip, seed=cfg.seed),
        procrustes=LocalProcrustes(initial, window=cfg.procrustes_window, scale=224.0 / extent,
                                   reduction=cfg.procrustes_reduction,  # type: ignore[arg-type]
                                   path_weights=pro_weights),
        curvature=CurvatureVariation(initial) if cfg.smooth_weight else None,
    )
    start_iter, history = _start(state, opt, terms, cfg.seed)

    snap_dir = FsPath(snapshots) if snapshots is not None else None
    if snap_dir is not None and cfg.snapshot_every:
        snap_dir.mkdir(parents=True, exist_ok=True)

    def save_state(next_iter: int) -> None:
        assert ckpt_path is not None
        t0 = time.perf_counter()
        ck.save_checkpoint(ckpt_path, scene=scene, config=cfg, next_iter=next_iter, initial=initial,
                           current=current, optimizer=opt, history=history,
                           generators=terms.image.generators())
        timings["checkpoint"] += time.perf_counter() - t0

    n = cfg.iterations
    bar = tqdm(range(start_iter, n), total=n, initial=start_iter, disable=not cfg.progress,
               desc="optimize", leave=False, dynamic_ncols=True)
    for i in bar:
        record, img = _step(i, cfg, current, tgt, (w, h), render, terms, opt, colour_params, timings)
        history.append(record)
        bar.set_postfix(loss=f"{record['loss']:.4f}", img=f"{record['image']:.4f}")

        if snap_dir is not None and cfg.snapshot_every and i % cfg.snapshot_every == 0:
            t5 = time.perf_counter()
            save_png(snap_dir / f"iter_{i:04d}.png", image_to_uint8(img))
            timings["snapshot"] += time.perf_counter() - t5
        if ckpt_path is not None and cfg.checkpoint_every and (i + 1) % cfg.checkpoint_every == 0:
            save_state(i + 1)
        if callback is not None:
            callback(i, record)
    bar.close()

    for t in ck.state_tensors(current):
        t.requires_grad_(False)
    with torch.no_grad():
        t0 = time.perf_counter()
        final = render(current, w, h)
        timings["render"] += time.perf_counter() - t0
    if snap_dir is not None and cfg.snapshot_every:
        save_png(snap_dir / f"iter_{n:04d}.png", image_to_uint8(final))
        if cfg.gif:
            t5 = time.perf_counter()
            write_gif(snap_dir, snap_dir / "optimization.gif")
            timings["snapshot"] += time.perf_counter() - t5
    if ckpt_path is not None and cfg.checkpoint_every:
        save_state(n)
    timings["total"] = time.perf_counter() - t_start
    timings["iterations_run"] = float(n - start_iter)
    return OptimizeResult(
        scene=current, initial=initial, history=history, timings=timings,
        resumed_from=start_iter if state is not None else None,
        final_image=final[0].permute(1, 2, 0).numpy(),
    )
