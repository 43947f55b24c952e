"""Conformance numbers: svgshade.render (both backends) and the flattened save_svg vs resvg.

Usage: python tools/svg_conformance.py [--data ../shared/data] [--size 128] [--step 1]
       [--backends flattened,shader,reference] [--list]
Prints, per folder and backend, the file count, median / p95 / max mean-absolute difference
(premultiplied RGBA, in 1/255) and how many files exceed 1/255, with the resvg harness, folders
and refusals of ``svgshade.evaluation.resvg`` (the ones the conformance tests use; refused files
excluded and counted separately); ``--list`` then lists every file over 1/255 per backend with
the warnings load_svg gave for it (what explains most of them).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

import svgshade
from svgshade.evaluation.resvg import FOLDERS, REFUSED, pixel_size, premultiplied, resvg_at
from svgshade.raster.render import render
from svgshade.svg import SvgUnsupportedWarning, scene_to_svg_string


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--step", type=int, default=1, help="every n-th file of each folder")
    ap.add_argument("--backends", default="flattened,shader,reference")
    ap.add_argument("--list", action="store_true", help="list each file over 1/255 with its warnings")
    args = ap.parse_args()

    backends = args.backends.split(",")
    print("| folder | backend | files | refused | median | p95 | max | > 1/255 |")
    print("|---|---|---|---|---|---|---|---|")
    over: list[tuple[float, str, str, list[str]]] = []
    for folder in FOLDERS:
        files = sorted((args.data / folder).rglob("*.svg"))[:: args.step]
        diffs: dict[str, list[float]] = {b: [] for b in backends}
        refused = 0
        for f in tqdm(files, desc=folder, leave=False):
            rel = f.relative_to(args.data).as_posix()
            if rel in REFUSED:
                refused += 1
                continue
            text = f.read_text(encoding="utf-8")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SvgUnsupportedWarning)
                scene = svgshade.load_svg(text)
            w, h = pixel_size(scene, args.size)
            ref = premultiplied(resvg_at(text, scene, w, h))
            for b in backends:
                if b == "flattened":
                    img = resvg_at(scene_to_svg_string(scene), scene, w, h)
                else:
                    img = render(scene, w, h, backend=b).detach().double().cpu().numpy()
                diffs[b].append(float(np.abs(premultiplied(img) - ref).mean() * 255.0))
                if diffs[b][-1] > 1.0:
                    over.append((diffs[b][-1], rel, b, list(scene.warnings)))
        for b in backends:
            d = np.array(diffs[b])
            stats = f"{np.median(d):.3f} | {np.percentile(d, 95):.3f} | {d.max():.3f}"
            print(f"| {folder} | {b} | {len(d)} | {refused} | {stats} | {(d > 1.0).sum()} |")
    if args.list:
        print(f"\nfiles over 1/255: {len(over)}")
        for d, rel, b, warns in sorted(over, reverse=True):
            print(f"{d:7.2f}  {b:9s}  {rel}" + (f"  [{'; '.join(warns)}]" if warns else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
