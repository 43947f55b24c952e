"""Images as the stages see them: the working size of a Scene, RGB tensors over a background, and
the one loader of image files for every command."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .errors import InputError
from .scene import Scene


def working_size(scene: Scene, size: int, *, floor: int = 1) -> tuple[int, int]:
    """(W, H) with the longer side ``size`` and the viewBox's aspect ratio, the shorter side at
    least ``floor`` pixels. The optimizer and the contact sheet use floor 1; the alignment uses 8
    (its segmentation and descriptors need a few pixels across)."""
    _, _, vw, vh = scene.canvas.view_box
    if not (vw > 0 and vh > 0 and math.isfinite(vw) and math.isfinite(vh)):
        raise InputError(f"viewBox must have a positive, finite size, got {scene.canvas.view_box}")
    if vw >= vh:
        return size, max(floor, round(size * vh / vw))
    return max(floor, round(size * vw / vh)), size


def image_to_tensor(
    image: np.ndarray | torch.Tensor, background: Sequence[float] = (1.0, 1.0, 1.0),
    *, premultiplied: bool = False,
) -> torch.Tensor:
    """[H, W, 3|4] (straight or premultiplied RGBA) → [1, 3, H, W] RGB over ``background``."""
    t = torch.as_tensor(image) if isinstance(image, np.ndarray) else image
    if t.dtype == torch.uint8:
        t = t.float() / 255.0
    t = t.float()
    if t.ndim != 3 or t.shape[-1] not in (3, 4):
        raise InputError(f"image must be [H, W, 3] or [H, W, 4], got {tuple(t.shape)}")
    if t.shape[-1] == 4:
        bg = torch.tensor(list(background)[:3], dtype=t.dtype)
        a = t[..., 3:4]
        rgb = t[..., :3] if premultiplied else t[..., :3] * a
        t = rgb + (1 - a) * bg
    return t.permute(2, 0, 1).unsqueeze(0)


def to_rgb(image: torch.Tensor, background: Sequence[float]) -> torch.Tensor:
    """Render output [H, W, 3] or premultiplied (or opaque) [H, W, 4] → [1, 3, H, W] RGB."""
    return image_to_tensor(image, background, premultiplied=True)


def prepare_target(
    target: np.ndarray | torch.Tensor, w: int, h: int, background: Sequence[float]
) -> torch.Tensor:
    """Target image (straight RGBA or RGB, float [0, 1] or uint8) → [1, 3, h, w] over background."""
    t = image_to_tensor(target, background, premultiplied=False)
    if not torch.isfinite(t).all():
        raise InputError("target image has non-finite values")
    if t.shape[-2:] != (h, w):
        t = F.interpolate(t, size=(h, w), mode="bilinear", antialias=True, align_corners=False)
    return t.clamp(0, 1)


def load_image(path: str | os.PathLike[str], what: str = "target image", *,
               exact: bool = False) -> np.ndarray:
    """[H, W, 4] RGBA of a PNG/JPEG/... file: float32 in [0, 1], or with ``exact`` the file's own
    uint8 values (a 16-bit file stays float32, scaled by 65535). InputError when it cannot be read.

    ``exact`` is for scoring (``svgshade metrics`` divides in float64); the pipeline takes float32.
    An image without alpha comes back opaque."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} {p} does not exist")
    if not p.is_file():
        raise InputError(f"{what} {p} is not a file")
    try:
        with Image.open(p) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I"):
                arr = np.asarray(im, dtype=np.float32) / 65535.0
                arr = np.stack([arr, arr, arr, np.ones_like(arr)], axis=-1)
            else:
                rgba = np.asarray(im.convert("RGBA"))
                arr = rgba if exact else rgba.astype(np.float32) / 255.0
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError, SyntaxError) as exc:
        raise InputError(f"cannot read {what} {p}: {exc.__class__.__name__}: {exc}") from exc
    if arr.ndim != 3 or min(arr.shape[:2]) < 2:
        raise InputError(f"{what} {p} is too small: {arr.shape[1]}x{arr.shape[0]}")
    return arr
