"""``customize``: alignment then optimization, every artefact in a work folder (:mod:`.workdir`).

``customize`` reads as its steps: check the inputs and the config, load what the loss needs,
the initial Scene (aligned, or taken back from the work folder), the reclaim step, the repair
step (opt-in), the optimization, the metrics, the report and the files. Its settings are one
:class:`~svgshade.config.CustomizeConfig`.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import torch

from .config import CustomizeConfig
from .errors import InputError, SvgshadeError
from .fileio import atomic_write_png, contact_sheet
from .images import prepare_target, to_rgb, working_size
from .optimize.optimizer import OptimizeConfig, OptimizeResult, optimize
from .optimize.reclaim import ReclaimConfig
from .scene import Scene
from .workdir import WorkFolder, check_work_folder, input_key, prepare_work_folder

RenderFn = Callable[[Scene, int, int], torch.Tensor]

__all__ = ["CustomizeConfig", "CustomizeResult", "check_work_folder", "customize", "prepare_work_folder",
           "render_rgb", "run_alignment", "target_from_prompt"]


@dataclass
class CustomizeResult:
    scene: Scene
    initial: Scene
    report: dict[str, Any]
    files: dict[str, str] = field(default_factory=dict)
    optimization: OptimizeResult | None = None


def render_rgb(scene: Scene, size: int, *, backend: str = "shader", render_fn: RenderFn | None = None,
               background: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """[H, W, 3] float RGB of ``scene`` at working size ``size``, over ``background``."""
    w, h = working_size(scene, size)
    with torch.no_grad():
        if render_fn is None:
            from . import render

            img = render(scene, w, h, background=background, backend=backend)
        else:
            img = render_fn(scene, w, h)
        return to_rgb(img, background)[0].permute(1, 2, 0).numpy()


def run_alignment(exemplar: Scene, target: np.ndarray, *, features: str = "weightfree",
                  dino_model: str | os.PathLike[str] | None = None,
                  options: Any = None) -> tuple[Scene, Any]:
    """``svgshade.align.align`` with ``options`` (an AlignOptions; see ``config.set_align_option``);
    returns (Scene, AlignReport)."""
    from .align.align import align

    kwargs: dict[str, Any] = {"features": features, "options": options}
    if dino_model is not None:
        kwargs["dino_model"] = dino_model
    return align(exemplar, target, **kwargs)


def target_from_prompt(exemplar: Scene, config: CustomizeConfig, work: os.PathLike[str]) -> np.ndarray:
    """Prompt mode: the customized image sampled from the exemplar's concept (stage 1), kept as
    ``target.png`` in the work folder."""
    from .concept import pipeline as concept

    c = config.concept
    work = FsPath(work)
    target = concept.prompt_to_image(
        exemplar, config.prompt, sd_model=c.sd_model, clip_model=config.clip_model, samples=c.samples,
        steps=c.steps, concept=c.concept, work=work / "concept", seed=config.seed,
        negative_prompt=c.negative_prompt, device=c.device,
    )
    atomic_write_png(work / "target.png", np.asarray(target, dtype=np.float32))
    return target


def customize(exemplar: Scene, target: np.ndarray, config: CustomizeConfig | None = None, *,
              initial: Scene | None = None, clip: Any = None,
              render_fn: RenderFn | None = None) -> CustomizeResult:
    """Align ``exemplar`` on ``target`` ([H, W, 3|4] float in [0, 1]) and optimize the result.

    ``initial`` skips alignment and optimizes that Scene instead (the "no alignment" baseline
    passes the exemplar). ``clip`` is an already loaded CLIP model; otherwise
    ``config.clip_model`` is loaded when the clip loss or the CLIP metrics need it.
    ``render_fn(scene, W, H)`` replaces ``svgshade.render`` in the optimization and the
    contact sheet. With ``config.reclaim.enabled``, exemplar paths the alignment left out are
    taken back where a free optimization of the exemplar lands them on a traced region
    (:mod:`svgshade.optimize.reclaim`); it costs one more optimization and runs only when the
    initial Scene has both traced paths and left-out ones. With ``config.repair.enabled`` (off by
    default), regions the render still gets wrong after ``config.repair.at`` of the iterations,
    that no path explains, become traced paths and the optimization restarts from the repaired
    Scene; where nothing is added it goes on from where the probe stood
    (:mod:`svgshade.optimize.repair`, docs/repair.md).
    """
    config = config if config is not None else CustomizeConfig()
    t_all = time.perf_counter()
    timings: dict[str, Any] = {}
    target = _check_inputs(exemplar, target, config)
    work = WorkFolder(config.work) if config.work is not None else None
    weights, clip = _loss_and_clip(config, clip, timings)

    t0 = time.perf_counter()
    key = input_key(initial if initial is not None else exemplar, target,
                    config.resume_settings(weights, initial=initial is not None))
    saved, resume = _saved_alignment(work, key, config.resume)
    init_scene, align_report = _initial_scene(exemplar, target, config, initial, saved, work, key)
    timings["align"] = time.perf_counter() - t0
    if not init_scene.paths:
        raise InputError("alignment produced no paths (is the target image empty?)")

    cfg = config.optimize_config(weights, checkpoints=work is not None)
    reclaimed: list[dict[str, Any]] = []
    if saved is not None and "reclaimed" in saved:
        reclaimed = saved["reclaimed"]  # init_scene is already the merged Scene
    elif config.reclaim.enabled:
        t0 = time.perf_counter()
        init_scene, reclaimed = _reclaim(exemplar, init_scene, target, cfg, render_fn, config.reclaim)
        timings["reclaim"] = time.perf_counter() - t0
        if work is not None:  # a resumed run takes these back instead of a second free run
            work.save_aligned(init_scene, align_report, key, reclaimed=reclaimed)
    repaired: list[dict[str, Any]] = []
    checkpoint = work.checkpoint if work is not None else None
    from_probe = False
    with tempfile.TemporaryDirectory(prefix="svgshade-probe-") as probe_dir:
        if saved is not None and "repaired" in saved:
            init_scene, repaired = saved["scene"], saved["repaired"]  # the repaired Scene (initial= too)
        elif config.repair.enabled:
            t0 = time.perf_counter()
            ck = checkpoint or FsPath(probe_dir) / "probe.pt"

            def record(scene: Scene, found: list[dict[str, Any]]) -> None:
                if work is not None:  # a resumed run takes the repaired Scene back (before the probe's state)
                    work.save_aligned(scene, align_report, key, reclaimed=reclaimed, repaired=found)

            init_scene, repaired, resumable = _repair(init_scene, target, cfg, clip, render_fn, config, ck,
                                                      record)
            if resumable:  # nothing added: the optimization goes on from the probe's state
                checkpoint, resume, from_probe = ck, True, True
            timings["repair"] = time.perf_counter() - t0
        snapshots = work.snapshots if (work is not None and config.snapshot_every) else None
        opt = optimize(init_scene, target, config=cfg, clip=clip, checkpoint=checkpoint, resume=resume,
                       snapshots=snapshots, render_fn=render_fn)
    if from_probe and opt.resumed_from is not None:  # the probe's iterations ran in this call too
        # (the loop's timings cover only the resumed part: keep its count for per-iteration figures)
        opt.timings["iterations_timed"] = opt.timings["iterations_run"]
        opt.timings["iterations_run"] += opt.resumed_from
        opt.resumed_from = None
    timings["optimize"] = opt.timings

    t0 = time.perf_counter()
    metric_values = _metrics(exemplar, opt.scene, target, config, clip) if config.metrics else {}
    timings["metrics"] = time.perf_counter() - t0
    report: dict[str, Any] = {
        "config": dataclasses.asdict(cfg),
        "features": config.features if initial is None else None,
        "paths": {"exemplar": len(exemplar.paths), "initial": len(init_scene.paths),
                  "result": len(opt.scene.paths)},
        "alignment": align_report,
        "reclaimed": reclaimed,
        "repaired": repaired,
        "metrics": metric_values,
        "resumed_from": opt.resumed_from,
        "loss": {"first": opt.history[0] if opt.history else None,
                 "last": opt.history[-1] if opt.history else None,
                 "curve": [round(r["loss"], 6) for r in opt.history]},
        "prompt": config.prompt,
    }
    files: dict[str, str] = {}
    if work is not None:
        t0 = time.perf_counter()
        files.update(_write_outputs(work, exemplar, target, init_scene, opt, cfg, config, render_fn))
        timings["write"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    report["timings"] = timings
    report["files"] = files
    if work is not None:
        files["report"] = str(work.path / "report.json")
        work.write_report(report)
    return CustomizeResult(scene=opt.scene, initial=opt.initial, report=report, files=files, optimization=opt)


def _check_inputs(exemplar: Scene, target: np.ndarray, config: CustomizeConfig) -> np.ndarray:
    """The target as float32; InputError for bad inputs or settings, before anything is written."""
    target = np.asarray(target, dtype=np.float32)
    if target.ndim != 3 or target.shape[-1] not in (3, 4) or min(target.shape[:2]) < 2:
        raise InputError(f"target must be an [H, W, 3|4] image, got shape {target.shape}")
    if not exemplar.paths:
        raise InputError("the exemplar has no paths to customize")
    config.validate()
    return target


def _loss_and_clip(config: CustomizeConfig, clip: Any,
                   timings: dict[str, Any]) -> tuple[dict[str, float], Any]:
    """The loss weights and the CLIP model they (or the metrics) use, loaded once."""
    from .optimize.losses import parse_loss_spec

    weights = parse_loss_spec(config.loss)
    if clip is None and config.clip_model is not None:
        from .models.clip import load_clip

        t0 = time.perf_counter()
        clip = load_clip(config.clip_model)
        timings["load_clip"] = time.perf_counter() - t0
    if weights.get("clip") and clip is None:
        raise InputError("the clip loss needs CLIP weights: pass --clip-model PATH")
    return weights, clip


def _saved_alignment(work: WorkFolder | None, key: str, resume: bool) -> tuple[dict[str, Any] | None, bool]:
    """(the work folder's saved alignment of this run, whether to resume the optimizer): a
    folder holding another run's files starts over (our own files only are replaced)."""
    saved = work.load_aligned() if (resume and work is not None) else None
    if saved is not None and saved.get("key") != key:
        return None, False
    return saved, resume


def _initial_scene(exemplar: Scene, target: np.ndarray, config: CustomizeConfig, initial: Scene | None,
                   saved: dict[str, Any] | None, work: WorkFolder | None, key: str) -> tuple[Scene, Any]:
    """Stage 2: the Scene to optimize and the alignment's report (saved for a resumed run)."""
    if initial is not None:
        scene, report = initial.clone(), {"skipped": "initial Scene given"}
        if work is not None and saved is None:
            work.save_aligned(scene, report, key)
        return scene, report
    if saved is not None:
        return saved["scene"], saved["report"]
    scene, report = run_alignment(exemplar, target, features=config.features, dino_model=config.dino_model,
                                  options=config.align_options())
    if work is not None:
        work.save_aligned(scene, report, key)
    return scene, report


def _reclaim(exemplar: Scene, init_scene: Scene, target: np.ndarray, cfg: OptimizeConfig,
             render_fn: RenderFn | None, rc_cfg: ReclaimConfig) -> tuple[Scene, list[dict[str, Any]]]:
    """The initial Scene with left-out exemplar paths taken back, and what was taken back
    (:mod:`svgshade.optimize.reclaim`)."""
    from .optimize import reclaim as rc

    if not (rc.traced(init_scene) and rc.left_out(init_scene, exemplar)):
        return init_scene, []
    iterations = cfg.iterations if rc_cfg.iterations is None else rc_cfg.iterations
    size = cfg.size if rc_cfg.size is None else rc_cfg.size
    free_cfg = dataclasses.replace(cfg, iterations=int(iterations), size=int(size), checkpoint_every=0,
                                   snapshot_every=0, gif=False)
    free = optimize(exemplar, target, config=free_cfg, render_fn=render_fn).scene
    w, h = working_size(init_scene, cfg.size)
    merged, found = rc.reclaim(init_scene, free, exemplar, width=w, height=h, min_iou=rc_cfg.min_iou,
                               max_delta_e=rc_cfg.max_delta_e)
    return merged, [dataclasses.asdict(r) for r in found]


def _repair(init_scene: Scene, target: np.ndarray, cfg: OptimizeConfig, clip: Any, render_fn: RenderFn | None,
            config: CustomizeConfig, checkpoint: FsPath,
            on_result: Callable[[Scene, list[dict[str, Any]]], None] | None = None
            ) -> tuple[Scene, list[dict[str, Any]], bool]:
    """(the initial Scene with the repair's paths, what was added, whether ``checkpoint`` holds
    the probe's state to resume from) (:func:`svgshade.optimize.repair.repair_run`)."""
    from .optimize.repair import repair_run

    return repair_run(init_scene, target, cfg, render_fn=render_fn, clip=clip, options=config.repair,
                      checkpoint=checkpoint, on_result=on_result)


def _metrics(exemplar: Scene, result: Scene, target: np.ndarray, config: CustomizeConfig,
             clip: Any) -> dict[str, Any]:
    """The metrics of the result (reported absent when the module or its models are missing)."""
    try:
        from .metrics import compute_metrics

        return dict(compute_metrics(exemplar, result, target, prompt=config.prompt, clip=clip,
                                    size=config.size, backend=config.backend))
    except ImportError as exc:
        return {"absent": f"svgshade.metrics unavailable: {exc}"}
    except SvgshadeError as exc:
        return {"absent": str(exc)}


def _write_outputs(work: WorkFolder, exemplar: Scene, target: np.ndarray, init_scene: Scene,
                   opt: OptimizeResult, cfg: OptimizeConfig, config: CustomizeConfig,
                   render_fn: RenderFn | None) -> dict[str, str]:
    """result.svg, initial.svg and the contact sheet; returns their names."""
    from .svg import save_svg

    size, backend = config.size, config.backend
    files = {"result": str(save_svg(opt.scene, work.path / "result.svg")),
             "initial": str(save_svg(opt.initial, work.path / "initial.svg"))}
    w, h = working_size(init_scene, size)
    panels = [
        ("exemplar", render_rgb(exemplar, size, backend=backend, render_fn=render_fn)),
        ("target", prepare_target(target, w, h, cfg.background)[0].permute(1, 2, 0).numpy()),
        ("initial", render_rgb(opt.initial, size, backend=backend, render_fn=render_fn)),
        ("result", opt.final_image if opt.final_image is not None else
         render_rgb(opt.scene, size, backend=backend, render_fn=render_fn)),
    ]
    contact_sheet(panels, work.path / "contact.png", cell=size)
    files["contact"] = str(work.path / "contact.png")
    if config.snapshot_every:
        files["snapshots"] = str(work.snapshots)
    return files
