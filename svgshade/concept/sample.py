"""Sampling customized images from a fine-tuned concept: "V* <prompt>, <flat-vector suffix>".

Every sample i uses its own generator seeded with ``seed + i``, so sample i is the same image
whatever K is, and a rerun reproduces the set.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

SUFFIX = "minimal flat 2d vector. no outlines. trending on artstation."
SCHEDULERS = {
    "dpm": "DPMSolverMultistepScheduler",  # the released code's choice
    "ddim": "DDIMScheduler",
    "pndm": "PNDMScheduler",  # SD-1.5's shipped default
    "euler": "EulerDiscreteScheduler",
    "euler_a": "EulerAncestralDiscreteScheduler",
    "ddpm": "DDPMScheduler",
}


@dataclass
class SampleConfig:
    """Sampling options; defaults: DPM-Solver++ (as the release), 50 steps, guidance 7.5."""

    samples: int = 8
    steps: int = 50
    scheduler: str = "dpm"
    guidance: float = 7.5
    seed: int = 0
    negative_prompt: str | None = None
    suffix: str = SUFFIX
    height: int | None = None  # None: the model's native size (512 for SD-1.5)
    width: int | None = None
    progress: bool = True

    def validate(self) -> None:
        if self.samples < 1:
            raise InputError(f"samples must be >= 1, got {self.samples}")
        if self.steps < 1:
            raise InputError(f"steps must be >= 1, got {self.steps}")
        if self.scheduler not in SCHEDULERS:
            raise InputError(f"unknown scheduler {self.scheduler!r}; choose one of {', '.join(SCHEDULERS)}")
        for v in (self.height, self.width):
            if v is not None and (v < 8 or v % 8):
                raise InputError(f"image sizes must be positive multiples of 8, got {v}")


def build_prompt(token: str, prompt: str, suffix: str = SUFFIX) -> str:
    """"V* <prompt>, <suffix>" (the paper's inference prompt)."""
    prompt = prompt.strip().rstrip(".,;")
    if not prompt:
        raise InputError("the prompt is empty")
    return f"{token} {prompt}, {suffix}" if suffix else f"{token} {prompt}"


def set_scheduler(pipe: Any, name: str) -> None:
    """Swap the pipeline's scheduler, keeping the model's noise schedule."""
    import diffusers

    if name not in SCHEDULERS:
        raise InputError(f"unknown scheduler {name!r}; choose one of {', '.join(SCHEDULERS)}")
    pipe.scheduler = getattr(diffusers, SCHEDULERS[name]).from_config(pipe.scheduler.config)


def load_concept_pipeline(sd_model: str | os.PathLike | None, concept_dir: str | os.PathLike,
                          *, device: str | None = None) -> tuple[Any, str]:
    """SD pipeline with the concept loaded (half precision on GPU); returns (pipe, V* text)."""
    from .finetune import half_dtype, load_concept, pick_device
    from .models import load_sd_pipeline

    device = pick_device(device)
    pipe = load_sd_pipeline(sd_model, device=device, dtype=half_dtype(device))
    token = load_concept(pipe, concept_dir)
    return pipe, token


def generate(pipe: Any, token: str, prompt: str, config: SampleConfig | None = None) -> list[np.ndarray]:
    """K uint8 RGB images [H, W, 3] for "V* prompt", sample i from seed ``seed + i``."""
    import torch
    from tqdm.auto import tqdm

    cfg = config or SampleConfig()
    cfg.validate()
    set_scheduler(pipe, cfg.scheduler)
    pipe.set_progress_bar_config(disable=True)
    text = build_prompt(token, prompt, cfg.suffix)
    bar = tqdm(total=cfg.samples * cfg.steps, desc="sample", unit="step", disable=not cfg.progress)

    def on_step(_pipe: Any, _i: int, _t: Any, kwargs: dict) -> dict:
        bar.update(1)
        return kwargs

    out: list[np.ndarray] = []
    try:
        for i in range(cfg.samples):
            gen = torch.Generator(device="cpu").manual_seed(cfg.seed + i)
            res = pipe(prompt=text, negative_prompt=cfg.negative_prompt, num_inference_steps=cfg.steps,
                       guidance_scale=cfg.guidance, generator=gen, height=cfg.height, width=cfg.width,
                       output_type="np", callback_on_step_end=on_step)
            img = np.asarray(res.images[0], dtype=np.float32)
            out.append((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8))
    finally:
        bar.close()
    return out


def save_samples(images: list[np.ndarray], folder: str | Path) -> list[Path]:
    """Write sample_XX.png atomically; return the paths."""
    from PIL import Image

    from ..fileio import atomic_write

    folder = Path(folder)
    paths = []
    for i, img in enumerate(images):
        p = folder / f"sample_{i:02d}.png"
        atomic_write(p, lambda tmp, img=img: Image.fromarray(img).save(tmp, format="PNG"))
        paths.append(p)
    return paths
