"""librsvg (``rsvg-convert``, Debian's ``librsvg2-bin``) as a second reference renderer.

Issue 15 judges svgshade against resvg *relative to* librsvg: on designers' files two mature
renderers already differ, so "as close to resvg as librsvg is" is the bar. The SVG goes in on
stdin from an empty temporary folder, so librsvg resolves no relative reference to any file.
"""

from __future__ import annotations

import io
import shutil
import subprocess
import tempfile

import numpy as np

import svgshade

from .resvg import sized_svg


class LibrsvgMissing(RuntimeError):
    """``rsvg-convert`` is not on PATH."""


def available() -> bool:
    return shutil.which("rsvg-convert") is not None


def librsvg_at(text: str, scene: svgshade.Scene, width: int, height: int,
               timeout: float = 60.0) -> np.ndarray:
    """librsvg's straight RGBA [H, W, 4] in [0, 1] of ``text`` at width × height px (the same
    viewport rewrite as :func:`svgshade.evaluation.resvg.resvg_at`)."""
    from PIL import Image

    exe = shutil.which("rsvg-convert")
    if exe is None:
        raise LibrsvgMissing("rsvg-convert not found: install Debian's librsvg2-bin")
    src = sized_svg(text, scene, width, height).encode("utf-8")
    with tempfile.TemporaryDirectory() as empty:
        proc = subprocess.run([exe, "--format", "png", "--width", str(width), "--height", str(height)],
                              input=src, capture_output=True, cwd=empty, timeout=timeout, check=False)
    if proc.returncode != 0:
        raise ValueError(f"rsvg-convert failed: {proc.stderr.decode(errors='replace').strip()[:200]}")
    img = np.asarray(Image.open(io.BytesIO(proc.stdout)).convert("RGBA"), dtype=np.float64) / 255.0
    if img.shape[:2] != (height, width):
        raise ValueError(f"librsvg drew {img.shape[1]}x{img.shape[0]} px, not {width}x{height}")
    return img
