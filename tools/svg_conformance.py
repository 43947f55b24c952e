"""Conformance numbers: svgshade.render (both backends) and the flattened save_svg vs resvg.

Usage: python tools/svg_conformance.py [--data ../shared/data] [--size 128] [--step 1]
       [--backends flattened,shader,reference] [--list]
       python tools/svg_conformance.py --peer librsvg [--files DIR ...] [--exclude DIR] [--size 256]
Prints, per folder and backend, the file count, median / p95 / max mean-absolute difference
(premultiplied RGBA, in 1/255) and how many files exceed 1/255, with the resvg harness, folders
and refusals of ``svgshade.evaluation.resvg`` (the ones the conformance tests use; refused files
excluded and counted separately); ``--list`` then lists every file over 1/255 per backend with
the warnings load_svg gave for it (what explains most of them).

``--peer librsvg`` is issue 15's comparison instead: per file, the mean difference to resvg (RGB
over white, in 1/255, 256 px wide) of svgshade's render and of librsvg's (``rsvg-convert``); a
file is "as close as librsvg" when svgshade's difference is at most librsvg's or at most 1/255.
``--files`` takes any folders (e.g. Debian's /usr/share/openclipart/svg/people, the files *not*
in shared/), and ``--exclude DIR`` drops every file whose bytes also lie under DIR.
"""

from __future__ import annotations

import argparse
import hashlib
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
    ap.add_argument("--size", type=int, default=None,
                    help="px on the long side (default 128; --peer: 256 wide)")
    ap.add_argument("--step", type=int, default=1, help="every n-th file of each folder")
    ap.add_argument("--backends", default="flattened,shader,reference")
    ap.add_argument("--list", action="store_true", help="list each file over 1/255 with its warnings")
    ap.add_argument("--peer", choices=("librsvg",), help="compare with librsvg instead (issue 15)")
    ap.add_argument("--files", type=Path, nargs="+",
                    help="--peer: folders to read (default: DATA/openclipart)")
    ap.add_argument("--exclude", type=Path, help="--peer: skip files whose bytes also lie under this folder")
    args = ap.parse_args()
    if args.peer:
        return peer_main(args)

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
            w, h = pixel_size(scene, args.size or 128)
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


def _over_white(img: np.ndarray) -> np.ndarray:
    return img[..., :3] * img[..., 3:4] + (1.0 - img[..., 3:4])


def _digests(folder: Path | None) -> set[str]:
    if folder is None:
        return set()
    return {hashlib.sha256(f.read_bytes()).hexdigest() for f in folder.rglob("*.svg")}


def peer_main(args: argparse.Namespace) -> int:
    """svgshade and librsvg, each against resvg, file by file."""
    from svgshade.evaluation.librsvg import librsvg_at
    from svgshade.raster.forward import render_array

    size = args.size or 256  # the comparison is 256 px wide
    skip = _digests(args.exclude)
    folders = args.files or [args.data / "openclipart"]
    files = [f for d in folders for f in sorted(d.rglob("*.svg"))][:: args.step]
    rows: list[tuple[str, float, float, list[str]]] = []
    failed: list[str] = []
    crashed: list[str] = []
    for f in tqdm(files, desc="files"):
        data = f.read_bytes()
        if hashlib.sha256(data).hexdigest() in skip:
            continue
        text = data.decode("utf-8", errors="replace")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SvgUnsupportedWarning)
                scene = svgshade.load_svg(text)
            w = size
            h = max(1, round(size * scene.canvas.height / scene.canvas.width))
            ref = _over_white(resvg_at(text, scene, w, h))
            rsvg = _over_white(librsvg_at(text, scene, w, h))
        except (svgshade.SvgshadeError, ValueError, OSError) as exc:
            failed.append(f"{f}: {exc}")
            continue
        except Exception as exc:  # a crash is reported loudly, and the other files still run
            crashed.append(f"{f}: {type(exc).__name__}: {exc}")
            continue
        ours = _over_white(render_array(scene, w, h).astype(np.float64))
        rows.append((str(f), float(np.abs(ours - ref).mean() * 255), float(np.abs(rsvg - ref).mean() * 255),
                     list(scene.warnings)))
    ok = [r for r in rows if r[1] <= r[2] or r[1] <= 1.0]
    print(f"{len(ok)} of {len(rows)} files ({100 * len(ok) / max(1, len(rows)):.1f} %) as close to resvg as "
          f"librsvg or within 1/255; median svgshade {np.median([r[1] for r in rows]):.3f}, "
          f"librsvg {np.median([r[2] for r in rows]):.3f} (1/255); "
          f"{len(failed)} not compared, {len(crashed)} crashed")
    if args.list:
        for path, ours_d, peer_d, warns in sorted(rows, key=lambda r: r[2] - r[1]):
            if not (ours_d <= peer_d or ours_d <= 1.0):
                note = f"  [{'; '.join(warns)}]" if warns else ""
                print(f"{ours_d:7.2f} vs librsvg {peer_d:7.2f}  {path}{note}")
        for line in failed:
            print("not compared: " + line)
    for line in crashed:
        print("CRASH: " + line)
    return 1 if crashed else 0


if __name__ == "__main__":
    sys.exit(main())
