"""pydiffvg's ``imwrite`` / ``imread``: linear RGB(A) floats ↔ 8-bit files with a gamma."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError


def imwrite(
    img: torch.Tensor | np.ndarray,
    filename: str | os.PathLike[str],
    gamma: float = 2.2,
    normalize: bool = False,
) -> None:
    """Write [H, W], [H, W, 1], [H, W, 3] or [H, W, 4] floats in [0, 1]; RGB gets ``x ** (1/gamma)``.

    One-channel images are written as grey (diffvg's own imwrite fails on them)."""
    import skimage.io

    arr = img.detach().cpu().numpy() if isinstance(img, torch.Tensor) else np.asarray(img)
    arr = np.array(arr, dtype=np.float64)
    if normalize:
        rng = arr.max() - arr.min()
        if rng > 0:
            arr = (arr - arr.min()) / rng
    arr = np.clip(arr, 0.0, 1.0)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim == 2:
        arr = np.power(arr, 1.0 / gamma)
    elif arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr[..., :3] = np.power(arr[..., :3], 1.0 / gamma)
    else:
        raise InputError(f"imwrite needs an [H, W], [H, W, 1], [H, W, 3] or [H, W, 4] image, got {arr.shape}")
    path = Path(filename)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{path.suffix}")
    skimage.io.imsave(str(tmp), (arr * 255).astype(np.uint8), check_contrast=False)
    os.replace(tmp, path)


def imread(filename: str | os.PathLike[str], gamma: float = 2.2) -> torch.Tensor:
    """[H, W, C] float32 tensor in [0, 1] with RGB raised to ``gamma`` (alpha left linear)."""
    import skimage.io

    try:
        arr = skimage.io.imread(str(filename))
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read image {os.fspath(filename)!r}: {exc}") from exc
    arr = np.asarray(arr)
    scale = 65535.0 if arr.dtype == np.uint16 else 255.0 if arr.dtype == np.uint8 else 1.0
    out = arr.astype(np.float32) / scale
    if out.ndim == 2:
        out = np.power(out, gamma)
    else:
        out[..., :3] = np.power(out[..., :3], gamma)
    return torch.from_numpy(np.ascontiguousarray(out))
