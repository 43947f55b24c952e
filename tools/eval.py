#!/usr/bin/env python
"""The paper's Table 1 on ../shared/data/pairs.tsv: svgshade against its ablations and baselines.

For each exemplar -> target pair the target SVG is rendered (resvg, 512 px over white) and degraded
exactly as in ``tools/eval_alignment.py`` (blur, colour jitter, noise, JPEG q70: both use
``svgshade.evaluation.degrade``); that image is
the "customized image" every method gets. Methods:

* ``svgshade``: weight-free alignment + optimization (the defaults);
* ``no-align``: the exemplar itself as the initialization, then optimization;
* ``color`` / ``shape``: alignment matching on colour-only / shape-only descriptors, then optimization;
* ``no-procrustes``: svgshade with λ = 0;
* ``tracing``: every image component traced, nothing reused, no optimization (Potrace-like);
* ``vtracer``: the vtracer package (PyPI) on the same image, the external tracing peer;
* ``gt``: the ground-truth target SVG itself, scored the same way (the ceiling).

Columns: Sim_s, Smooth, Sim_cus (``svgshade.metrics``, against the degraded image), paths, reuse
recall (listed counterparts in pairs_matches.tsv whose reused path ends with IoU >= 0.5 against the
target shape, at 224²), seconds per pair. Markdown and CSV out, one contact sheet per pair. After
the table, for svgshade and each other reusing method: how many counterparts either one recovers
(the headroom of a per-path choice between them; ``reuse_right`` in per_pair.json lists them).

    python tools/eval.py [--data DIR] [--out DIR] [--limit N] [--pairs REGEX] [--iterations 200]
        [--methods svgshade,no-align,...] [--backend reference|shader] [--align-option KEY=VALUE]
"""

from __future__ import annotations

import argparse
import copy
import csv
import importlib.util
import io
import json
import re
import sys
import time
import warnings
from collections import defaultdict
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import torch

REPO = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import svgshade  # noqa: E402
from svgshade.config import CustomizeConfig, set_align_option  # noqa: E402
from svgshade.evaluation.degrade import degrade, render_target  # noqa: E402
from svgshade.evaluation.tables import key_value, load_match_paths, load_pair  # noqa: E402
from svgshade.fileio import atomic_write_bytes, contact_sheet  # noqa: E402
from svgshade.geometry import mask_iou, path_mask, pixel_affine  # noqa: E402
from svgshade.metrics import compute_metrics  # noqa: E402
from svgshade.pipeline import customize, render_rgb, run_alignment  # noqa: E402

METHODS = ("svgshade", "no-align", "color", "shape", "tracing", "vtracer", "no-procrustes", "gt")
REUSES_NOTHING = ("tracing", "vtracer", "gt")  # by construction: no reuse recall is measured for them


def vtracer_scene(rgb: np.ndarray) -> svgshade.Scene:
    """vtracer's colour tracing of the image, loaded back as a Scene in the image's pixel units."""
    import vtracer
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    svg = vtracer.convert_raw_image_to_svg(buf.getvalue(), img_format="png", colormode="color",
                                           hierarchical="stacked", mode="spline")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return svgshade.load_svg(svg.encode())


def rescale_to(scene: svgshade.Scene, like: svgshade.Scene) -> svgshade.Scene:
    """Map ``scene``'s viewBox onto ``like``'s (so Sim_s compares the same unit canvas)."""
    out = scene.clone()
    x0, y0, w0, h0 = scene.canvas.view_box
    x1, y1, w1, h1 = like.canvas.view_box
    s = torch.tensor([w1 / w0, h1 / h0])
    for p in out.paths:
        p.points = (p.points - torch.tensor([x0, y0])) * s.to(p.points) + torch.tensor([x1, y1]).to(p.points)
        if p.stroke is not None:
            p.stroke.width = p.stroke.width * float(s.mean())
    out.canvas = like.canvas
    return out


def reuse_recall(scene: svgshade.Scene, exemplar: svgshade.Scene, target: svgshade.Scene,
                 counterpart: dict[int, int], identity: bool, size: int = 224) -> tuple[list[int], int]:
    """(exemplar paths whose reuse lands on its counterpart with IoU >= 0.5, counterparts listed)."""
    reused: dict[int, int] = {}
    if identity:
        reused = {i: i for i in range(len(scene.paths))}
    else:
        ids = {p.id: i for i, p in enumerate(exemplar.paths) if p.id}
        for k, p in enumerate(scene.paths):
            src = p.attrs.get("data-source", "")
            if src.startswith("exemplar:"):
                key = src[len("exemplar:"):]
                if key in ids:
                    reused[ids[key]] = k
                elif key.startswith("p") and key[1:].isdigit():  # align's name for an id-less path
                    reused[int(key[1:])] = k
    a_out = pixel_affine(scene, size, size)
    a_tg = pixel_affine(target, size, size)
    right = []
    for e, k in sorted(reused.items()):
        if e in counterpart:
            m = path_mask(scene.paths[k], size, size, a_out)
            t = path_mask(target.paths[counterpart[e]], size, size, a_tg)
            if mask_iou(m, t) >= 0.5:
                right.append(int(e))
    return right, len(counterpart)


def align_options(args: argparse.Namespace) -> Any:
    """The alignment's options here: the defaults (224² whatever --size) on the chosen backend,
    with the ``--align-option`` settings."""
    from svgshade.align.align import AlignOptions

    opts = AlignOptions()
    set_align_option(opts, "backend", args.backend)
    for text in args.align_option:  # KEY=VALUE, the value taking the field's type
        key, _, value = text.partition("=")
        set_align_option(opts, key, value)
    return opts


def _split():  # noqa: ANN202 - a module (issue 18's honest split)
    spec = importlib.util.spec_from_file_location("split", REPO / "tools" / "split.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def customize_config(args: argparse.Namespace, optimize: dict[str, Any]) -> CustomizeConfig:
    """customize's config for one method: the run's settings, reclaim, repair, the optimizer overrides."""
    options: dict[str, Any] = dict(iterations=args.iterations, size=args.size, backend=args.backend,
                                   quiet=True, metrics=False, checkpoint_every=0, reclaim=args.reclaim,
                                   repair=args.repair)
    options.update({f"reclaim.{k}": v for k, v in args.reclaim_option})
    options.update({f"optimize.{k}": v for k, v in optimize.items()})
    return CustomizeConfig.from_options(options)


def optimize_options(args: argparse.Namespace) -> dict[str, Any]:
    """OptimizeConfig overrides from the command line (tuning runs)."""
    opt: dict[str, Any] = {"procrustes_reduction": args.procrustes_reduction}
    if args.lam:
        a, b = (float(v) for v in args.lam.split(","))
        opt.update(lambda_start=a, lambda_end=b)
    if args.lr_points is not None:
        opt["lr_points"] = args.lr_points
    if args.lr_final is not None:
        opt["lr_final"] = args.lr_final
    if args.size_lr_ref is not None:
        opt["size_lr_ref"] = args.size_lr_ref
    if args.lr_widths is not None:
        opt["lr_widths"] = args.lr_widths
    if args.points_warmup is not None:
        opt["points_warmup"] = args.points_warmup
    return opt


def evaluate_pair(row: dict[str, str], data: FsPath, mp: Any, gt: dict, methods: list[str],
                  args: argparse.Namespace, seed: int, sheets: FsPath) -> list[dict[str, Any]]:
    tg_fn = data / row["target_file"]
    exemplar, target, counterpart, _ = load_pair(row, data, mp, gt)
    image = degrade(render_target(tg_fn), seed)  # uint8 RGB
    target_img = image.astype(np.float32) / 255.0
    aligned: dict[str, svgshade.Scene] = {}
    align_seconds: dict[str, float] = {}
    out: list[dict[str, Any]] = []
    results_svg: dict[str, svgshade.Scene] = {}
    panels = [("exemplar", render_rgb(exemplar, args.size, backend=args.backend)),
              ("target", target_img)]
    for method in methods:
        t0 = time.perf_counter()
        identity = reused_alignment = False
        feats = ""
        if method == "gt":
            scene = target
        elif method == "vtracer":
            scene = rescale_to(vtracer_scene(image), target)
        elif method == "tracing":  # an exemplar with no paths: every component is traced, none reused
            blank = svgshade.Scene(canvas=copy.deepcopy(exemplar.canvas), paths=[])
            scene, _ = run_alignment(blank, target_img, options=align_options(args))
        elif method == "no-align":
            identity = True
            scene = customize(exemplar, target_img, customize_config(args, optimize_options(args)),
                              initial=exemplar).scene
        else:
            feats = {"color": "color", "shape": "shape"}.get(method, "weightfree")
            opt = optimize_options(args)
            if method == "no-procrustes":
                opt.update(lambda_start=0.0, lambda_end=0.0)
            init = aligned.get(feats)
            reused_alignment = init is not None
            if init is None:
                ta = time.perf_counter()
                init, _ = run_alignment(exemplar, target_img, features=feats, options=align_options(args))
                aligned[feats] = init
                align_seconds[feats] = time.perf_counter() - ta
            scene = customize(exemplar, target_img, customize_config(args, opt), initial=init).scene
            # customize(initial=...) copies the attrs, so data-source provenance is kept.
        seconds = time.perf_counter() - t0
        if reused_alignment:
            seconds += align_seconds[feats]  # charge the shared alignment to every method using it
        m = compute_metrics(exemplar, scene, target_img, backend=args.backend)
        right, n_gt = ([], len(counterpart)) if method in REUSES_NOTHING else \
            reuse_recall(scene, exemplar, target, counterpart, identity)
        tp = n_gt if method == "gt" else len(right)
        out.append(dict(pair=f'{row["exemplar_file"]} -> {row["target_file"]}', category=row["category"],
                        method=method, sim_s=m["sim_s"], smooth=m["smoothness"], sim_cus=m["sim_cus"],
                        paths=len(scene.paths), target_paths=len(target.paths), reuse_tp=tp, reuse_n=n_gt,
                        reuse_right=right, seconds=seconds))
        panels.append((method, render_rgb(scene, args.size, backend=args.backend)))
        results_svg[method] = scene
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", f'{row["exemplar_file"]}__{row["target_file"]}')
    if args.save_svg:
        (sheets.parent / "svg" / name).mkdir(parents=True, exist_ok=True)
        for method, scene in results_svg.items():
            svgshade.save_svg(scene, sheets.parent / "svg" / name / f"{method}.svg")
    contact_sheet(panels, sheets / f"{name}.png", cell=160)
    return out


def summarize(rows: list[dict[str, Any]], methods: list[str]) -> list[dict[str, Any]]:
    by = defaultdict(list)
    for r in rows:
        by[r["method"]].append(r)
    table = []
    for meth in methods:
        rs = by.get(meth, [])
        if not rs:
            continue
        n_gt = sum(r["reuse_n"] for r in rs)
        table.append(dict(
            method=meth, pairs=len(rs),
            sim_s=float(np.mean([r["sim_s"] for r in rs])),
            smooth=float(np.mean([r["smooth"] for r in rs])),
            sim_cus=float(np.mean([r["sim_cus"] for r in rs])),
            paths=float(np.mean([r["paths"] for r in rs])),
            paths_ratio=float(np.mean([r["paths"] / max(r["target_paths"], 1) for r in rs])),
            reuse_recall=(sum(r["reuse_tp"] for r in rs) / n_gt) if n_gt else float("nan"),
            seconds=float(np.mean([r["seconds"] for r in rs])),
        ))
    return table


def recall_unions(rows: list[dict[str, Any]], methods: list[str], first: str = "svgshade") -> str:
    """How many listed counterparts ``first`` or another reusing method recovers: the headroom a
    per-path choice between their results would have (diagnostic, not a column of the table)."""
    reusing = [m for m in methods if m not in REUSES_NOTHING]
    if first not in reusing or len(reusing) < 2:
        return ""
    right: dict[str, set] = defaultdict(set)
    n_gt: dict[str, int] = {}
    for r in rows:
        right[r["method"]] |= {(r["pair"], e) for e in r["reuse_right"]}
        n_gt[r["pair"]] = r["reuse_n"]
    total = sum(n_gt.values())
    lines = []
    for m in reusing:
        if m != first and total:
            both = right[first] | right[m]
            lines.append(f"recovered by {first} or {m}: {len(both)} of {total} ({len(both) / total:.3f}); "
                         f"{m} alone recovers {len(right[m] - right[first])} that {first} misses")
    return "\n".join(lines) + ("\n" if lines else "")


def markdown(table: list[dict[str, Any]], title: str) -> str:
    lines = [f"**{title}**", "",
             "| method | pairs | Sim_s | Smooth | Sim_cus | paths (÷ GT) | reuse recall | s/pair |",
             "|---|---|---|---|---|---|---|---|"]
    for t in table:
        reuses_nothing = t["method"] in REUSES_NOTHING
        rec = "—" if reuses_nothing or np.isnan(t["reuse_recall"]) else f"{t['reuse_recall']:.3f}"
        lines.append(f"| {t['method']} | {t['pairs']} | {t['sim_s']:.4f} | {t['smooth']:.4f} | "
                     f"{t['sim_cus']:.4f} | {t['paths']:.1f} ({t['paths_ratio']:.2f}) | {rec} | "
                     f"{t['seconds']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=FsPath, default=REPO.parent / "shared" / "data")
    ap.add_argument("--out", type=FsPath, default=FsPath("eval_out"))
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--per-source", type=int, default=0, metavar="N",
                    help="the first N pairs of each source (twemoji, openmoji, fluent-emoji-flat)")
    ap.add_argument("--pairs", default="", help="regex on 'exemplar -> target' to select pairs")
    ap.add_argument("--split", default="all", choices=("all", "built", "held"),  # issue 18: tools/split.py
                    help="the pairs of one part of the honest split (tools/split.py)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--save-svg", action="store_true",
                    help="also write each method's result SVG (svg/PAIR/METHOD.svg)")
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--reclaim", action="store_true",
                    help="customize(reclaim=True): left-out exemplar paths taken back after a free run")
    ap.add_argument("--reclaim-option", action="append", default=[], type=key_value, metavar="KEY=VALUE",
                    help="reclaim option (min_iou, max_delta_e, iterations, size); repeatable")
    ap.add_argument("--backend", default="reference", choices=("reference", "shader"))
    ap.add_argument("--align-option", action="append", default=[], metavar="KEY=VALUE",
                    help="an alignment option by its flat name (render_match=true), repeatable")
    ap.add_argument("--repair", action=argparse.BooleanOptionalAction, default=True,  # issue 18
                    help="customize with the residual repair (customize's default; --no-repair: without; "
                         "docs/repair.md)")
    ap.add_argument("--procrustes-reduction", default="mean", choices=("mean", "sum"),
                    help="Procrustes over windows: mean (released code, default) or sum (paper)")
    ap.add_argument("--lambda", dest="lam", default=None, metavar="START,END",
                    help="Procrustes weight ramp (default: the optimizer's)")
    ap.add_argument("--lr-points", type=float, default=None, help="points lr in px at 224² (default 1)")
    ap.add_argument("--lr-final", type=float, default=None, help="lr factor at the last iteration (0.4)")
    ap.add_argument("--size-lr-ref", type=float, default=None,
                    help="paths smaller than this (px at 224²) get a smaller points lr (32; 0: off)")
    ap.add_argument("--lr-widths", type=float, default=None,
                    help="stroke widths lr in px at 224² (0: fixed, the paper, default; 0.02 measured)")
    ap.add_argument("--points-warmup", type=float, default=None,
                    help="share of the iterations over which the points lr ramps up (0.1; 0: off)")
    args = ap.parse_args(argv)
    if not (args.data / "pairs.tsv").is_file():
        print(f"eval: no pairs.tsv in {args.data}", file=sys.stderr)
        return 2
    methods = [m for m in args.methods.split(",") if m]
    bad = set(methods) - set(METHODS)
    if bad:
        print(f"eval: unknown methods {sorted(bad)}; choose from {', '.join(METHODS)}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    mp = load_match_paths(args.data)
    with open(args.data / "pairs.tsv", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for i, r in enumerate(rows):  # the degradation seed: a pair's target is the same in any subset
        r["_seed"] = str(i)
    rows = _split().select(rows, args.split)  # issue 18: before any other filter
    if args.pairs:
        rows = [r for r in rows if re.search(args.pairs, f'{r["exemplar_file"]} -> {r["target_file"]}')]
    if args.per_source:
        seen: dict[str, int] = defaultdict(int)
        picked = []
        for r in rows:
            if seen[r["source"]] < args.per_source:
                seen[r["source"]] += 1
                picked.append(r)
        rows = picked
    if args.limit:
        rows = rows[: args.limit]
    gt: dict = defaultdict(list)
    with open(args.data / "pairs_matches.tsv", newline="") as f:
        for r in csv.DictReader(f, delimiter="\t"):
            key = (r["exemplar_file"], r["target_file"])
            gt[key].append((int(r["exemplar_shape"]), int(r["target_shape"])))
    args.out.mkdir(parents=True, exist_ok=True)
    sheets = args.out / "sheets"
    sheets.mkdir(exist_ok=True)
    if args.save_svg:
        (args.out / "svg").mkdir(exist_ok=True)
    from tqdm import tqdm

    results: list[dict[str, Any]] = []
    for row in tqdm(rows, desc="pairs", file=sys.stderr):
        try:
            results += evaluate_pair(row, args.data, mp, gt, methods, args, int(row["_seed"]), sheets)
        except svgshade.SvgshadeError as exc:
            print(f"skip {row['exemplar_file']} -> {row['target_file']}: {exc}", file=sys.stderr)
        # Partial results survive an interrupted run.
        atomic_write_bytes(args.out / "per_pair.json", json.dumps(results, indent=1).encode())
    table = summarize(results, methods)
    title = (f"{len(rows)} pairs of pairs.tsv (split {args.split}), degraded targets, "
             f"{args.iterations} iterations at {args.size}², backend {args.backend}, "
             f"repair {args.repair}, optimizer overrides {optimize_options(args)}")
    md = markdown(table, title)
    print(md)
    print(recall_unions(results, methods))
    atomic_write_bytes(args.out / "table.md", md.encode())
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(table[0]) if table else ["method"])
    w.writeheader()
    w.writerows(table)
    atomic_write_bytes(args.out / "table.csv", buf.getvalue().encode())
    buf = io.StringIO()
    if results:
        w = csv.DictWriter(buf, fieldnames=list(results[0]))
        w.writeheader()
        w.writerows(results)
    atomic_write_bytes(args.out / "per_pair.csv", buf.getvalue().encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
