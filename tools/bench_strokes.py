"""Benchmark of stroke rendering: exact strokes (outline expansion) against the old distance ramp.

Not a test: it prints a table. Both modes run in the same process, interleaved per repeat, so the
ratio is measured in one window (the machine's speed drifts). Scenes:
  * ``painterly``: N open brush strokes (1-3 cubics, 20-90 px long, width 2-10 px, round caps and
    joins, alpha 0.8) at SIZE² (default 2,048 strokes at 512², as painterly optimizations use);
  * ``polylines``: N/8 closed stroked polygons with miter joins (the designers' case);
  * any SVG files given with ``--svg``.
Per scene and mode: forward ms (``svgshade.render``), forward + backward ms (MSE loss), and for
exact strokes the expansion alone (pack with and without it), medians of ``--repeats``.

Usage: ``python tools/bench_strokes.py [--n 2048] [--size 512] [--repeats 3] [--backend shader]
[--svg FILE ...]``
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import svgshade  # noqa: E402
from svgshade.raster import pack, stroke_expand  # noqa: E402
from svgshade.scene import Canvas, Scene, Stroke  # noqa: E402
from svgshade.scene import Path as SPath  # noqa: E402


def painterly(n: int, size: int, seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(n):
        k = int(rng.integers(1, 4))
        start = rng.uniform(0, size, 2)
        step = rng.uniform(20, 90) / k
        ang = rng.uniform(0, 2 * np.pi)
        pts = [start]
        for _ in range(3 * k):
            ang += rng.normal(0, 0.5)
            pts.append(pts[-1] + step / 3 * np.array([np.cos(ang), np.sin(ang)]))
        st = Stroke(color=torch.tensor([*rng.uniform(0, 1, 3), 0.8], dtype=torch.float32),
                    width=torch.tensor(float(rng.uniform(2, 10))), linecap="round", linejoin="round")
        paths.append(SPath(points=torch.tensor(np.array(pts), dtype=torch.float32), segments=[k],
                           closed=[False], stroke=st))
    return Scene(Canvas(size, size, (0, 0, size, size)), paths)


def polylines(n: int, size: int, seed: int = 1) -> Scene:
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(n):
        m = int(rng.integers(3, 7))
        c = rng.uniform(0, size, 2)
        ang = np.sort(rng.uniform(0, 2 * np.pi, m))
        r = rng.uniform(10, 60, m)
        xy = c + np.stack([r * np.cos(ang), r * np.sin(ang)], 1)
        pts = []
        for i in range(m):
            a, b = xy[i], xy[(i + 1) % m]
            pts += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
        st = Stroke(color=torch.tensor([*rng.uniform(0, 1, 3), 1.0], dtype=torch.float32),
                    width=torch.tensor(float(rng.uniform(2, 12))), linejoin="miter")
        paths.append(SPath(points=torch.tensor(np.array(pts), dtype=torch.float32), segments=[m],
                           closed=[True], fill=torch.tensor([*rng.uniform(0, 1, 3), 0.7]), stroke=st))
    return Scene(Canvas(size, size, (0, 0, size, size)), paths)


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) * 1000


def bench(sc: Scene, w: int, h: int, backend: str, repeats: int) -> dict[str, dict[str, float]]:
    for p in sc.paths:
        p.points.requires_grad_(True)
    target = torch.rand(h, w, 4)
    res: dict[str, dict[str, list[float]]] = {
        m: {"fwd": [], "fwd+bwd": [], "pack": []} for m in ("ramp", "exact")}

    def fwd() -> torch.Tensor:
        return svgshade.render(sc, w, h, backend=backend)

    def step() -> None:
        loss = ((fwd() - target) ** 2).mean()
        loss.backward()

    for r in range(repeats + 1):  # the first round warms up (shader compiles, pools)
        for mode in ("ramp", "exact"):
            def ctx(mode: str = mode) -> contextlib.AbstractContextManager:
                return stroke_expand.ramp_strokes() if mode == "ramp" else contextlib.nullcontext()

            with ctx(), torch.no_grad():
                t_f = timed(fwd)
                t_p = timed(lambda: pack(sc, w, h))
            with ctx():
                t_b = timed(step)
            if r:
                res[mode]["fwd"].append(t_f)
                res[mode]["fwd+bwd"].append(t_b)
                res[mode]["pack"].append(t_p)
    return {m: {k: statistics.median(v) for k, v in d.items()} for m, d in res.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2048)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backend", default="shader", choices=("shader", "reference"))
    ap.add_argument("--svg", nargs="*", default=[])
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    n, size = args.n, args.size
    cases = [(f"painterly {n} @ {size}²", painterly(n, size), size, size),
             (f"polylines {n // 8} @ {size}²", polylines(n // 8, size), size, size)]
    for f in args.svg:
        sc = svgshade.load_svg(f)
        s = args.size / max(sc.canvas.width, sc.canvas.height)
        w, h = max(1, round(sc.canvas.width * s)), max(1, round(sc.canvas.height * s))
        cases.append((Path(f).name, sc, w, h))
    print(f"backend {args.backend}, median of {args.repeats}, load average {os.getloadavg()[0]:.1f}")
    print("| scene | cubics ramp / exact | fwd ms ramp | fwd ms exact | fwd+bwd ms ramp | fwd+bwd ms exact | "
          "pack ms ramp | pack ms exact |")
    print("|---|---|---|---|---|---|---|---|")
    for name, sc, w, h in cases:
        with stroke_expand.ramp_strokes():
            n_ramp = pack(sc, w, h)["cubics"].shape[0]
        n_exact = pack(sc, w, h)["cubics"].shape[0]
        r = bench(sc, w, h, args.backend, args.repeats)
        print(f"| {name} | {n_ramp} / {n_exact} | {r['ramp']['fwd']:.0f} | {r['exact']['fwd']:.0f} | "
              f"{r['ramp']['fwd+bwd']:.0f} | {r['exact']['fwd+bwd']:.0f} | {r['ramp']['pack']:.0f} | "
              f"{r['exact']['pack']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
