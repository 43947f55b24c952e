"""``<image>`` sources: ``data:`` URIs, and files only inside the directory the caller names.

Nothing is ever read from outside ``resources``: a relative href is resolved against the SVG
file's folder (or ``resources`` for SVG text), made absolute with every symlink resolved, and
read only when the result lies inside ``resources`` (also resolved). URLs with a scheme
(``http:``, ``file:``) are never fetched. Raster data is decoded by Pillow with a pixel cap
(a decompression bomb is an error, not a hang); SVG data is returned as bytes for the loader to
parse (with its own safety rules) as nested content.
"""

from __future__ import annotations

import base64
import binascii
import io
import os
import re
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAX_BYTES = 64 << 20
MAX_PIXELS = 64 << 20  # decoded pixels of one raster image


class ImageSourceError(Exception):
    """An image href that cannot or may not be read (the loader skips it with a warning)."""


@dataclass
class Source:
    data: bytes
    is_svg: bool
    path: Path | None  # the file it came from (for nested SVG hrefs), None for data: URIs


def _is_svg(data: bytes, mime: str | None) -> bool:
    if mime is not None and "svg" in mime:
        return True
    head = data[:2]
    if head == b"\x1f\x8b":  # svgz (a raster format is never gzip)
        return True
    text = data[:512].lstrip(b"\xef\xbb\xbf \t\r\n")
    return text.startswith(b"<")


def read(href: str, *, base: Path | None, resources: Path | None) -> Source:
    """The bytes an ``<image href>`` refers to; ImageSourceError with a one-line reason."""
    h = href.strip()
    if h.startswith("data:"):
        head, sep, payload = h[5:].partition(",")
        if not sep:
            raise ImageSourceError("malformed data: URI")
        parts = [p.strip().lower() for p in head.split(";")]
        mime = parts[0] or None
        try:
            if "base64" in parts[1:]:
                data = base64.b64decode(re.sub(r"\s+", "", payload), validate=False)
            else:
                data = urllib.parse.unquote_to_bytes(payload)
        except (binascii.Error, ValueError) as exc:
            raise ImageSourceError(f"bad base64 in a data: URI ({exc})") from None
        if len(data) > MAX_BYTES:
            raise ImageSourceError("data: URI larger than 64 MiB")
        return Source(data, _is_svg(data, mime), None)
    if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", h) and not re.match(r"^[A-Za-z]:[\\/]", h):
        raise ImageSourceError(f"{h[:60]!r} is a URL: never fetched")
    if resources is None:
        raise ImageSourceError(f"{h[:60]!r} is a file: files are read only inside load_svg(resources=DIR)")
    root = Path(os.path.realpath(resources))
    rel = urllib.parse.unquote(h.split("#", 1)[0])
    target = Path(os.path.realpath((base if base is not None else root) / rel))
    if target != root and root not in target.parents:
        raise ImageSourceError(f"{h[:60]!r} lies outside the resources folder: not read")
    try:
        with open(target, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ImageSourceError(f"cannot read {h[:60]!r}: {exc.strerror or exc}") from None
    if len(data) > MAX_BYTES:
        raise ImageSourceError(f"{h[:60]!r} is larger than 64 MiB")
    return Source(data, _is_svg(data, None), target)


def decode_raster(data: bytes) -> np.ndarray:
    """Straight RGBA uint8 [H, W, 4] of a PNG, JPEG, GIF (first frame) or WebP."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as im:
            w, h = im.size
            if w <= 0 or h <= 0 or w * h > MAX_PIXELS:
                raise ImageSourceError(f"raster image of {w} x {h} pixels refused")
            if im.format not in ("PNG", "JPEG", "GIF", "WEBP"):
                raise ImageSourceError(f"unsupported raster format {im.format}")
            if im.mode.startswith("I"):  # 16-bit grey: Pillow's convert clips it, keep the high byte
                return _grey16(im)
            return np.asarray(im.convert("RGBA"), dtype=np.uint8).copy()
    except ImageSourceError:
        raise
    except Exception as exc:  # noqa: BLE001 - Pillow raises many kinds for bad data
        raise ImageSourceError(f"undecodable raster image ({type(exc).__name__})") from None


def _grey16(im: object) -> np.ndarray:
    """A 16-bit grey PNG (Pillow mode I;16 or I) as RGBA: the high byte, as 8-bit decoders strip
    it, and the tRNS grey value transparent."""
    g = np.clip(np.asarray(im).astype(np.int64), 0, 65535)
    out = np.empty(g.shape + (4,), np.uint8)
    out[..., :3] = (g >> 8).astype(np.uint8)[..., None]
    key = getattr(im, "info", {}).get("transparency")
    out[..., 3] = np.where(g == key, 0, 255) if isinstance(key, int) else 255
    return out
