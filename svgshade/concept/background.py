"""Background masking of the chosen sample (the paper uses U2-Net).

U2-Net runs through rembg when rembg is installed and its model file is already on disk (rembg
would otherwise download it; we never do). Otherwise the model-free mask of the alignment stage is
used: a flood fill from the image border over background-coloured pixels
(:func:`svgshade.foreground.foreground`), which keeps white parts inside the figure.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import InputError, ModelNotFoundError

Method = Literal["auto", "rembg", "flood"]
REMBG_MODEL = "u2net"
THRESHOLD = 0.5  # the released code's rembg mask threshold


def rembg_model_path(model: str = REMBG_MODEL) -> Path:
    """Where rembg keeps its ONNX model ($U2NET_HOME or ~/.u2net)."""
    home = os.environ.get("U2NET_HOME") or os.path.join(os.path.expanduser("~"), ".u2net")
    return Path(home) / f"{model}.onnx"


def rembg_available(model: str = REMBG_MODEL) -> bool:
    """rembg importable and its model present locally (so nothing would be downloaded)."""
    return importlib.util.find_spec("rembg") is not None and rembg_model_path(model).is_file()


def _as_rgb_u8(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"image must be [H, W, 3|4], got shape {a.shape}")
    if a.dtype != np.uint8:
        a = (np.clip(a.astype(np.float32), 0, 1) * 255 + 0.5).astype(np.uint8)
    return np.ascontiguousarray(a[..., :3])


def mask_rembg(image: np.ndarray, model: str = REMBG_MODEL) -> np.ndarray:
    """Foreground mask [H, W] bool from U2-Net via rembg (model must be present locally)."""
    if not rembg_available(model):
        raise ModelNotFoundError(
            f"rembg U2-Net needs `pip install rembg` and its model at {rembg_model_path(model)} "
            "(set U2NET_HOME to the folder holding u2net.onnx)")
    from PIL import Image
    from rembg import new_session, remove

    session = new_session(model)
    out = remove(Image.fromarray(_as_rgb_u8(image)), session=session, only_mask=True)
    return np.asarray(out, dtype=np.float32) / 255.0 > THRESHOLD


def mask_flood(image: np.ndarray, tolerance: float | None = None) -> np.ndarray:
    """Model-free mask [H, W] bool: the alignment stage's border flood fill in Lab."""
    from ..foreground import ForegroundOptions, foreground
    from ..lab import to_lab

    rgb = _as_rgb_u8(image).astype(np.float32) / 255.0
    opt = ForegroundOptions() if tolerance is None else ForegroundOptions(bg_tolerance=float(tolerance))
    return np.asarray(foreground(rgb, None, to_lab(rgb), opt), dtype=bool)


def foreground_mask(image: np.ndarray, method: Method = "auto") -> tuple[np.ndarray, str]:
    """(mask, method used): rembg where it can run offline, else the flood fill."""
    if method not in ("auto", "rembg", "flood"):
        raise InputError(f"unknown background method {method!r}; choose auto, rembg or flood")
    if method == "rembg" or (method == "auto" and rembg_available()):
        return mask_rembg(image), "rembg"
    return mask_flood(image), "flood"


def to_rgba(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[H, W, 4] float RGBA in [0, 1], the background in alpha (0 outside the mask)."""
    rgb = _as_rgb_u8(image).astype(np.float32) / 255.0
    if mask.shape != rgb.shape[:2]:
        raise InputError(f"mask shape {mask.shape} does not match the image {rgb.shape[:2]}")
    return np.concatenate([rgb, mask.astype(np.float32)[..., None]], axis=2)
