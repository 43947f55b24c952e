"""CIE Lab colour: the space every stage's colour tests (Delta E) are written in.

Alignment (palette, agreement, calibration), the concept stage's background mask and reclaim
compare colours by Euclidean distance in Lab, so one conversion serves them all (OpenCV's, on
float sRGB in [0, 1]: L in 0..100).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:  # no torch import for the colour conversions themselves
    from .scene import Path


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB float [.., 3] in [0, 1] to CIE Lab (L 0..100)."""
    arr = np.ascontiguousarray(rgb, dtype=np.float32)
    shp = arr.shape
    return cv2.cvtColor(arr.reshape(-1, 1, 3), cv2.COLOR_RGB2LAB).reshape(shp)


def lab_to_rgb(lab: np.ndarray) -> np.ndarray:
    """CIE Lab [.., 3] back to sRGB float in [0, 1] (clipped: Lab holds colours sRGB cannot show)."""
    arr = np.ascontiguousarray(lab, dtype=np.float32)
    shp = arr.shape
    return np.clip(cv2.cvtColor(arr.reshape(-1, 1, 3), cv2.COLOR_LAB2RGB).reshape(shp), 0, 1)


def fill_lab(path: Path) -> np.ndarray | None:
    """The Lab colour of a path's plain fill; None without a fill or for a gradient (no single
    colour to compare)."""
    if path.fill is None or path.fill_paint is not None:
        return None
    return to_lab(path.fill[:3].detach().cpu().numpy().astype(np.float32))
