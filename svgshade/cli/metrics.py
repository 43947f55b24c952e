"""``svgshade metrics``: score a customized SVG against its exemplar and the customized image."""

from __future__ import annotations

import argparse
import json

from ..errors import InputError
from ._common import add_backend, load_scene

NEEDS: tuple[str, ...] = ()
_LABELS = (("sim_s", "Sim_s"), ("smoothness", "Smooth"), ("sim_cus", "Sim_cus"), ("sim_exp", "Sim_exp"),
           ("sim_clip", "Sim_CLIP"), ("paths", "paths"))


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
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
    add_backend(sp, "rasterizer backend (default shader)")
    sp.add_argument("--json", action="store_true", help="print JSON instead of a table")
    return sp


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
    from ..images import load_image
    from ..metrics import compute_metrics

    if args.size < 16:
        raise InputError(f"--size must be at least 16, got {args.size}")
    exemplar = load_scene(args.exemplar, "exemplar")
    result = load_scene(args.result, "result")
    target = load_image(args.target, exact=True)
    clip = None
    if args.clip_model:
        from ..models.clip import load_clip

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
