"""Lab images made of flat boxes, for the alignment's per-pixel colour tests."""

from __future__ import annotations

import numpy as np

from svgshade.lab import to_lab


def lab_canvas(boxes: list[tuple[int, int, int, int, tuple]], size: int = 64) -> np.ndarray:
    """A white ``size``² image with the boxes (y0, y1, x0, x1, rgb) painted in order, in Lab."""
    img = np.ones((size, size, 3), np.float32)
    for y0, y1, x0, x1, rgb in boxes:
        img[y0:y1, x0:x1] = rgb
    return to_lab(img)
