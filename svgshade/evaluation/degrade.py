"""The evaluation targets: a target SVG rendered by an independent renderer, and its degraded copy.

tools/eval_alignment.py and tools/eval.py score every method on the same images, and tests that
must see what those tools measure (the degradation) use the same functions, so they live here
rather than in either tool.
"""

from __future__ import annotations

import io
import os

import cv2
import numpy as np


def render_target(fn: str | os.PathLike[str], size: int = 512) -> np.ndarray:
    """RGB uint8 render of an SVG over white: resvg, or svgshade's own renderer when resvg-py is
    missing."""
    try:
        import resvg_py
        from PIL import Image

        b = resvg_py.svg_to_bytes(svg_path=str(fn), width=size, height=size, background="#ffffff")
        return np.asarray(Image.open(io.BytesIO(bytes(b))).convert("RGB"))
    except ImportError:
        from ..raster.render import render
        from ..svg import load_svg

        img = render(load_svg(fn), size, size, background=(1.0, 1.0, 1.0), backend="reference")
        return (img[..., :3].detach().numpy() * 255 + 0.5).astype(np.uint8)


def degrade(img: np.ndarray, seed: int) -> np.ndarray:
    """Blur, colour jitter, noise and JPEG q70: what a diffusion sample looks like up close."""
    rng = np.random.default_rng(seed)
    x = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0)
    x = x * rng.uniform(0.93, 1.07, 3) + rng.uniform(-8, 8, 3)
    x = np.clip(x + rng.normal(0, 4, x.shape), 0, 255).astype(np.uint8)
    ok, enc = cv2.imencode(".jpg", np.ascontiguousarray(x[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 70])
    return cv2.imdecode(enc, cv2.IMREAD_COLOR)[..., ::-1]
