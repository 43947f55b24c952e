"""``svgshade customize``: exemplar SVG + customized image (or a prompt) → customized SVG.

The options are :class:`~svgshade.config.CustomizeConfig`'s flat option names (the same a batch
manifest uses); ``--option NAME=VALUE`` reaches any stage field (``optimize.lr_points=2``).
Bad input (missing or unreadable files, an exemplar that is not SVG, an output equal to an input,
a work folder holding other files, an unknown option) is an :class:`InputError` before anything
is written: the dispatcher prints it in one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path as FsPath
from typing import Any

from ..backends import DEFAULT, RENDER_BACKENDS
from ..errors import InputError
from ._common import MODELS_EXTRA, load_exemplar, require, same_file

NEEDS: tuple[str, ...] = ()  # prompt mode needs MODELS_EXTRA, checked when it is asked for
# argparse dest -> CustomizeConfig option name
_OPTIONS = {
    "iterations": "iterations", "size": "size", "features": "features", "dino_model": "dino_model",
    "loss": "loss", "clip_model": "clip_model", "backend": "backend", "lam": "lambda",
    "procrustes": "procrustes", "seed": "seed", "checkpoint_every": "checkpoint_every",
    "no_resume": "no_resume", "snapshots": "snapshots", "gif": "gif", "quiet": "quiet", "reclaim": "reclaim",
    "repair": "repair",
    "prompt": "prompt", "sd_model": "sd_model", "samples": "samples", "steps": "steps", "concept": "concept",
    "negative_prompt": "negative_prompt", "device": "device",
}


def _key_value(text: str) -> tuple[str, str]:
    name, eq, value = text.partition("=")
    if not eq or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), value


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "customize", help="customize an exemplar SVG towards an image (or a prompt)",
        description="Align the exemplar's paths on the customized image, optimize them and write the SVG.",
    )
    p.add_argument("exemplar", type=FsPath, help="exemplar SVG")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--target", type=FsPath, help="customized raster image (PNG, JPEG, ...)")
    src.add_argument("--prompt", help="text prompt: generate the customized image first (needs --sd-model)")
    p.add_argument("-o", "--output", type=FsPath, required=True, help="output SVG")
    p.add_argument("--iterations", type=int, default=200)
    p.add_argument("--size", type=int, default=224, help="working resolution (longer side)")
    p.add_argument("--features", choices=("weightfree", "dino"), default="weightfree")
    p.add_argument("--dino-model", type=FsPath, help="local DINO ViT-B/8 weights (for --features dino)")
    p.add_argument("--loss", default="pyramid",
                   help="pyramid (default), clip, or weighted 'pyramid:1,clip:0.5'")
    p.add_argument("--clip-model", type=FsPath, help="local CLIP weights (clip loss, CLIP metrics, ranking)")
    p.add_argument("--work", type=FsPath, help="work folder (default: OUTPUT stem + '_work')")
    p.add_argument("--backend", choices=RENDER_BACKENDS, default=DEFAULT)
    p.add_argument("--lambda", dest="lam", metavar="START,END",
                   help="Procrustes weight ramp (default 0.05,0.2 on the window mean)")
    p.add_argument("--procrustes", choices=("mean", "sum"), default="mean",
                   help="average (released code, default) or sum (paper) the Procrustes loss over windows")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--checkpoint-every", type=int, default=25, metavar="N")
    p.add_argument("--no-resume", action="store_true", help="ignore a checkpoint in the work folder")
    p.add_argument("--snapshots", type=int, default=0, metavar="N", help="save a frame every N iterations")
    p.add_argument("--gif", action="store_true", help="animated GIF of the snapshots")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--reclaim", action="store_true",
                   help="take back exemplar paths the alignment left out where a free optimization of the "
                        "exemplar lands them on a traced region (one more optimization)")
    p.add_argument("--repair", action=argparse.BooleanOptionalAction, default=None,  # issue 18
                   help="residual repair: regions the render still gets wrong after 30%% of the iterations, "
                        "that no path explains, are traced into new paths (on by default; --no-repair: off)")
    p.add_argument("--option", "-O", action="append", default=[], type=_key_value, metavar="NAME=VALUE",
                   help="any CustomizeConfig option, e.g. optimize.lr_points=2 or align.min_fit=0.5; "
                        "repeatable")
    g = p.add_argument_group("prompt mode (concept fine-tuning and sampling)")
    g.add_argument("--sd-model", type=FsPath, help="local Stable Diffusion directory")
    g.add_argument("--samples", type=int, default=8)
    g.add_argument("--steps", type=int, default=50)
    g.add_argument("--concept", type=FsPath, help="a saved concept to reuse instead of fine-tuning")
    g.add_argument("--negative-prompt")
    g.add_argument("--device", help="torch device for the diffusion model")
    return p


def check_paths(exemplar: FsPath, target: FsPath | None, output: FsPath, work: FsPath) -> None:
    """Refuse outputs that would overwrite an input or land in a missing folder."""
    inputs = [exemplar] + ([target] if target is not None else [])
    for inp in inputs:
        if same_file(output, inp):
            raise InputError(f"output {output} is the same file as input {inp}")
        if same_file(work, inp) or (work.exists() and inp.resolve().is_relative_to(work.resolve())):
            raise InputError(f"work folder {work} would hold input {inp}")
    if output.exists() and output.is_dir():
        raise InputError(f"output {output} is a folder")
    if not output.resolve().parent.is_dir():
        raise InputError(f"output folder {output.resolve().parent} does not exist")


def run(args: argparse.Namespace) -> int:
    from ..config import CustomizeConfig
    from ..images import load_image
    from ..pipeline import customize, target_from_prompt
    from ..svg import save_svg
    from ..workdir import check_work_folder, prepare_work_folder

    options: dict[str, Any] = {name: getattr(args, dest) for dest, name in _OPTIONS.items()}
    options.update(args.option)
    output: FsPath = args.output
    work: FsPath = args.work or output.with_name(output.stem + "_work")
    options["work"] = work
    config = CustomizeConfig.from_options(options)
    if args.prompt is not None and not args.prompt.strip():
        raise InputError("--prompt is empty")
    config.validate()
    check_paths(args.exemplar, args.target, output, work)
    check_work_folder(work)
    if args.prompt is not None:
        require("customize --prompt", MODELS_EXTRA)
    exemplar = load_exemplar(args.exemplar)
    target = load_image(args.target) if args.target is not None else None
    work = prepare_work_folder(work)
    if args.prompt is not None:
        target = target_from_prompt(exemplar, config, work)
    res = customize(exemplar, target, config)
    save_svg(res.scene, output)
    _summary(res.report, output, work)
    return 0


def _fmt(v: Any) -> str:
    return f"{v:.4f}" if isinstance(v, float) else str(v)


def _summary(report: dict[str, Any], output: FsPath, work: FsPath) -> None:
    n = report["paths"]
    t = report["timings"]
    opt_t = t.get("optimize", {})
    metrics = {k: v for k, v in report.get("metrics", {}).items() if isinstance(v, (int, float))}
    print(f"wrote {output} ({n['result']} paths from {n['exemplar']} exemplar paths)")
    if report.get("reclaimed"):
        print("reclaimed: " + ", ".join(f"{r['path_id']} (for {r['replaced']})" for r in report["reclaimed"]))
    if report.get("repaired"):  # issue 18
        print("repaired: " + ", ".join(f"{r['path_id']} ({'cut' if r.get('cut') else r['fill']}, "
                                       f"{r['area_px']} px)" for r in report["repaired"]))
    if metrics:
        print("metrics: " + ", ".join(f"{k} {_fmt(v)}" for k, v in metrics.items()))
    print(f"time: align {t.get('align', 0):.1f}s, optimize {opt_t.get('total', 0):.1f}s "
          f"(render {opt_t.get('render', 0):.1f}s, backward {opt_t.get('backward', 0):.1f}s), "
          f"total {t.get('total', 0):.1f}s")
    print(f"work folder: {work} (report.json, contact.png, initial.svg)")
    sys.stdout.flush()
