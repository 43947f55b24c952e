#!/usr/bin/env python
"""Probes of issue 18's missed reuses: could image evidence alone place the paths alignment left out?

Diagnostic only (nothing here changes ``align``). For each pair, ``align`` runs with its defaults
on the degraded target (as ``tools/eval_alignment.py`` does); then, for every exemplar path that
it did not reuse and that shows enough pixels to be matched:

* **oracle**: when the listing (pairs_matches.tsv) gives the path a counterpart, the image's
  evidence for that target shape itself (the score below, at the counterpart's own place): are
  the missed parts there to be found?
* **boundary search**: the best similarity move of the path's whole shape (rotations -40..40 deg,
  scales 0.45..2.2, every shift by correlation) by the same score; the probe asks whether the
  best move lands on the listed counterpart (``right``, IoU >= 0.5), elsewhere (``wrong``) or,
  for a path with no counterpart, anywhere at all (``none``: a placement nobody should make);
* **shared move**: the move of a reused neighbour (each distinct move of a moved reused path)
  that gives the path the best colour agreement (``Frame.agree_at``): parts that moved together.

The score of a placed shape T: the geometric mean of *fill* (share of T on pixels of the path's
calibrated colour, Delta E < 20), *edge* (share of T's outline on that colour's boundary, 1 px
slack) and *ring* (share of a 2 px ring outside T that is not that colour); pixels of paths
already reused are neutral (left out of every share), and a placement more than half on them is
not counted. A probe is useful when some threshold keeps right placements and drops the others;
the table prints, per threshold, how many of each the probe would place.

    python tools/align_probes.py [--data DIR] [--split all|built|held] [--pairs REGEX] [--json F]
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
import warnings
from collections import Counter
from pathlib import Path as FsPath

import cv2
import numpy as np

REPO = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))

from split import select  # noqa: E402

from svgshade.align import align  # noqa: E402
from svgshade.align.components import find_components  # noqa: E402
from svgshade.align.frame import Frame  # noqa: E402
from svgshade.align.options import AlignOptions  # noqa: E402
from svgshade.align.segments import exemplar_segments  # noqa: E402
from svgshade.evaluation.degrade import degrade, render_target  # noqa: E402
from svgshade.evaluation.tables import load_match_paths, load_pair, read_matches  # noqa: E402
from svgshade.geometry import mask_iou, path_mask, pixel_affine  # noqa: E402

K3 = np.ones((3, 3), np.uint8)
K5 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
ROTATIONS = np.arange(-40, 41, 10)
SCALES = np.geomspace(0.45, 2.2, 14)
THRESHOLDS = (0.6, 0.7, 0.8, 0.85, 0.9, 0.95)


def _dilate(m: np.ndarray, k: np.ndarray) -> np.ndarray:
    return cv2.dilate(m.astype(np.uint8), k) > 0


def evidence(colour_mask: np.ndarray, neutral: np.ndarray) -> dict[str, np.ndarray]:
    """The per-pixel maps the score correlates with: good fill, good boundary, good ring, neutral."""
    boundary = colour_mask & _dilate(~colour_mask, K3)
    return {"fill": colour_mask & ~neutral, "edge": _dilate(boundary, K3) & ~neutral,
            "ring": ~colour_mask & ~neutral, "neutral": neutral}


def _parts(shape: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A placed shape (padded by 2 px), its 1 px outline and the 2 px ring around it."""
    t = np.pad(shape, 2)
    outline = t & ~(cv2.erode(t.astype(np.uint8), K3, borderValue=0) > 0)
    return t, outline, _dilate(t, K5) & ~t


def score_maps(ev: dict[str, np.ndarray], shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Score of ``shape`` at every shift (correlation), and the share of it on neutral pixels."""
    t, outline, ring = _parts(shape)
    th, tw = t.shape

    def corr(a: np.ndarray, tmpl: np.ndarray) -> np.ndarray:
        pad = np.pad(a.astype(np.float32), ((th, th), (tw, tw)))
        return cv2.matchTemplate(pad, tmpl.astype(np.float32), cv2.TM_CCORR)

    n_t, n_o, n_r = float(t.sum()), float(outline.sum()), float(ring.sum())
    neu_t, neu_o, neu_r = (corr(ev["neutral"], x) for x in (t, outline, ring))
    fill = corr(ev["fill"], t) / np.maximum(n_t - neu_t, 1.0)
    edge = corr(ev["edge"], outline) / np.maximum(n_o - neu_o, 1.0)
    ring_s = corr(ev["ring"], ring) / np.maximum(n_r - neu_r, 1.0)
    score = np.cbrt(np.clip(fill, 0, 1) * np.clip(edge, 0, 1) * np.clip(ring_s, 0, 1))
    return score, neu_t / max(n_t, 1.0)


def score_at(ev: dict[str, np.ndarray], mask: np.ndarray) -> float:
    """The score of a shape where it stands (the oracle)."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return 0.0
    y0, x0 = ys.min(), xs.min()
    crop = mask[y0:ys.max() + 1, x0:xs.max() + 1]
    score, neu = score_maps(ev, crop)
    th, tw = crop.shape[0] + 4, crop.shape[1] + 4
    k = (y0 - 2 + th, x0 - 2 + tw)  # the correlation index of the shape's own place
    return float(score[k]) if neu[k] < 0.5 else 0.0


def boundary_search(ev: dict[str, np.ndarray], full: np.ndarray) -> tuple[float, np.ndarray | None]:
    """The best similarity placement of a shape by its score: (score, placed mask)."""
    ys, xs = np.nonzero(full)
    if len(ys) == 0:
        return 0.0, None
    crop = full[ys.min():ys.max() + 1, xs.min():xs.max() + 1].astype(np.uint8)
    h, w = full.shape
    cy, cx = crop.shape[0] / 2, crop.shape[1] / 2
    best: tuple[float, np.ndarray | None] = (0.0, None)
    for s in SCALES:
        side = int(np.ceil(max(crop.shape) * s * 1.5)) + 4
        for deg in ROTATIONS:
            m = cv2.getRotationMatrix2D((cx, cy), float(deg), float(s))
            m[:, 2] += (side / 2 - cx, side / 2 - cy)
            t = cv2.warpAffine(crop, m, (side, side), flags=cv2.INTER_NEAREST) > 0
            if t.sum() < 8:
                continue
            ty, tx = np.nonzero(t)
            t = t[ty.min():ty.max() + 1, tx.min():tx.max() + 1]
            if t.shape[0] + 4 >= h or t.shape[1] + 4 >= w:
                continue
            score, neu = score_maps(ev, t)
            score = np.where(neu < 0.5, score, 0.0)
            k = np.unravel_index(int(np.argmax(score)), score.shape)
            if score[k] > best[0]:
                placed = np.zeros((h, w), bool)
                py, px = np.nonzero(np.pad(t, 2))
                py, px = py + k[0] - (t.shape[0] + 4), px + k[1] - (t.shape[1] + 4)
                ok = (py >= 0) & (py < h) & (px >= 0) & (px < w)
                placed[py[ok], px[ok]] = True
                best = (float(score[k]), placed)
    return best


def verdict(placed: np.ndarray | None, target_mask: np.ndarray | None) -> str:
    if target_mask is None:
        return "none"
    return "right" if placed is not None and mask_iou(placed, target_mask) >= 0.5 else "wrong"


def probe_pair(row: dict, data: FsPath, mp, gt: dict) -> list[dict]:  # noqa: ANN001 - a module
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exemplar, target, counterpart, _ = load_pair(row, data, mp, gt)
        img = degrade(render_target(data / row["target_file"]), 0)
        scene, rep = align(exemplar, img, features="weightfree", size=224, backend="auto")
    exemplar = exemplar.flatten_layers()
    w, h = rep.size
    opt = AlignOptions()
    frame = Frame.build(exemplar, opt, find_components(img, w, h, opt.components),
                        exemplar_segments(exemplar, w, h, "auto"))
    a_out, a_tg = pixel_affine(scene, w, h), pixel_affine(target, w, h)
    reused: dict[int, np.ndarray] = {}
    explained = np.zeros((h, w), bool)
    for q in scene.paths:
        src = q.attrs.get("data-source", "")
        if src.startswith("exemplar:"):
            m = next(m for m in rep.matches if m.path_id == src[len("exemplar:"):])
            reused[m.path_index] = frame.a @ np.array(m.transform) @ frame.a_inv
            explained |= path_mask(q, w, h, a_out)
    moves: list[np.ndarray] = []
    for m in reused.values():
        if not np.allclose(m, np.eye(3), atol=1e-3) and not any(np.allclose(m, x, atol=0.5) for x in moves):
            moves.append(m)
    out = []
    for p in range(len(exemplar.paths)):
        if p in reused or not frame.valid[p]:
            continue
        visible = frame.visible(p)
        colour = np.linalg.norm(frame.img_lab - frame.seg_lab[visible].mean(0), axis=-1) < 20.0
        ev = evidence(colour, explained)
        tm = path_mask(target.paths[counterpart[p]], w, h, a_tg) if p in counterpart else None
        s_b, placed = boundary_search(ev, frame.full(p))
        rec = dict(pair=f'{row["exemplar_file"]} -> {row["target_file"]}', path=p,
                   oracle=None if tm is None else score_at(ev, tm),
                   boundary=s_b, boundary_verdict=verdict(placed, tm))
        if moves:
            agree = [frame.agree_at(visible, m) for m in moves]
            k = int(np.argmax(agree))
            rec.update(shared=float(agree[k]), shared_verdict=verdict(
                path_mask(exemplar.paths[p], w, h, moves[k] @ frame.a), tm))
        out.append(rec)
    return out


def tally(records: list[dict], key: str) -> str:
    lines = [f"{key}: placements at score >= t (right / wrong / none)"]
    for t in THRESHOLDS:
        c = Counter(r[f"{key}_verdict"] for r in records if r.get(key) is not None and r[key] >= t)
        lines.append(f"  t={t:.2f}: {c['right']} / {c['wrong']} / {c['none']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--split", default="all", choices=("all", "built", "held"))
    ap.add_argument("--pairs", default="", help="regex on 'exemplar -> target'")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    data = FsPath(args.data)
    with open(data / "pairs.tsv", newline="") as f:
        rows = select(list(csv.DictReader(f, delimiter="\t")), args.split)
    mp, (gt, _) = load_match_paths(data), read_matches(data)
    records: list[dict] = []
    for row in rows:
        key = f'{row["exemplar_file"]} -> {row["target_file"]}'
        if args.pairs and not re.search(args.pairs, key):
            continue
        if not gt.get((row["exemplar_file"], row["target_file"])):
            continue  # no listed shared shape: nothing to be right about
        records += probe_pair(row, data, mp, gt)
    oracle = np.array([r["oracle"] for r in records if r["oracle"] is not None])
    print(f"{len(records)} paths left out by align() in {len({r['pair'] for r in records})} pairs; "
          f"{len(oracle)} have a listed counterpart")
    if len(oracle):
        print("oracle (the counterpart's own evidence): quartiles "
              + " / ".join(f"{q:.2f}" for q in np.quantile(oracle, [0.25, 0.5, 0.75])))
    print(tally(records, "boundary"))
    print(tally(records, "shared"))
    if args.json:
        FsPath(args.json).write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
