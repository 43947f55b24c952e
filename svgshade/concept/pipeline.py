"""Stage 1 end to end: exemplar + text prompt -> the customized raster image, RGBA.

Fine-tune (or reuse a concept), sample K images, rank them with CLIP, mask the background. Every
artefact lands in the work folder with a manifest; each stage records a hash of its inputs and
options, and a rerun skips a stage whose recorded hash matches and whose outputs are all there.

Work folder layout::

    concept/                  Custom Diffusion delta (unless --concept names one)
    samples/sample_XX.png     the K samples
    samples/scores.json       CLIP scores, order, the text scored
    chosen.png                the best sample (RGB)
    chosen_rgba.png, mask.png the best sample with its background in alpha
    manifest.json             per stage: key, outputs, details
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .background import foreground_mask, to_rgba
from .finetune import (
    FinetuneConfig,
    atomic_write_json,
    finetune,
    pick_device,
    read_concept_meta,
    render_exemplar,
)
from .sample import SampleConfig, save_samples

MANIFEST = "manifest.json"

# Measured by tools/bench_finetune.py on the 2-core CPU of the build machine (docs/concept.md):
# seconds per Custom Diffusion training step (UNet fwd+bwd with gradient checkpointing, plus the VAE
# encode) and per sampling step (UNet fwd, CFG batch 2), plus one VAE decode per sample, at 512².
CPU_TRAIN_STEP_S = 68.0  # 56.6 s UNet + 11.5 s VAE encode
CPU_SAMPLE_STEP_S = 52.0
CPU_VAE_DECODE_S = 25.0


def _sha(*parts: Any) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else json.dumps(p, sort_keys=True, default=str).encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _file_sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:20]


def _path_identity(path: str | os.PathLike | None) -> Any:
    """Path plus sizes/mtimes of what is in it (cheap change detection for a model folder)."""
    if path is None:
        return None
    p = Path(path)
    if not p.exists():
        return str(path)
    files = [p] if p.is_file() else sorted(f for f in p.rglob("*") if f.is_file())
    return [str(p.resolve())] + [(str(f.relative_to(p)) if f != p else f.name, f.stat().st_size,
                                  int(f.stat().st_mtime)) for f in files[:200]]


class _Manifest:
    """manifest.json of a work folder: stage -> {key, outputs, ...}; written atomically."""

    def __init__(self, work: Path) -> None:
        self.path = work / MANIFEST
        self.data: dict[str, Any] = {"version": 1, "stages": {}}
        if self.path.is_file():
            try:
                loaded = json.loads(self.path.read_text(encoding="utf-8"))
                if isinstance(loaded, dict) and isinstance(loaded.get("stages"), dict):
                    self.data = loaded
            except (OSError, ValueError):
                pass  # a damaged manifest only means every stage reruns

    def valid(self, stage: str, key: str, root: Path) -> dict[str, Any] | None:
        rec = self.data["stages"].get(stage)
        if not rec or rec.get("key") != key:
            return None
        if not all((root / o).exists() for o in rec.get("outputs", [])):
            return None
        return rec

    def record(self, stage: str, key: str, outputs: list[str], **extra: Any) -> None:
        self.data["stages"][stage] = {"key": key, "outputs": outputs, **extra}
        atomic_write_json(self.path, self.data)

    def note(self, **fields: Any) -> None:
        self.data.update(fields)
        atomic_write_json(self.path, self.data)


def _save_png(path: Path, img: np.ndarray) -> None:
    from PIL import Image

    from ..fileio import atomic_write

    atomic_write(path, lambda tmp: Image.fromarray(img).save(tmp, format="PNG"))


def _load_png(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _is_full_size(sd_model: str | os.PathLike | None) -> bool:
    from .models import resolve_sd_model

    try:
        cfg = json.loads((resolve_sd_model(sd_model) / "unet" / "config.json").read_text())
        return max(cfg.get("block_out_channels", [0])) >= 1280
    except (OSError, ValueError):
        return True


def cpu_estimate_s(finetune_steps: int, samples: int, steps: int) -> float:
    """Projected CPU seconds for stage 1 at 512² from the benchmark figures above."""
    return finetune_steps * CPU_TRAIN_STEP_S + samples * (steps * CPU_SAMPLE_STEP_S + CPU_VAE_DECODE_S)


def _concept_stage(man: _Manifest, work_dir: Path, exemplar: Any, concept: str | os.PathLike | None,
                   sd_model: str | os.PathLike | None, ft_cfg: FinetuneConfig, base: Any,
                   dev: str) -> tuple[Path, str]:
    """Stage 1a: the given concept, or the one trained (or resumed) in ``work_dir``; its folder and key."""
    if concept is not None:
        concept_dir = Path(concept)
        read_concept_meta(concept_dir)
        concept_key = _sha("given", [_file_sha(f) for f in sorted(concept_dir.iterdir()) if f.is_file()])
        man.record("concept", concept_key, [], concept_dir=str(concept_dir.resolve()), reused=True)
    else:
        concept_dir = work_dir / "concept"
        train_rgb = render_exemplar(exemplar, ft_cfg.image_size)
        _save_png(work_dir / "exemplar_train.png", train_rgb)
        cfg_d = {k: v for k, v in asdict(ft_cfg).items() if k != "progress"}
        concept_key = _sha("train", train_rgb.tobytes(), train_rgb.shape, base, cfg_d)
        rec = man.valid("concept", concept_key, work_dir)
        ok = rec is not None
        if ok:
            try:
                read_concept_meta(concept_dir)
            except Exception:  # noqa: BLE001 - damaged concept: retrain
                ok = False
        if not ok:
            res = finetune(train_rgb, sd_model, concept_dir, ft_cfg, device=dev)
            res.models = None  # free the training copy before sampling loads the pipeline
            man.record("concept", concept_key, ["concept/concept.json", "concept/" + _attn_name(),
                                                "exemplar_train.png"],
                       final_loss=float(np.mean(res.losses[-10:])), seconds=res.seconds)
    return concept_dir, concept_key


def _rank_stage(man: _Manifest, work_dir: Path, images: list[np.ndarray], files: list[str], prompt: str,
                clip_model: str | os.PathLike | None, s_cfg: SampleConfig, samples_key: str,
                dev: str) -> str:
    """Stage 1c: rank the samples by CLIP (or keep sample 0), write scores.json and chosen.png; its key."""
    rank_key = _sha("rank", samples_key, _path_identity(clip_model))
    rec = man.valid("rank", rank_key, work_dir)
    if rec is None:
        if clip_model is None:
            if s_cfg.samples > 1:
                warnings.warn("no CLIP model given (--clip-model): keeping sample 0 without ranking",
                              RuntimeWarning, stacklevel=3)
            scores: list[float | None] = [None] * len(images)
            order = list(range(len(images)))
            text = prompt.strip()
        else:
            from ..models.clip import load_clip
            from .rank import rank_samples

            ranking = rank_samples(images, prompt, load_clip(clip_model, device=dev))
            scores, order, text = list(ranking.scores), ranking.order, ranking.text
        atomic_write_json(work_dir / "samples" / "scores.json", {
            "text": text, "clip_model": None if clip_model is None else str(clip_model),
            "scores": {f: s for f, s in zip(files, scores, strict=True)}, "order": [files[i] for i in order]})
        _save_png(work_dir / "chosen.png", images[order[0]])
        man.record("rank", rank_key, ["samples/scores.json", "chosen.png"], chosen=files[order[0]],
                   score=scores[order[0]])
    return rank_key


def prompt_to_image(exemplar: Any, prompt: str, *, sd_model: str | os.PathLike | None = None,
                    clip_model: str | os.PathLike | None = None, samples: int = 8, steps: int = 50,
                    concept: str | os.PathLike | None = None, work: str | os.PathLike | None = None,
                    seed: int = 0, negative_prompt: str | None = None, device: str | None = None,
                    finetune_config: FinetuneConfig | None = None,
                    sample_config: SampleConfig | None = None, background: str = "auto",
                    progress: bool = True) -> np.ndarray:
    """The customized raster image for ``prompt``: [H, W, 4] float RGBA in [0, 1], background in alpha.

    ``exemplar`` is a Scene, an SVG path or a rendered [H, W, 3|4] image. ``concept`` reuses a saved
    concept instead of fine-tuning. ``work`` keeps every artefact (a temporary folder when None).
    """
    from .models import model_identity

    if not isinstance(prompt, str) or not prompt.strip():
        raise InputError("the prompt is empty")
    ft_cfg = replace(finetune_config or FinetuneConfig(), seed=seed, progress=progress)
    s_cfg = replace(sample_config or SampleConfig(), samples=samples, steps=steps, seed=seed,
                    negative_prompt=negative_prompt, progress=progress)
    ft_cfg.validate()
    s_cfg.validate()
    work_dir = Path(work) if work is not None else Path(tempfile.mkdtemp(prefix="svgshade-concept-"))
    if work_dir.exists() and not work_dir.is_dir():
        raise InputError(f"work folder {work_dir} exists and is not a folder")
    work_dir.mkdir(parents=True, exist_ok=True)
    man = _Manifest(work_dir)
    dev = pick_device(device)
    base = model_identity(sd_model)  # raises ModelNotFoundError early, before any work

    if dev == "cpu" and _is_full_size(sd_model):
        ft_steps = 0 if concept is not None else ft_cfg.steps
        est = cpu_estimate_s(ft_steps, s_cfg.samples, s_cfg.steps)
        warnings.warn(
            f"no GPU: stage 1 runs on the CPU, expect about {est / 3600:.1f} h "
            f"({ft_steps} fine-tuning steps, {s_cfg.samples} samples x {s_cfg.steps} steps; "
            "figures from tools/bench_finetune.py, docs/concept.md). A CUDA GPU takes minutes.",
            RuntimeWarning, stacklevel=2)

    # -- concept -----------------------------------------------------------------------------
    concept_dir, concept_key = _concept_stage(man, work_dir, exemplar, concept, sd_model, ft_cfg, base, dev)

    # -- samples -----------------------------------------------------------------------------
    s_d = {k: v for k, v in asdict(s_cfg).items() if k != "progress"}
    samples_key = _sha("samples", concept_key, base, prompt.strip(), s_d)
    files = [f"samples/sample_{i:02d}.png" for i in range(s_cfg.samples)]
    if man.valid("samples", samples_key, work_dir) is None:
        from .sample import build_prompt, generate, load_concept_pipeline

        pipe, token = load_concept_pipeline(sd_model, concept_dir, device=dev)
        images = generate(pipe, token, prompt, s_cfg)
        del pipe
        save_samples(images, work_dir / "samples")
        man.record("samples", samples_key, files, prompt=build_prompt(token, prompt, s_cfg.suffix),
                   negative_prompt=negative_prompt)
    images = [_load_png(work_dir / f) for f in files]

    # -- rank --------------------------------------------------------------------------------
    rank_key = _rank_stage(man, work_dir, images, files, prompt, clip_model, s_cfg, samples_key, dev)
    chosen = _load_png(work_dir / "chosen.png")

    # -- background ----------------------------------------------------------------------------
    mask_key = _sha("mask", rank_key, background, _file_sha(work_dir / "chosen.png"))
    if man.valid("mask", mask_key, work_dir) is None:
        mask, method = foreground_mask(chosen, background)  # type: ignore[arg-type]
        _save_png(work_dir / "mask.png", (mask.astype(np.uint8) * 255))
        rgba = to_rgba(chosen, mask)
        _save_png(work_dir / "chosen_rgba.png", (rgba * 255 + 0.5).astype(np.uint8))
        man.record("mask", mask_key, ["mask.png", "chosen_rgba.png"], method=method)
    mask = _load_mask(work_dir / "mask.png")
    man.note(prompt=prompt, base_model=base, device=dev)
    return to_rgba(chosen, mask)


def _attn_name() -> str:
    from .finetune import ATTN_WEIGHTS

    return ATTN_WEIGHTS


def _load_mask(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("L")) > 127
