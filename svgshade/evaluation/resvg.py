"""The resvg side of every comparison with an independent renderer (tests and tools/ share it).

Why here and not in tests/: ``tools/svg_conformance.py`` prints the same numbers the conformance
tests check, so both must use the same harness and the same folders; tools never import tests.
resvg (``resvg-py``, in the ``test`` extra) and Pillow are imported when a function needs them.
"""

from __future__ import annotations

import io
import re
from typing import Any

import numpy as np

import svgshade

#: The folders of ``../shared/data`` that the conformance test and tool compare against resvg.
FOLDERS = ["corpus/twemoji", "corpus/openmoji", "corpus/fluent-emoji-flat", "corpus/noto", "openclipart"]

#: Knowingly refused: each file uses a feature svgshade does not draw, and drawing it without that
#: feature differs visibly from resvg. (Files that use the feature where it makes no visible
#: difference are not listed: they pass.) Empty since clip-path is drawn by geometry.
REFUSED: dict[str, str] = {}


def _resvg() -> Any:
    try:
        import resvg_py
    except ImportError as exc:  # pragma: no cover - the test extra installs it
        raise ImportError("the resvg harness needs resvg-py (pip install 'svgshade[test]')") from exc
    return resvg_py


def pixel_size(scene: svgshade.Scene, size: int = 128) -> tuple[int, int]:
    """Pixel viewport with ``size`` px on the long side and the canvas' aspect."""
    w, h = scene.canvas.width, scene.canvas.height
    s = size / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def resvg_at(text: str, scene: svgshade.Scene, width: int, height: int) -> np.ndarray:
    """resvg's straight RGBA [H, W, 4] of ``text`` with the root viewport set to width × height px.

    Setting the root's width/height (adding the viewBox when the file has none) makes resvg map
    the same viewBox onto the same pixels as ``svgshade.render``, without its own size rounding."""
    from PIL import Image

    png = _resvg().svg_to_bytes(svg_string=sized_svg(text, scene, width, height), dpi=96.0)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"), dtype=np.float64) / 255.0
    if img.shape[:2] != (height, width):
        raise ValueError(f"resvg drew {img.shape[1]}x{img.shape[0]} px, not {width}x{height}")
    return img


def sized_svg(text: str, scene: svgshade.Scene, width: int, height: int) -> str:
    """``text`` with its root viewport set to width × height px (any renderer then maps the same
    viewBox onto the same pixels)."""
    m = re.search(r"<svg\b[^>]*>", text)
    if not m:
        raise ValueError("no <svg> start tag")
    tag = re.sub(r"\s(width|height)\s*=\s*(\"[^\"]*\"|'[^']*')", "", m.group(0))
    extra = f' width="{width}" height="{height}"'
    if not re.search(r"\sviewBox\s*=", tag):
        vb = " ".join(repr(float(v)) for v in scene.canvas.view_box)
        extra += f' viewBox="{vb}"'
    tag = tag[:4] + extra + tag[4:]
    return text[: m.start()] + tag + text[m.end():]


def premultiplied(img: np.ndarray) -> np.ndarray:
    """Straight RGBA → premultiplied RGBA (the space the differences are measured in)."""
    return np.concatenate([img[..., :3] * img[..., 3:], img[..., 3:]], axis=-1)


def resvg_over_white(fn: str, size: int = 512) -> np.ndarray:
    """RGB uint8 render of an SVG file at size × size over white (the alignment tests' input)."""
    from PIL import Image

    b = _resvg().svg_to_bytes(svg_path=fn, width=size, height=size, background="#ffffff")
    return np.asarray(Image.open(io.BytesIO(bytes(b))).convert("RGB"))
