#!/usr/bin/env python
"""Evaluate path alignment on the real pairs of ../shared/data (pairs.tsv + pairs_generated.tsv).

For each exemplar -> target pair: render the target SVG at 512 px over white (resvg, an
independent renderer; svgshade's own renderer when resvg-py is missing), make a degraded copy
(Gaussian blur sigma 1, colour jitter, noise sigma 4/255, JPEG quality 70) that looks more like
diffusion output, align the exemplar onto each image and score:

* precision / recall of reused paths: a reused exemplar path (data-source="exemplar:...") is
  correct when pairs_matches.tsv lists a counterpart for it and the moved path overlaps that
  target shape with IoU >= 0.5 at the working resolution;
* IoU: mean IoU of moved paths with their listed counterpart;
* paths: output path count / target path count; MSE: initial image error (output rendered at the
  working size vs the target render, RGB in [0, 1]); time: seconds per align() call.

Descriptors: weightfree, color, shape and "as-is" (the exemplar unchanged, no alignment).
The degradation and the tables' reading (shape indices of pairs_matches.tsv mapped to Scene
paths) are ``svgshade.evaluation``'s, shared with tools/eval.py and the tests.

    python tools/eval_alignment.py [--data DIR] [--split all|built|held]
        [--features weightfree,color,shape,as-is]
        [--variants clean,degraded] [--backend auto|shader|reference|polygon] [--every K]
        [--limit N] [--option key=value] [--json out.json]
        [--census [--after eval_out/per_pair.json]] [--table pairs.tsv] [--pairs REGEX]

``--json`` keeps per pair the per-path diagnostic: ``detail`` (each reused path: exemplar index,
``method|a=agreement|s=spill|f=fit|p=score|n=visible px``, IoU with its listed counterpart or
None), ``missed`` (listed paths not reused correctly), ``missed_agree`` (their in-place colour
agreement), ``missed_why`` (the test each failed: the report's ``left_out``), ``missed_level`` /
``listed_level`` (the listing's kind of match: exact, recolored, translated, rigid, scaled,
similar), ``census`` (why each was missed: :func:`census`) and ``ties`` (wrong reuses on a
target shape the listing's own rules accept as the same shape, see listing_ties).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import sys
import tempfile
import time
import warnings
from collections import defaultdict
from pathlib import Path as FsPath

import numpy as np

REPO = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import svgshade  # noqa: E402
from svgshade.align import align  # noqa: E402
from svgshade.align.components import prepare_image  # noqa: E402
from svgshade.align.segments import exemplar_segments  # noqa: E402
from svgshade.evaluation.degrade import degrade, render_target  # noqa: E402
from svgshade.evaluation.tables import (  # noqa: E402
    key_value,
    load_match_paths,
    load_pair,
    read_matches,
    read_pairs,
    shape_to_path,
)
from svgshade.geometry import mask_iou, path_mask, pixel_affine  # noqa: E402


def scene_image(scene: svgshade.Scene, w: int, h: int, backend: str) -> np.ndarray:
    return exemplar_segments(scene, w, h, backend).image


def listing_accepts(mp, ex_fn: str, tg_fn: str, e_shape: int, t_shape: int) -> bool:
    """Whether match_paths.py's own rules (any level) accept exemplar shape ``e_shape`` and target
    shape ``t_shape`` as the same shape: its match() run on just these two shapes."""
    a, wa = mp.shapes(ex_fn)
    b, wb = mp.shapes(tg_fn)
    orig = mp.shapes
    mp.shapes = lambda fn: ([a[e_shape]], wa) if fn == "A" else ([b[t_shape]], wb)
    try:
        return bool(mp.match("A", "B")[3])
    finally:
        mp.shapes = orig


def listing_ties(mp, ex_fn: str, tg_fn: str, ex_shape: dict[int, int], tg_shape: dict[int, int],
                 tmasks: list[np.ndarray], wrong: dict[int, np.ndarray], taken: set[int]) -> int:
    """How many wrong reuses land (IoU >= 0.5) on a target shape that the listing's own rules
    accept as the same shape and that no other reuse already stands for, one to one.

    ``ex_shape`` / ``tg_shape``: Scene path index -> match_paths shape index; ``tmasks``: every
    target path's mask. The listing is one-to-one and greedy by level, blind to position: two
    identical eyes can be listed crosswise, and an exemplar path's duplicate can take its
    counterpart. Diagnostic only: the precision in the tables does not count these as right."""
    ties = 0
    for e, mine in sorted(wrong.items()):
        if e not in ex_shape:
            continue
        for k, t_shape in tg_shape.items():
            if k not in taken and mask_iou(mine, tmasks[k]) >= 0.5 and listing_accepts(
                    mp, ex_fn, tg_fn, ex_shape[e], t_shape):
                taken.add(k)
                ties += 1
                break
    return ties


def evaluate_pair(row: dict, data: FsPath, mp, gt: dict, features: list[str], variants: list[str],
                  seed: int, size: int, backend: str, temperature: float | None,
                  threshold: float | None = None, extra: dict | None = None,
                  levels: dict | None = None) -> list[dict]:
    tg_fn = data / row["target_file"]
    exemplar, target, counterpart, n_gt = load_pair(row, data, mp, gt)
    ex_key, tg_key = str(data / row["exemplar_file"]), str(tg_fn)  # match_paths' cache keys
    ex_shape = {p: i for i, p in shape_to_path(*mp.shapes(ex_key), exemplar).items()}
    tg_shape = {p: i for i, p in shape_to_path(*mp.shapes(tg_key), target).items()}
    clean = render_target(tg_fn)
    images = {"clean": clean, "degraded": degrade(clean, seed)}
    out = []
    for variant in variants:
        img = images[variant]
        for feat in features:
            t0 = time.perf_counter()
            if feat == "as-is":
                scene = exemplar
                w, h = size, size
                reused = {i: i for i, p in enumerate(exemplar.paths)}
                methods = {i: "as-is|a=1|s=0" for i in reused}
                agree = []
                left_out = {}
                n_out = len(exemplar.paths)
                rep = None
            else:
                kw = {} if temperature is None else {"temperature": temperature}
                if threshold is not None:
                    kw["threshold"] = threshold
                kw.update(extra or {})
                scene, rep = align(exemplar, img, features=feat, size=size, backend=backend, **kw)
                w, h = rep.size
                reused, methods = {}, {}
                for k, p in enumerate(scene.paths):
                    src = p.attrs.get("data-source", "")
                    if src.startswith("exemplar:"):
                        m = next(m for m in rep.matches if m.path_id == src[len("exemplar:"):])
                        reused[m.path_index] = k
                        n_vis = int((rep.exemplar_ids == m.path_index).sum())
                        methods[m.path_index] = (f"{m.method}|a={m.agree:.2f}|s={m.spill:.2f}|f={m.fit:.2f}"
                                                 f"|p={m.score:.2f}|n={n_vis}|e={m.edges:.2f}")
                n_out = len(scene.paths)
                agree = rep.agree_in_place
                left_out = rep.left_out
            dt = time.perf_counter() - t0
            a_out = pixel_affine(scene, w, h)
            a_tg = pixel_affine(target, w, h)
            tp, tp_any, ious = 0, 0, []
            tmasks = [path_mask(p, w, h, a_tg) for p in target.paths]
            detail = []  # per reused path: exemplar index, method, IoU with its counterpart or None
            wrong, taken = {}, set()
            for e, k in reused.items():
                mine = path_mask(scene.paths[k], w, h, a_out)
                if e not in counterpart:  # lenient: does it stand for any target shape at all?
                    tp_any += any(mask_iou(mine, t) >= 0.5 for t in tmasks)
                    detail.append((e, methods[e], None))
                    wrong[e] = mine
                    continue
                v = mask_iou(mine, tmasks[counterpart[e]])
                ious.append(v)
                detail.append((e, methods[e], round(v, 3)))
                tp += v >= 0.5
                tp_any += v >= 0.5
                if v >= 0.5:
                    taken.add(counterpart[e])
                else:
                    wrong[e] = mine
            ties = (listing_ties(mp, ex_key, tg_key, ex_shape, tg_shape, tmasks, wrong, taken)
                    if feat != "as-is" else 0)
            missed = sorted(set(counterpart) - {e for e, _, v in detail if v is not None and v >= 0.5})
            why_missed = (census(missed, {e: v for e, _, v in detail}, rep, tmasks, counterpart)
                          if rep is not None else {})
            level = (levels or {}).get((row["exemplar_file"], row["target_file"]), {})
            level_of = {e: level.get(ex_shape.get(e), "?") for e in counterpart}
            ref, _ = prepare_image(clean, w, h)
            mse = float(((scene_image(scene, w, h, "polygon") - ref) ** 2).mean())
            out.append(dict(pair=f'{row["exemplar_file"]} -> {row["target_file"]}', category=row["category"],
                            table=row.get("table", ""), variant=variant, features=feat, n_gt=n_gt,
                            n_reused=len(reused), tp=int(tp), tp_any=int(tp_any), ties=int(ties),
                            ious=ious, detail=detail, missed=missed,
                            missed_agree=[round(agree[e], 2) for e in missed if e < len(agree)],
                            missed_why=[left_out.get(e, "reused, not on its counterpart") for e in missed],
                            missed_level=[level_of[e] for e in missed],
                            census=[why_missed.get(e, ["as-is", ""]) for e in missed],
                            listed_level=sorted(level_of.values()),
                            n_out=n_out,
                            n_target=len(target.paths), mse=mse, time=dt))
    return out


CENSUS = ("not matchable", "not matched", "wrong component", "registration off", "accepted then dropped")


def census(missed: list[int], iou: dict[int, float | None], rep, tmasks: list[np.ndarray],  # noqa: ANN001
           counterpart: dict[int, int]) -> dict[int, list[str]]:
    """Why each missed listed counterpart was missed: exemplar path -> [class, detail].

    Classes (:data:`CENSUS`), from the report's ``claimed`` (the components each path claimed at
    match time, before registration), ``left_out`` and the reuse's IoU: *not matchable* (too few
    visible pixels, draws nothing); *not matched* (claimed nothing); *wrong component* (what it
    claimed lies mostly, >= half its pixels, outside the counterpart's target shape); *registration
    off* (right component, but the move failed the fit test or landed under IoU 0.5); *accepted
    then dropped* (right component, a fitting move, refused by an acceptance or follow test).
    The detail names the test, and for match failures the rank of the right component (the one
    overlapping the counterpart most) in the path's descriptor probabilities."""
    out: dict[int, list[str]] = {}
    for e in missed:
        why = rep.left_out.get(e, "")
        target = tmasks[counterpart[e]]
        cs = rep.claimed.get(e, [])
        inside = np.bincount(rep.labels[target & (rep.labels >= 0)], minlength=rep.n_components)
        right_c = int(np.argmax(inside)) if inside.any() else -1
        rank = ""
        if right_c >= 0 and rep.probability is not None and e < len(rep.probability):
            row = rep.probability[e]
            rank = (f"right component ranked {int((row > row[right_c]).sum()) + 1}, "
                    f"p={row[right_c]:.2f}, c{right_c}")
        if "visible px" in why or why == "draws nothing":
            out[e] = ["not matchable", why]
            continue
        if not cs:
            out[e] = ["not matched", rank]
            continue
        region = np.isin(rep.labels, cs)
        if float((region & target).sum()) < 0.5 * float(region.sum()):
            out[e] = ["wrong component", f"{why or 'reused'}; {rank}"]
        elif e in iou or why.startswith(("fit ", "render score")):
            out[e] = ["registration off", why or f"reused at IoU {iou.get(e)}"]
        else:
            out[e] = ["accepted then dropped", why]
    return out


def census_lines(rows: list[dict]) -> str:
    """Missed counterparts per census class, with the most frequent details of each."""
    n: dict[str, int] = defaultdict(int)
    details: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for r in rows:
        for cls, det in r.get("census", []):
            n[cls] += 1
            details[cls][det.split(";")[0].split(":")[0].split(" 0.")[0].split(" <")[0]] += 1
    total = sum(n.values())
    lines = [f"census of {total} missed listed counterparts:"]
    for cls in [*CENSUS, "as-is"]:
        if n[cls]:
            ranked = sorted(details[cls].items(), key=lambda kv: -kv[1])[:4]
            top = ", ".join(f"{k or '-'} {v}" for k, v in ranked)
            lines.append(f"  {cls}: {n[cls]} ({top})")
    return "\n".join(lines)


def after_optimization(rows: list[dict], per_pair: FsPath) -> str:
    """The census's last class: counterparts right at alignment time that the optimization (an
    ``tools/eval.py`` run's per_pair.json on the same pairs, method svgshade) moved off."""
    done = [r for r in json.loads(per_pair.read_text()) if r["method"] == "svgshade"]
    pairs = {r["pair"] for r in done} & {r["pair"] for r in rows}
    right_al = {(r["pair"], e) for r in rows if r["pair"] in pairs for e, _, v in r["detail"]
                if v is not None and v >= 0.5}
    right_ev = {(r["pair"], e) for r in done if r["pair"] in pairs for e in r["reuse_right"]}
    return (f"  reused but the optimization moved it: {len(right_al - right_ev)} (of {len(right_al)} "
            f"right at alignment on the {len(pairs)} pairs of {per_pair}; "
            f"{len(right_ev - right_al)} missed at alignment and right after)")


def summarize(rows: list[dict], key: str) -> dict:
    g = defaultdict(list)
    for r in rows:
        g[r[key]].append(r)
    res = {}
    for k, rs in sorted(g.items()):
        tp = sum(r["tp"] for r in rs)
        tpa = sum(r.get("tp_any", r["tp"]) for r in rs)
        reused = sum(r["n_reused"] for r in rs)
        ngt = sum(r["n_gt"] for r in rs)
        ious = [v for r in rs for v in r["ious"]]
        nan = float("nan")
        res[k] = dict(pairs=len(rs), precision=tp / reused if reused else nan,
                      precision_any=tpa / reused if reused else nan,
                      recall=tp / ngt if ngt else nan, iou=float(np.mean(ious)) if ious else nan,
                      paths=float(np.mean([r["n_out"] / max(r["n_target"], 1) for r in rs])),
                      mse=float(np.mean([r["mse"] for r in rs])),
                      time=float(np.mean([r["time"] for r in rs])),
                      time_max=float(np.max([r["time"] for r in rs])))
    return res


def wrong_reuses(rows: list[dict]) -> str:
    """One line: how many reused paths are wrong, how many of those have no listed counterpart
    at all, and wrong / reused per registration method."""
    wrong = unlisted = 0
    kinds: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for r in rows:
        for _, method, v in r["detail"]:
            kind = method.split("|")[0].split(":")[0]
            bad = v is None or v < 0.5
            kinds[kind][0] += bad
            kinds[kind][1] += 1
            wrong += bad
            unlisted += v is None
    per = ", ".join(f"{k} {b}/{n}" for k, (b, n) in sorted(kinds.items()))
    ties = sum(r.get("ties", 0) for r in rows)
    tp = sum(r["tp"] for r in rows)
    reused = sum(r["n_reused"] for r in rows)
    return (f"\nwrong reuses: {wrong} ({unlisted} with no listed counterpart); "
            f"wrong / reused by method: {per}"
            f"\nof the wrong ones, {ties} land on a target shape the listing's own rules accept as the "
            f"same shape, one to one (listed crosswise, or given to a duplicate); counted right, precision "
            f"would be {(tp + ties) / max(reused, 1):.3f} (diagnostic, not the table's)")


def missed_by_level(rows: list[dict], name: str) -> str:
    """One line: listed counterparts missed / listed, per kind of match the listing gives them."""
    listed: dict[str, int] = defaultdict(int)
    missed: dict[str, int] = defaultdict(int)
    for r in rows:
        for lv in r["listed_level"]:
            listed[lv] += 1
        for lv in r["missed_level"]:
            missed[lv] += 1
    per = ", ".join(f"{lv} {missed[lv]}/{n}" for lv, n in sorted(listed.items()))
    return f"missed / listed by the listing's level ({name}): {per}" if rows else ""


def table(res: dict, title: str) -> str:
    lines = [f"\n**{title}**\n",
             "| group | pairs | precision | prec. (any) | recall | IoU | paths out/target | MSE "
             "| s/pair (max) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k, v in res.items():
        lines.append(f"| {k} | {v['pairs']} | {v['precision']:.3f} | {v['precision_any']:.3f} | "
                     f"{v['recall']:.3f} | {v['iou']:.3f} | "
                     f"{v['paths']:.2f} | {v['mse']:.4f} | {v['time']:.2f} ({v['time_max']:.2f}) |")
    return "\n".join(lines)


def bench(data: FsPath, backend: str, size: int, repeats: int = 3) -> int:
    """Seconds per align() of every 18-22-path exemplar onto its degraded 512 px target."""
    rows = read_pairs(data, ("pairs.tsv", "pairs_generated.tsv"))
    print("| exemplar -> target | paths | backend | best of 3 s | stages (s) |\n|---|---|---|---|---|")
    for i, row in enumerate(rows):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ex = svgshade.load_svg(data / row["exemplar_file"])
        if not 18 <= len(ex.paths) <= 22:
            continue
        img = degrade(render_target(data / row["target_file"]), i)
        best, rep = np.inf, None
        for _ in range(repeats):
            t0 = time.perf_counter()
            _, rep = align(ex, img, size=size, backend=backend)
            best = min(best, time.perf_counter() - t0)
        stages = ", ".join(f"{k} {v:.2f}" for k, v in rep.timings.items() if k != "total")
        print(f"| {row['exemplar_file']} -> {row['target_file']} | {len(ex.paths)} | {rep.backend} | "
              f"{best:.2f} | {stages} |")
    return 0


def write_json(out: FsPath, results: list[dict]) -> None:
    """The per-pair rows so far, replaced atomically (a reader never sees half a file)."""
    fd, tmp = tempfile.mkstemp(dir=out.parent or ".", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(results, f, indent=1)
    os.replace(tmp, out)


def _split():  # noqa: ANN202 - a module (issue 18's honest split)
    spec = importlib.util.spec_from_file_location("split", REPO / "tools" / "split.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--features", default="weightfree,color,shape,as-is")
    ap.add_argument("--variants", default="clean,degraded")
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--split", default="all", choices=("all", "built", "held"),  # issue 18: tools/split.py
                    help="the pairs of one part of the honest split (tools/split.py)")
    ap.add_argument("--every", type=int, default=1, help="use every k-th pair (quick sweeps)")
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--temperature", type=float, default=None)
    ap.add_argument("--threshold", type=float, default=None)
    ap.add_argument("--option", action="append", default=[], type=key_value, metavar="KEY=VALUE",
                    help="an AlignOptions field as key=value (float), repeatable")
    ap.add_argument("--json", default=None, help="write per-pair results here")
    ap.add_argument("--by", default="category", help="group rows by this field (category or pair)")
    ap.add_argument("--census", action="store_true",
                    help="print why each missed listed counterpart was missed, per class (pairs.tsv rows)")
    ap.add_argument("--after", default="", metavar="PER_PAIR_JSON",
                    help="with --census: an eval.py per_pair.json, for what the optimization moved off")
    ap.add_argument("--pairs", default="", help="regex on 'exemplar -> target' to select pairs")
    ap.add_argument("--table", default="",
                    help="only the pairs of this table (pairs.tsv, pairs_generated.tsv)")
    ap.add_argument("--bench", action="store_true",
                    help="only time align() on the exemplars with 18-22 paths at 512 px input")
    args = ap.parse_args(argv)
    data = FsPath(args.data)
    if args.bench:
        return bench(data, args.backend, args.size)
    if not (data / "pairs.tsv").is_file():
        print(f"eval_alignment: no pairs.tsv in {data}", file=sys.stderr)
        return 2
    mp = load_match_paths(data)
    rows = read_pairs(data, ("pairs.tsv", "pairs_generated.tsv"))  # each with its degradation seed
    gt, levels = read_matches(data)
    rows = _split().select(rows, args.split)  # issue 18: per table, before --every/--limit
    if args.table:
        rows = [r for r in rows if r["table"] == args.table]
    if args.pairs:
        rows = [r for r in rows if re.search(args.pairs, f'{r["exemplar_file"]} -> {r["target_file"]}')]
    rows = rows[:: max(args.every, 1)]
    if args.limit:
        rows = rows[: args.limit]
    extra = dict(args.option)
    feats = args.features.split(",")
    variants = args.variants.split(",")
    results = []
    from tqdm import tqdm

    for row in tqdm(rows, desc="pairs", file=sys.stderr):
        try:
            results += evaluate_pair(row, data, mp, gt, feats, variants, int(row["_seed"]), args.size,
                                     args.backend, args.temperature, args.threshold, extra, levels)
        except svgshade.SvgshadeError as exc:
            print(f"skip {row['exemplar_file']} -> {row['target_file']}: {exc}", file=sys.stderr)
        if args.json:  # after every pair: a run cut short is still a usable, reproducible result
            write_json(FsPath(args.json), results)
    for variant in variants:
        for feat in feats:
            sel = [r for r in results if r["variant"] == variant and r["features"] == feat]
            res = summarize(sel, args.by)
            shared = [r for r in sel if r["n_gt"] > 0]
            res.update({"ALL": summarize(sel, "variant")[variant] if sel else {},
                        "ALL shared>0": summarize(shared, "variant")[variant] if shared else {}})
            res.update({f"shared>0, {k}": v for k, v in summarize(shared, "table").items()})
            print(table({k: v for k, v in res.items() if v}, f"{variant} / {feat}"))
            print(wrong_reuses(shared))
            print(missed_by_level([r for r in shared if r["table"] == "pairs.tsv"], "pairs.tsv"))
            if args.census:
                print(census_lines([r for r in shared if r["table"] == "pairs.tsv"]))
                if args.after:
                    print(after_optimization(sel, FsPath(args.after)))
    if args.json:
        write_json(FsPath(args.json), results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
