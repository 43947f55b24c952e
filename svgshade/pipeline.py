"""``customize``: alignment then optimization, with every artefact in a work folder.

The work folder gets ``result.svg``, ``initial.svg`` (the aligned Scene before optimization),
``contact.png`` (exemplar | target | initial | result), ``report.json`` (matches, metrics,
timings, the loss curve), ``checkpoint.pt`` and, on request, ``snapshots/``. A folder is only
reused when it carries the ``.svgshade-work`` marker this module writes; any other non-empty
folder is refused so that nothing of the user's is overwritten. Every file is written atomically.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import torch

from .errors import InputError, SvgshadeError
from .optimize.optimizer import (
    OptimizeConfig,
    OptimizeResult,
    atomic_write_bytes,
    contact_sheet,
    optimize,
    prepare_target,
    to_rgb,
    working_size,
)
from .scene import Scene

MARKER = ".svgshade-work"
RECLAIM_OPTIONS = ("min_iou", "max_delta_e", "iterations", "size")  # reclaim(), then the free run's
WORK_FILES = {
    MARKER, "result.svg", "initial.svg", "contact.png", "report.json", "checkpoint.pt", "aligned.pt",
    "target.png", "snapshots", "concept",
}


@dataclass
class CustomizeResult:
    scene: Scene
    initial: Scene
    report: dict[str, Any]
    files: dict[str, str] = field(default_factory=dict)
    optimization: OptimizeResult | None = None


def check_work_folder(work: str | os.PathLike[str]) -> FsPath:
    """Raise InputError unless ``work`` is new, empty, or a work folder svgshade made."""
    path = FsPath(work)
    if path.exists() and not path.is_dir():
        raise InputError(f"work folder {path} exists and is not a folder")
    if path.is_dir():
        entries = {p.name for p in path.iterdir()}
        if entries and MARKER not in entries:
            raise InputError(f"work folder {path} already holds other files; name an empty or new folder")
        foreign = sorted(e for e in entries - WORK_FILES if not e.startswith("."))
        if foreign:
            names = ", ".join(foreign[:3])
            raise InputError(f"work folder {path} holds files svgshade did not write: {names}")
    return path


def prepare_work_folder(work: str | os.PathLike[str]) -> FsPath:
    """Check ``work`` (see :func:`check_work_folder`), create it and mark it as ours."""
    path = check_work_folder(work)
    path.mkdir(parents=True, exist_ok=True)
    if not (path / MARKER).exists():
        atomic_write_bytes(path / MARKER, b"svgshade customize work folder\n")
    return path


def _jsonable(obj: Any) -> Any:
    """Best-effort JSON form of reports (dataclasses, numpy, tensors, paths)."""
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return _jsonable(obj.to_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return _jsonable(obj.detach().cpu().tolist())
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, Scene):
        return {"paths": len(obj.paths)}
    return repr(obj)


def write_json(path: FsPath, data: Any) -> None:
    atomic_write_bytes(path, (json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n").encode())


def render_rgb(scene: Scene, size: int, *, backend: str = "shader",
               render_fn: Callable[[Scene, int, int], torch.Tensor] | None = None,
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
                  options: dict[str, Any] | None = None) -> tuple[Scene, Any]:
    """``svgshade.align.align`` with the CLI's options; returns (Scene, AlignReport)."""
    from .align.align import align

    kwargs: dict[str, Any] = dict(options or {})
    kwargs["features"] = features
    if dino_model is not None:
        kwargs["dino_model"] = dino_model
    return align(exemplar, target, **kwargs)


def input_key(exemplar: Scene, target: np.ndarray, settings: dict[str, Any]) -> str:
    """A digest of what a run depends on, so that a work folder is only resumed for the same run."""
    import hashlib

    h = hashlib.sha256()
    h.update(np.ascontiguousarray(target, dtype=np.float32).tobytes())
    h.update(repr(target.shape).encode())
    for p in exemplar.paths:
        h.update(p.points.detach().cpu().numpy().astype(np.float32).tobytes())
        if p.fill is not None:
            h.update(p.fill.detach().cpu().numpy().astype(np.float32).tobytes())
    h.update(json.dumps(_jsonable(settings), sort_keys=True).encode())
    return h.hexdigest()


def _save_scene_pt(path: FsPath, scene: Scene, report: Any, key: str, **extra: Any) -> None:
    import io

    buf = io.BytesIO()
    torch.save({"scene": scene, "report": _jsonable(report), "key": key, **extra}, buf)
    atomic_write_bytes(path, buf.getvalue())


def _reclaim(exemplar: Scene, init_scene: Scene, target: np.ndarray, cfg: OptimizeConfig,
             render_fn: Callable[[Scene, int, int], torch.Tensor] | None,
             options: dict[str, Any]) -> tuple[Scene, list[dict[str, Any]]]:
    """The initial Scene with left-out exemplar paths taken back, and what was taken back
    (:mod:`svgshade.optimize.reclaim`)."""
    from .optimize import reclaim as rc

    if not (rc.traced(init_scene) and rc.left_out(init_scene, exemplar)):
        return init_scene, []
    free_cfg = dataclasses.replace(cfg, iterations=int(options.pop("iterations", cfg.iterations)),
                                   size=int(options.pop("size", cfg.size)), checkpoint_every=0,
                                   snapshot_every=0, gif=False)
    free = optimize(exemplar, target, config=free_cfg, render_fn=render_fn).scene
    w, h = working_size(init_scene, cfg.size)
    merged, found = rc.reclaim(init_scene, free, exemplar, width=w, height=h, **options)
    return merged, [dataclasses.asdict(r) for r in found]


def customize(
    exemplar: Scene,
    target: np.ndarray,
    *,
    work: str | os.PathLike[str] | None = None,
    iterations: int = 200,
    size: int = 224,
    features: str = "weightfree",
    dino_model: str | os.PathLike[str] | None = None,
    loss: str | dict[str, float] = "pyramid",
    clip_model: str | os.PathLike[str] | None = None,
    clip: Any = None,
    backend: str = "shader",
    seed: int = 0,
    checkpoint_every: int = 25,
    resume: bool = True,
    snapshot_every: int = 0,
    gif: bool = False,
    progress: bool = True,
    prompt: str | None = None,
    initial: Scene | None = None,
    align_options: dict[str, Any] | None = None,
    optimize_options: dict[str, Any] | None = None,
    metrics: bool = True,
    render_fn: Callable[[Scene, int, int], torch.Tensor] | None = None,
    reclaim: bool = False,
    reclaim_options: dict[str, Any] | None = None,
) -> CustomizeResult:
    """Align ``exemplar`` on ``target`` ([H, W, 3|4] float in [0, 1]) and optimize the result.

    ``initial`` skips alignment and optimizes that Scene instead (the "no alignment" baseline
    passes the exemplar). ``clip`` is an already loaded CLIP model; otherwise ``clip_model`` is
    loaded when the clip loss or the CLIP metrics need it. ``align_options`` and
    ``optimize_options`` are passed through to ``align`` and :class:`OptimizeConfig`. With
    ``reclaim``, exemplar paths the alignment left out are taken back where a free optimization
    of the exemplar lands them on a traced region (:mod:`svgshade.optimize.reclaim`; options
    ``min_iou``, ``max_delta_e``, and ``iterations`` / ``size`` of the free run). It costs one more
    optimization, and runs only when the initial Scene has both traced paths and left-out ones.
    Off by default: it keeps more exemplar paths but costs some smoothness and shape similarity
    (measured in docs/optimization.md, "Reclaiming left-out paths").
    """
    t_all = time.perf_counter()
    timings: dict[str, Any] = {}
    target = np.asarray(target, dtype=np.float32)
    if target.ndim != 3 or target.shape[-1] not in (3, 4) or min(target.shape[:2]) < 2:
        raise InputError(f"target must be an [H, W, 3|4] image, got shape {target.shape}")
    if not exemplar.paths:
        raise InputError("the exemplar has no paths to customize")
    unknown = set(reclaim_options or {}) - set(RECLAIM_OPTIONS)
    if unknown:  # checked before any work: a typo should not cost an alignment and a free run
        raise InputError(f"unknown reclaim options {sorted(unknown)}: {', '.join(RECLAIM_OPTIONS)}")
    work_dir = prepare_work_folder(work) if work is not None else None

    from .optimize.losses import parse_loss_spec

    weights = parse_loss_spec(loss)
    if clip is None and clip_model is not None:
        from .models.clip import load_clip

        t0 = time.perf_counter()
        clip = load_clip(clip_model)
        timings["load_clip"] = time.perf_counter() - t0
    if weights.get("clip") and clip is None:
        raise InputError("the clip loss needs CLIP weights: pass --clip-model PATH")

    # Stage 2: alignment (reused from the work folder when resuming).
    t0 = time.perf_counter()
    align_report: Any = None
    aligned_pt = work_dir / "aligned.pt" if work_dir is not None else None
    key = input_key(initial if initial is not None else exemplar, target,
                    {"features": features, "size": size, "backend": backend, "align": align_options,
                     "initial": initial is not None, "iterations": iterations, "loss": weights,
                     "optimize": optimize_options, "seed": seed, "reclaim": reclaim,
                     "reclaim_options": reclaim_options})
    saved = None
    if resume and aligned_pt is not None and aligned_pt.exists():
        saved = torch.load(aligned_pt, map_location="cpu", weights_only=False)
        if saved.get("key") != key:
            saved = None  # a run for other inputs: start over (our own files only are replaced)
            resume = False
    if initial is not None:
        init_scene, align_report = initial.clone(), {"skipped": "initial Scene given"}
        if aligned_pt is not None and saved is None:
            _save_scene_pt(aligned_pt, init_scene, align_report, key)
    elif saved is not None:
        init_scene, align_report = saved["scene"], saved["report"]
    else:
        a_opts = {"size": size, "backend": backend, **(align_options or {})}
        init_scene, align_report = run_alignment(exemplar, target, features=features, dino_model=dino_model,
                                                 options=a_opts)
        if aligned_pt is not None:
            _save_scene_pt(aligned_pt, init_scene, align_report, key)
    timings["align"] = time.perf_counter() - t0
    if not init_scene.paths:
        raise InputError("alignment produced no paths (is the target image empty?)")

    # Stage 3: optimization.
    cfg = OptimizeConfig(iterations=iterations, size=size, loss=weights, backend=backend, seed=seed,
                         checkpoint_every=checkpoint_every if work_dir is not None else 0,
                         snapshot_every=snapshot_every, gif=gif, progress=progress)
    if optimize_options:
        cfg = dataclasses.replace(cfg, **optimize_options)
    reclaimed: list[dict[str, Any]] = []
    if saved is not None and "reclaimed" in saved:
        reclaimed = saved["reclaimed"]  # init_scene is already the merged Scene
    elif reclaim:
        t0 = time.perf_counter()
        init_scene, reclaimed = _reclaim(exemplar, init_scene, target, cfg, render_fn,
                                         dict(reclaim_options or {}))
        timings["reclaim"] = time.perf_counter() - t0
        if aligned_pt is not None:  # a resumed run takes these back instead of a second free run
            _save_scene_pt(aligned_pt, init_scene, align_report, key, reclaimed=reclaimed)
    opt = optimize(
        init_scene, target, config=cfg, clip=clip,
        checkpoint=work_dir / "checkpoint.pt" if work_dir is not None else None, resume=resume,
        snapshots=(work_dir / "snapshots") if (work_dir is not None and snapshot_every) else None,
        render_fn=render_fn,
    )
    timings["optimize"] = opt.timings
    result = opt.scene

    # Metrics (E2's module; reported absent when it or its models are missing).
    t0 = time.perf_counter()
    metric_values: dict[str, Any] = {}
    if metrics:
        try:
            from .metrics import compute_metrics

            metric_values = dict(compute_metrics(exemplar, result, target, prompt=prompt, clip=clip,
                                                 size=size, backend=backend))
        except ImportError as exc:
            metric_values = {"absent": f"svgshade.metrics unavailable: {exc}"}
        except SvgshadeError as exc:
            metric_values = {"absent": str(exc)}
    timings["metrics"] = time.perf_counter() - t0

    files: dict[str, str] = {}
    report: dict[str, Any] = {
        "config": dataclasses.asdict(cfg),
        "features": features if initial is None else None,
        "paths": {"exemplar": len(exemplar.paths), "initial": len(init_scene.paths),
                  "result": len(result.paths)},
        "alignment": align_report,
        "reclaimed": reclaimed,
        "metrics": metric_values,
        "resumed_from": opt.resumed_from,
        "loss": {"first": opt.history[0] if opt.history else None,
                 "last": opt.history[-1] if opt.history else None,
                 "curve": [round(r["loss"], 6) for r in opt.history]},
        "prompt": prompt,
    }
    if work_dir is not None:
        from .svg import save_svg

        t0 = time.perf_counter()
        files["result"] = str(save_svg(result, work_dir / "result.svg"))
        files["initial"] = str(save_svg(opt.initial, work_dir / "initial.svg"))
        w, h = working_size(init_scene, size)
        panels = [
            ("exemplar", render_rgb(exemplar, size, backend=backend, render_fn=render_fn)),
            ("target", prepare_target(target, w, h, cfg.background)[0].permute(1, 2, 0).numpy()),
            ("initial", render_rgb(opt.initial, size, backend=backend, render_fn=render_fn)),
            ("result", opt.final_image if opt.final_image is not None else
             render_rgb(result, size, backend=backend, render_fn=render_fn)),
        ]
        contact_sheet(panels, work_dir / "contact.png", cell=size)
        files["contact"] = str(work_dir / "contact.png")
        if snapshot_every:
            files["snapshots"] = str(work_dir / "snapshots")
        timings["write"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    report["timings"] = timings
    report["files"] = files
    if work_dir is not None:
        files["report"] = str(work_dir / "report.json")
        write_json(work_dir / "report.json", report)
    return CustomizeResult(scene=result, initial=opt.initial, report=report, files=files, optimization=opt)
