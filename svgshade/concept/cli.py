"""`svgshade finetune` and `svgshade sample`: stage 1 of the pipeline, on its own."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from ..errors import InputError

_DEVICE_HELP = "cuda or cpu (default: cuda when available)"


def register(subparsers: Any) -> None:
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
    ft.add_argument("--device", help=_DEVICE_HELP)
    ft.set_defaults(func=_run_finetune)

    sp = subparsers.add_parser(
        "sample", help="sample and rank images of V* for a prompt from a saved concept",
        description='Samples "V* PROMPT, minimal flat 2d vector. ..." K times from fixed seeds, ranks '
                    "them by CLIP similarity with PROMPT, and masks the best one's background.")
    sp.add_argument("--sd-model", help="Stable Diffusion 1.5 diffusers directory")
    sp.add_argument("--concept", required=True, help="concept folder written by `svgshade finetune`")
    sp.add_argument("--prompt", required=True)
    sp.add_argument("-o", "--output", required=True, help="folder for samples, scores and the chosen image")
    sp.add_argument("--clip-model", help="local CLIP ViT-B/32 (Hugging Face dir or OpenAI checkpoint)")
    sp.add_argument("--samples", type=int, default=8)
    sp.add_argument("--steps", type=int, default=50)
    sp.add_argument("--scheduler", default="dpm", help="dpm, ddim, pndm, euler, euler_a or ddpm")
    sp.add_argument("--guidance", type=float, default=7.5)
    sp.add_argument("--negative-prompt")
    sp.add_argument("--background", default="auto", choices=("auto", "rembg", "flood"))
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--device", help=_DEVICE_HELP)
    sp.set_defaults(func=_run_sample)


def _run_finetune(args: argparse.Namespace) -> int:
    from .finetune import FinetuneConfig, finetune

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


def _run_sample(args: argparse.Namespace) -> int:
    from .background import foreground_mask, to_rgba
    from .finetune import atomic_write_json, pick_device, read_concept_meta
    from .pipeline import _save_png
    from .rank import rank_samples
    from .sample import SampleConfig, build_prompt, generate, load_concept_pipeline, save_samples

    build_prompt("V*", args.prompt)  # an empty prompt fails now, not after loading the model
    read_concept_meta(args.concept)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out} exists and is not a folder")
    cfg = SampleConfig(samples=args.samples, steps=args.steps, scheduler=args.scheduler,
                       guidance=args.guidance, seed=args.seed, negative_prompt=args.negative_prompt)
    cfg.validate()
    device = pick_device(args.device)
    clip = None
    if args.clip_model:  # load first: a missing CLIP model should fail before hours of sampling
        from ..models.clip import load_clip

        clip = load_clip(args.clip_model, device=device)
    pipe, token = load_concept_pipeline(args.sd_model, args.concept, device=device)
    images = generate(pipe, token, args.prompt, cfg)
    paths = save_samples(images, out)
    names = [p.name for p in paths]
    if clip is not None:
        ranking = rank_samples(images, args.prompt, clip)
        scores: list[Any] = ranking.scores
        order = ranking.order
    else:
        scores, order = [None] * len(images), list(range(len(images)))
    atomic_write_json(out / "scores.json", {
        "prompt": build_prompt(token, args.prompt, cfg.suffix), "text": args.prompt,
        "clip_model": args.clip_model, "scores": dict(zip(names, scores, strict=True)),
        "order": [names[i] for i in order]})
    best = images[order[0]]
    _save_png(out / "chosen.png", best)
    mask, method = foreground_mask(best, args.background)
    _save_png(out / "chosen_rgba.png", (to_rgba(best, mask) * 255 + 0.5).astype("uint8"))
    print(json.dumps({"chosen": names[order[0]], "score": scores[order[0]], "mask": method,
                      "output": os.fspath(out)}))
    return 0
