"""``svgshade finetune``: stage 1 on its own, the exemplar's look taught to Stable Diffusion as V*."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ._common import MODELS_EXTRA

NEEDS: tuple[str, ...] = MODELS_EXTRA
DEVICE_HELP = "cuda or cpu (default: cuda when available)"


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    ft = subparsers.add_parser(
        "finetune", help="teach Stable Diffusion the exemplar's look as the token V* (Custom Diffusion)",
        description="Custom Diffusion: trains only attn2 K/V and the V* embedding; saves the delta "
                    "in diffusers' formats (load_attn_procs + load_textual_inversion).")
    ft.add_argument("exemplar", help="exemplar SVG (or a PNG already rendered on white)")
    ft.add_argument("--sd-model", help="Stable Diffusion 1.5 diffusers directory "
                    "(default: runwayml/stable-diffusion-v1-5 in the local Hugging Face cache)")
    ft.add_argument("-o", "--output", required=True, help="concept folder to write")
    ft.add_argument("--steps", type=int, default=250)
    ft.add_argument("--lr", type=float, default=1e-5)
    ft.add_argument("--batch-size", type=int, default=1)
    ft.add_argument("--size", type=int, default=512, help="training image size (default 512)")
    ft.add_argument("--token", default="<new1>", help="the new token V* (default <new1>)")
    ft.add_argument("--init-token", default="ktn", help="rarely used token V* starts from")
    ft.add_argument("--no-flip", action="store_true", help="no horizontal-flip augmentation")
    ft.add_argument("--scale", type=float, nargs=2, default=(0.8, 1.2), metavar=("LOW", "HIGH"),
                    help="random scale augmentation range (default 0.8 1.2)")
    ft.add_argument("--seed", type=int, default=0)
    ft.add_argument("--device", help=DEVICE_HELP)

    return ft


def run(args: argparse.Namespace) -> int:
    from ..concept.finetune import FinetuneConfig, finetune

    ex = Path(args.exemplar)
    if not ex.is_file():
        raise InputError(f"exemplar {ex} does not exist")
    out = Path(args.output)
    if out.resolve() == ex.resolve() or (out.exists() and not out.is_dir()):
        raise InputError(f"output {out} must be a folder, not the exemplar or another file")
    if args.sd_model and Path(args.sd_model).exists() and out.resolve() == Path(args.sd_model).resolve():
        raise InputError("the concept folder must not be the Stable Diffusion model folder")
    cfg = FinetuneConfig(steps=args.steps, lr=args.lr, batch_size=args.batch_size, image_size=args.size,
                         token=args.token, init_token=args.init_token,
                         flip_p=0.0 if args.no_flip else 0.5, scale_range=tuple(args.scale), seed=args.seed)
    res = finetune(ex, args.sd_model, out, cfg, device=args.device)
    print(f"concept saved to {res.concept_dir} ({len(res.losses)} steps, final loss "
          f"{sum(res.losses[-10:]) / len(res.losses[-10:]):.4f}, {res.seconds:.0f} s)")
    return 0


