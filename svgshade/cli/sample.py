"""``svgshade sample``: sample and rank images of V* for a prompt from a saved concept."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._common import MODELS_EXTRA
from .finetune import DEVICE_HELP

NEEDS: tuple[str, ...] = MODELS_EXTRA


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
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
    sp.add_argument("--device", help=DEVICE_HELP)


    return sp


def run(args: argparse.Namespace) -> int:
    from ..concept.background import foreground_mask, to_rgba
    from ..concept.finetune import atomic_write_json, pick_device, read_concept_meta
    from ..concept.rank import rank_samples
    from ..concept.sample import SampleConfig, build_prompt, generate, load_concept_pipeline, save_samples
    from ..fileio import atomic_write_png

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
    atomic_write_png(out / "chosen.png", best)
    mask, method = foreground_mask(best, args.background)
    atomic_write_png(out / "chosen_rgba.png", (to_rgba(best, mask) * 255 + 0.5).astype("uint8"))
    print(json.dumps({"chosen": names[order[0]], "score": scores[order[0]], "mask": method,
                      "output": os.fspath(out)}))
    return 0
