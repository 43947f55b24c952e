"""Output files: every writer in svgshade goes through :func:`atomic_write`, so no reader ever
sees a half-written SVG, PNG, GIF, JSON or checkpoint, even when a run is killed mid-write. The
image writers (PNG, the GIF of snapshots, the contact sheet) live here beside it."""

from __future__ import annotations

import io
import json
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def atomic_write(path: str | os.PathLike[str], writer: Callable[[str], None]) -> Path:
    """Call ``writer(tmp_path)`` on a temp file in the destination folder, then rename it into place."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp")
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, dest)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return dest


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    def w(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    return atomic_write(path, w)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    def w(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    return atomic_write(path, w)


def atomic_write_json(path: str | os.PathLike[str], data: Any, *, sort_keys: bool = False) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=sort_keys) + "\n")


def save_torch(path: str | os.PathLike[str], obj: Any) -> Path:
    """``torch.save`` of ``obj`` (checkpoints, the work folder's aligned Scene)."""
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


def image_to_uint8(rgb: Any) -> np.ndarray:
    """[1, 3, H, W] tensor or [H, W, C] array in [0, 1] → [H, W, C] uint8."""
    a = rgb.detach().cpu().numpy() if hasattr(rgb, "detach") else np.asarray(rgb)
    if a.ndim == 4:
        a = a[0].transpose(1, 2, 0)
    return (np.clip(a, 0, 1) * 255 + 0.5).astype(np.uint8)


def atomic_write_png(path: str | os.PathLike[str], image: np.ndarray) -> Path:
    """PNG of a uint8 [H, W] or [H, W, C] array, or of a float one in [0, 1] (rounded to uint8)."""
    from PIL import Image

    if image.dtype != np.uint8:
        image = image_to_uint8(image)
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return atomic_write_bytes(path, buf.getvalue())


def write_gif(frames_dir: str | os.PathLike[str], path: str | os.PathLike[str], duration_ms: int = 80) -> int:
    """Animated GIF of the snapshot PNGs in ``frames_dir`` (sorted by name); returns frame count."""
    from PIL import Image

    files = sorted(Path(frames_dir).glob("iter_*.png"))
    if not files:
        return 0
    frames = [Image.open(f).convert("RGB") for f in files]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)
    atomic_write_bytes(path, buf.getvalue())
    return len(frames)


def contact_sheet(panels: Sequence[tuple[str, np.ndarray]], path: str | os.PathLike[str] | None = None,
                  cell: int = 224) -> np.ndarray:
    """Panels side by side with a label under each (exemplar | target | initial | result)."""
    from PIL import Image, ImageDraw

    label_h = 18
    sheet = Image.new("RGB", (cell * len(panels), cell + label_h), "white")
    draw = ImageDraw.Draw(sheet)
    for i, (label, img) in enumerate(panels):
        im = Image.fromarray(image_to_uint8(img) if img.dtype != np.uint8 else img[..., :3])
        im.thumbnail((cell, cell))
        sheet.paste(im, (i * cell + (cell - im.width) // 2, (cell - im.height) // 2))
        draw.text((i * cell + 4, cell + 3), label, fill="black")
    out = np.asarray(sheet)
    if path is not None:
        atomic_write_png(path, out)
    return out
