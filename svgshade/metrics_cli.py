"""``svgshade metrics``: score a customized SVG against its exemplar and the customized image."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

_LABELS = (("sim_s", "Sim_s"), ("smoothness", "Smooth"), ("sim_cus", "Sim_cus"), ("sim_exp", "Sim_exp"),
           ("sim_clip", "Sim_CLIP"), ("paths", "paths"))


def register(subparsers: Any) -> None:
    sp = subparsers.add_parser(
        "metrics", help="score a result SVG: Sim_s, Smooth, Sim_cus, Sim_exp, Sim_CLIP",
        description="Score RESULT.svg against EXEMPLAR.svg and the customized image (definitions in "
                    "docs/metrics.md). Sim_exp and Sim_CLIP need --clip-model (and Sim_CLIP --prompt); "
                    "without them they are reported as n/a, not 0.")
    sp.add_argument("exemplar", help="the exemplar SVG")
    sp.add_argument("result", help="the customized SVG to score")
    sp.add_argument("--target", required=True,
                    help="the customized image (PNG/JPEG/...) the result should match")
    sp.add_argument("--prompt", help="the text prompt, for Sim_CLIP")
    sp.add_argument("--clip-model",
                    help="local CLIP weights (Hugging Face dir or OpenAI/open_clip checkpoint)")
    sp.add_argument("--size", type=int, default=224, help="render size for the CLIP metrics (default 224)")
    sp.add_argument("--backend", choices=("shader", "reference"), default="shader",
                    help="rasterizer backend (default shader)")
    sp.add_argument("--json", action="store_true", help="print JSON instead of a table")
    sp.set_defaults(func=run)


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """An image file as uint8 RGB or RGBA (RGBA when it has any transparency)."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.is_file():
        raise InputError(f"target image not found: {p}")
    try:
        with Image.open(p) as im:
            im.load()
            has_alpha = im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info
            return np.asarray(im.convert("RGBA" if has_alpha else "RGB"))
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise InputError(f"cannot read the target image {p}: {exc}") from None


def _load_scene(path: str, what: str) -> Any:
    from .svg import load_svg

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} SVG not found: {p}")
    return load_svg(p)


def format_table(metrics: dict[str, float | None], *, clip: bool, prompt: bool) -> str:
    """A two-column text table; absent CLIP metrics say why."""
    rows = []
    for key, label in _LABELS:
        v = metrics.get(key)
        if key == "paths" and v is not None:
            text = str(int(v))
        elif v is not None:
            text = f"{v:.4f}"
        elif key in ("sim_exp", "sim_clip") and not clip:
            text = "n/a (no --clip-model)"
        elif key == "sim_clip" and not prompt:
            text = "n/a (no --prompt)"
        else:
            text = "n/a"
        rows.append(f"{label:<9} {text}")
    return "\n".join(rows)


def run(args: argparse.Namespace) -> int:
    from .metrics import compute_metrics

    if args.size < 16:
        raise InputError(f"--size must be at least 16, got {args.size}")
    exemplar = _load_scene(args.exemplar, "exemplar")
    result = _load_scene(args.result, "result")
    target = load_image(args.target)
    clip = None
    if args.clip_model:
        from .models.clip import load_clip

        clip = load_clip(args.clip_model)
        if args.prompt and not clip.has_text:
            clip.encode_text([args.prompt])  # raises ModelNotFoundError naming the missing tokenizer
    metrics = compute_metrics(exemplar, result, target, prompt=args.prompt, clip=clip, size=args.size,
                              backend=args.backend)
    if args.json:
        out = {k: (int(v) if k == "paths" and v is not None else v) for k, v in metrics.items()}
        print(json.dumps(out, indent=2))
    else:
        print(format_table(metrics, clip=clip is not None, prompt=bool(args.prompt)))
    return 0
