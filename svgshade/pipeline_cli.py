"""``svgshade customize``: exemplar SVG + customized image (or a prompt) → customized SVG.

Bad input (missing or unreadable files, an exemplar that is not SVG, an output equal to an input,
a work folder holding other files) is an :class:`InputError` before anything is written: the
dispatcher prints it in one line and exits 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from .errors import InputError, SvgParseError


def load_target_image(path: str | os.PathLike[str]) -> np.ndarray:
    """[H, W, 4] float RGBA in [0, 1] from a PNG/JPEG/...; InputError when it cannot be read."""
    from PIL import Image, UnidentifiedImageError

    p = FsPath(path)
    if not p.exists():
        raise InputError(f"target image {p} does not exist")
    if not p.is_file():
        raise InputError(f"target image {p} is not a file")
    try:
        with Image.open(p) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I"):
                arr = np.asarray(im, dtype=np.float32) / 65535.0
                arr = np.stack([arr, arr, arr, np.ones_like(arr)], axis=-1)
            else:
                arr = np.asarray(im.convert("RGBA"), dtype=np.float32) / 255.0
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError, SyntaxError) as exc:
        raise InputError(f"cannot read target image {p}: {exc.__class__.__name__}: {exc}") from exc
    if arr.ndim != 3 or min(arr.shape[:2]) < 2:
        raise InputError(f"target image {p} is too small: {arr.shape[1]}x{arr.shape[0]}")
    return arr


def load_exemplar(path: str | os.PathLike[str]) -> Any:
    """The exemplar Scene; InputError when missing, SvgParseError when not a usable SVG."""
    p = FsPath(path)
    if not p.exists():
        raise InputError(f"exemplar {p} does not exist")
    if not p.is_file():
        raise InputError(f"exemplar {p} is not a file")
    with open(p, "rb") as fh:
        head = fh.read(512).lstrip(b"\xef\xbb\xbf \t\r\n")
    if not head.startswith(b"<"):
        raise SvgParseError(f"exemplar {p} is not an SVG file")
    from .svg import load_svg

    scene = load_svg(p)
    if not scene.paths:
        raise SvgParseError(f"exemplar {p} has no shapes to customize")
    return scene


def _same(a: FsPath, b: FsPath) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def check_paths(exemplar: FsPath, target: FsPath | None, output: FsPath, work: FsPath) -> None:
    """Refuse outputs that would overwrite an input or land in a missing folder."""
    inputs = [exemplar] + ([target] if target is not None else [])
    for inp in inputs:
        if _same(output, inp):
            raise InputError(f"output {output} is the same file as input {inp}")
        if _same(work, inp) or (work.exists() and inp.resolve().is_relative_to(work.resolve())):
            raise InputError(f"work folder {work} would hold input {inp}")
    if output.exists() and output.is_dir():
        raise InputError(f"output {output} is a folder")
    if not output.resolve().parent.is_dir():
        raise InputError(f"output folder {output.resolve().parent} does not exist")


def register(subparsers: argparse._SubParsersAction) -> None:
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
    p.add_argument("--backend", choices=("shader", "reference"), default="shader")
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
    g = p.add_argument_group("prompt mode (concept fine-tuning and sampling)")
    g.add_argument("--sd-model", type=FsPath, help="local Stable Diffusion directory")
    g.add_argument("--samples", type=int, default=8)
    g.add_argument("--steps", type=int, default=50)
    g.add_argument("--concept", type=FsPath, help="a saved concept to reuse instead of fine-tuning")
    g.add_argument("--negative-prompt")
    g.add_argument("--device", help="torch device for the diffusion model")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .optimize.optimizer import save_png
    from .pipeline import customize
    from .svg import save_svg

    if args.iterations < 0:
        raise InputError("--iterations must be >= 0")
    if args.size < 16 or args.size > 4096:
        raise InputError("--size must be between 16 and 4096")
    if args.features == "dino" and args.dino_model is None:
        raise InputError("--features dino needs --dino-model DIR")
    from .optimize.losses import parse_loss_spec

    if "clip" in parse_loss_spec(args.loss) and args.clip_model is None:
        raise InputError("--loss clip needs --clip-model PATH")
    if args.prompt is not None and args.sd_model is None and args.concept is None:
        raise InputError("--prompt needs --sd-model DIR (or --concept DIR)")
    opt: dict[str, Any] = {"procrustes_reduction": args.procrustes}
    if args.lam:
        try:
            a, b = (float(v) for v in args.lam.split(","))
        except ValueError as exc:
            raise InputError(f"--lambda takes START,END, got {args.lam!r}") from exc
        opt.update(lambda_start=a, lambda_end=b)
    output: FsPath = args.output
    work: FsPath = args.work or output.with_name(output.stem + "_work")
    check_paths(args.exemplar, args.target, output, work)
    from .pipeline import check_work_folder, prepare_work_folder

    check_work_folder(work)
    exemplar = load_exemplar(args.exemplar)
    target = load_target_image(args.target) if args.target is not None else None
    work = prepare_work_folder(work)
    if args.prompt is not None:
        from .concept.pipeline import prompt_to_image

        target = prompt_to_image(
            exemplar, args.prompt, sd_model=args.sd_model, clip_model=args.clip_model, samples=args.samples,
            steps=args.steps, concept=args.concept, work=work / "concept", seed=args.seed,
            negative_prompt=args.negative_prompt, device=args.device,
        )
        save_png(work / "target.png", np.asarray(target, dtype=np.float32))
    res = customize(
        exemplar, target, work=work, iterations=args.iterations, size=args.size, features=args.features,
        dino_model=args.dino_model, loss=args.loss, clip_model=args.clip_model, backend=args.backend,
        seed=args.seed, checkpoint_every=args.checkpoint_every, resume=not args.no_resume,
        snapshot_every=args.snapshots, gif=args.gif, progress=not args.quiet, prompt=args.prompt,
        optimize_options=opt, reclaim=args.reclaim,
    )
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
    if metrics:
        print("metrics: " + ", ".join(f"{k} {_fmt(v)}" for k, v in metrics.items()))
    print(f"time: align {t.get('align', 0):.1f}s, optimize {opt_t.get('total', 0):.1f}s "
          f"(render {opt_t.get('render', 0):.1f}s, backward {opt_t.get('backward', 0):.1f}s), "
          f"total {t.get('total', 0):.1f}s")
    print(f"work folder: {work} (report.json, contact.png, initial.svg)")
    sys.stdout.flush()


__all__ = ["check_paths", "load_exemplar", "load_target_image", "register", "run"]
