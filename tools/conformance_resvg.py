"""Forward conformance of svgshade's renderer against resvg on the shared data.

For every SVG under ``../shared/data/corpus/*/`` and ``../shared/data/openclipart/*/`` (or the
folders given), render at 128 px wide with svgshade (``--backend``) and with resvg (root
width/height set to the same size, so both apply xMidYMid meet), and print the mean absolute
difference of premultiplied RGBA in 1/255 units: per set (count, median, max, files > 1/255) and
every file over the threshold with the warnings load_svg gave for it.

    python tools/conformance_resvg.py [--backend reference|shader] [--size 128] [FOLDER ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from _resvg import premultiplied, resvg_at  # noqa: E402

import svgshade  # noqa: E402


def mad_vs_resvg(path: Path, size: int, backend: str) -> tuple[float, list[str]]:
    text = path.read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = svgshade.load_svg(text)
    h = max(1, round(size * scene.canvas.height / scene.canvas.width))
    ref = premultiplied(resvg_at(text, scene, size, h))
    ours = svgshade.render(scene, size, h, backend=backend).detach().cpu().numpy().astype(np.float64)
    return float(np.abs(premultiplied(ours) - ref).mean()) * 255, list(scene.warnings)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path)
    ap.add_argument("--backend", default="reference", choices=("reference", "shader"))
    ap.add_argument("--size", type=int, default=128)
    args = ap.parse_args(argv)
    data = (REPO / ".." / "shared" / "data").resolve()
    folders = args.folders or sorted((data / "corpus").glob("*")) + sorted((data / "openclipart").glob("*"))
    files = [f for d in folders for f in sorted(Path(d).glob("*.svg"))]
    if not files:
        print("no SVG files found", file=sys.stderr)
        return 2
    per_set: dict[str, list[float]] = defaultdict(list)
    over: list[tuple[float, Path, list[str]]] = []
    for f in tqdm(files, desc="conformance", unit="file"):
        try:
            m, warns = mad_vs_resvg(f, args.size, args.backend)
        except svgshade.SvgshadeError as exc:
            print(f"refused {f}: {exc}")
            continue
        per_set[f.parent.name].append(m)
        if m > 1.0:
            over.append((m, f, warns))
    print(f"{'set':<20} {'files':>5} {'median':>7} {'max':>7} {'>1/255':>7}   (mean |diff|, 1/255 units)")
    for name, v in per_set.items():
        print(f"{name:<20} {len(v):5d} {statistics.median(v):7.2f} {max(v):7.2f} {sum(x > 1 for x in v):7d}")
    for m, f, warns in sorted(over, key=lambda x: x[0], reverse=True):
        print(f"{m:6.2f}  {f.parent.name}/{f.name}  {'; '.join(sorted(set(warns))) or '(no warning)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
