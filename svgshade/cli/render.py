"""``svgshade render IN.svg -o OUT.png --width W``: rasterize an SVG to a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ._common import add_backend

NEEDS: tuple[str, ...] = ()


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("render", help="render an SVG to a PNG with svgshade's rasterizer",
                              description="Render an SVG to a PNG with svgshade's rasterizer.")
    p.add_argument("input", metavar="IN.svg", help="SVG file to render")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png", help="PNG file to write")
    p.add_argument("--width", type=int, required=True, help="output width in pixels")
    p.add_argument("--height", type=int, default=None,
                   help="output height in pixels (default: from the SVG's aspect ratio)")
    p.add_argument("--background", default=None,
                   help="colour to composite over (name, #hex, rgb(...)); default transparent")
    add_backend(p)
    return p


def default_height(canvas_w: float, canvas_h: float, width: int) -> int:
    """Height that keeps the SVG's aspect ratio at ``width`` pixels."""
    if not (canvas_w > 0 and canvas_h > 0):
        return width
    return max(1, int(round(width * canvas_h / canvas_w)))


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from ..fileio import atomic_write_png
    from ..raster.render import parse_background, render
    from ..svg import load_svg

    src = Path(args.input)
    out = Path(args.output)
    if not src.is_file():
        raise InputError(f"input SVG not found: {src}")
    if out.exists() and out.resolve() == src.resolve():
        raise InputError(f"output {out} would overwrite the input")
    if args.width <= 0 or (args.height is not None and args.height <= 0):
        raise InputError("--width and --height must be positive")
    cpu = torch.device("cpu")
    bg_check = parse_background(args.background, torch.float32, cpu) if args.background else None
    scene = load_svg(src)
    height = args.height or default_height(scene.canvas.width, scene.canvas.height, args.width)
    img = render(scene, args.width, height, background=args.background, backend=args.backend)
    arr = np.clip(img.detach().cpu().numpy() * 255 + 0.5, 0, 255).astype(np.uint8)
    if bg_check is not None and float(bg_check[3]) >= 1.0:
        arr = np.ascontiguousarray(arr[..., :3])
    atomic_write_png(out, arr)
    print(f"wrote {out} ({args.width}x{height}, {len(scene.paths)} paths)")
    return 0
