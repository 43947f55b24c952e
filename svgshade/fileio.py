"""Output files: every writer in svgshade goes through :func:`atomic_write`, so no reader ever
sees a half-written SVG, PNG, GIF, JSON or checkpoint, even when a run is killed mid-write. The
image writers (PNG, the GIF of snapshots, the contact sheet) live here beside it."""

from __future__ import annotations

import io
import json
import os
import struct
import tempfile
import zlib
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


# zlib level of encode_png. On 100 Twemoji renders at 256 px: level 3 takes 2.0 ms a file and
# writes 4 % less than Pillow's default save (8.6 ms); level 6, 3.4 ms and 18 % less; 9, 16 ms.
PNG_LEVEL = 3
_PNG_COLOR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}  # channels -> grey, grey+alpha, RGB, RGBA


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(image: np.ndarray, level: int = PNG_LEVEL) -> bytes:
    """The PNG file of a uint8 [H, W] or [H, W, C] array (C = 1 to 4), 8 bits per channel.

    Why not Pillow: ``Image.save`` tries five row filters per row and imports its image plugins
    on the first save; for the flat renders of ``svgshade render`` that was 9 to 15 ms of a 256 px
    file's ~50 ms (``tools/bench_render_cli.py``). Here every row takes filter 0 (none), which
    zlib compresses as well as Pillow's choice on flat colour, and the pixels read back the same.
    """
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in _PNG_COLOR_TYPE):
        raise ValueError(f"encode_png takes uint8 [H, W] or [H, W, 1..4], got {a.dtype} {a.shape}")
    h, w = a.shape[:2]
    c = 1 if a.ndim == 2 else a.shape[2]
    if h == 0 or w == 0:
        raise ValueError(f"encode_png needs a non-empty image, got {a.shape}")
    rows = np.empty((h, 1 + w * c), np.uint8)
    rows[:, 0] = 0  # filter type none
    rows[:, 1:] = a.reshape(h, w * c)
    header = struct.pack(">IIBBBBB", w, h, 8, _PNG_COLOR_TYPE[c], 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
            + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _png_chunk(b"IEND", b""))


def atomic_write_png(path: str | os.PathLike[str], image: np.ndarray) -> Path:
    """PNG of a uint8 [H, W] or [H, W, C] array, or of a float one in [0, 1] (rounded to uint8)."""
    if image.dtype != np.uint8:
        image = image_to_uint8(image)
    return atomic_write_bytes(path, encode_png(image))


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
