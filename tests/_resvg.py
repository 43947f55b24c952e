"""The resvg side of every comparison with an independent renderer (tests and tools/ share it)."""

from __future__ import annotations

import io
import re

import numpy as np

import svgshade


def pixel_size(scene: svgshade.Scene, size: int = 128) -> tuple[int, int]:
    """Pixel viewport with ``size`` px on the long side and the canvas' aspect."""
    w, h = scene.canvas.width, scene.canvas.height
    s = size / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def resvg_at(text: str, scene: svgshade.Scene, width: int, height: int) -> np.ndarray:
    """resvg's straight RGBA [H, W, 4] of ``text`` with the root viewport set to width × height px.

    Setting the root's width/height (adding the viewBox when the file has none) makes resvg map
    the same viewBox onto the same pixels as ``svgshade.render``, without its own size rounding."""
    import resvg_py
    from PIL import Image

    m = re.search(r"<svg\b[^>]*>", text)
    assert m, "no <svg> start tag"
    tag = re.sub(r"\s(width|height)\s*=\s*(\"[^\"]*\"|'[^']*')", "", m.group(0))
    extra = f' width="{width}" height="{height}"'
    if not re.search(r"\sviewBox\s*=", tag):
        vb = " ".join(repr(float(v)) for v in scene.canvas.view_box)
        extra += f' viewBox="{vb}"'
    tag = tag[:4] + extra + tag[4:]
    png = resvg_py.svg_to_bytes(svg_string=text[: m.start()] + tag + text[m.end():], dpi=96.0)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"), dtype=np.float64) / 255.0
    assert img.shape[:2] == (height, width), (img.shape, width, height)
    return img


def premultiplied(img: np.ndarray) -> np.ndarray:
    return np.concatenate([img[..., :3] * img[..., 3:], img[..., 3:]], axis=-1)


def resvg_over_white(fn: str, size: int = 512) -> np.ndarray:
    """RGB uint8 render of an SVG file at size × size over white (the alignment tests' input)."""
    import resvg_py
    from PIL import Image

    b = resvg_py.svg_to_bytes(svg_path=fn, width=size, height=size, background="#ffffff")
    return np.asarray(Image.open(io.BytesIO(bytes(b))).convert("RGB"))
