"""Stage 1: Custom Diffusion concept fine-tuning, sampling, CLIP ranking and background masking.

Heavy imports (torch, diffusers) happen inside the functions, so importing this package is cheap.
"""

from __future__ import annotations

from typing import Any

_LAZY = {
    "finetune": ("svgshade.concept.finetune", "finetune"),
    "FinetuneConfig": ("svgshade.concept.finetune", "FinetuneConfig"),
    "load_concept": ("svgshade.concept.finetune", "load_concept"),
    "SampleConfig": ("svgshade.concept.sample", "SampleConfig"),
    "generate": ("svgshade.concept.sample", "generate"),
    "rank_samples": ("svgshade.concept.rank", "rank_samples"),
    "foreground_mask": ("svgshade.concept.background", "foreground_mask"),
    "prompt_to_image": ("svgshade.concept.pipeline", "prompt_to_image"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'svgshade.concept' has no attribute {name!r}")


__all__ = sorted(_LAZY)
