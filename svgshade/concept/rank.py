"""Ranking the K samples by CLIP ViT-B/32 text-image similarity with the user's prompt.

Sampling does not always follow the prompt, so the paper keeps the sample most consistent with it.
The CLIP model is loaded by :func:`svgshade.models.clip.load_clip` from a local path; any object
with ``image_text_similarity(images [B,3,H,W] float in [0,1], texts) -> [B, T]`` works.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..errors import InputError


class SimilarityModel(Protocol):
    def image_text_similarity(self, images: Any, texts: Sequence[str]) -> Any: ...


@dataclass
class Ranking:
    scores: list[float]  # per sample, in sample order
    order: list[int]  # sample indices, best first
    text: str

    @property
    def best(self) -> int:
        return self.order[0]


def _to_tensor(images: Sequence[np.ndarray]) -> Any:
    import torch

    arrs = []
    for img in images:
        a = np.asarray(img)
        if a.ndim != 3 or a.shape[2] not in (3, 4):
            raise InputError(f"sample images must be [H, W, 3|4], got shape {a.shape}")
        a = a.astype(np.float32) / (255.0 if a.dtype == np.uint8 else 1.0)
        if a.shape[2] == 4:  # composite on white, as the samples are judged by eye
            a = a[..., :3] * a[..., 3:] + (1.0 - a[..., 3:])
        arrs.append(a)
    if len({a.shape for a in arrs}) != 1:
        raise InputError("all samples must have the same size")
    return torch.from_numpy(np.stack(arrs)).permute(0, 3, 1, 2).contiguous()


def rank_samples(images: Sequence[np.ndarray], prompt: str, clip: SimilarityModel,
                 *, batch: int = 8) -> Ranking:
    """Scores every sample against the user's prompt (without V* and the style suffix)."""
    import torch

    if not images:
        raise InputError("there are no samples to rank")
    text = prompt.strip()
    if not text:
        raise InputError("the prompt is empty")
    scores: list[float] = []
    with torch.no_grad():
        for i in range(0, len(images), batch):
            sim = clip.image_text_similarity(_to_tensor(images[i:i + batch]), [text])
            scores += [float(s) for s in torch.as_tensor(sim).reshape(-1, 1)[:, 0]]
    if not all(np.isfinite(scores)):
        raise InputError("CLIP returned non-finite similarities")
    order = sorted(range(len(scores)), key=lambda k: (-scores[k], k))
    return Ranking(scores=scores, order=order, text=text)
