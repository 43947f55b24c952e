"""Benchmark of the shader backward stage (``GLRasterizer.backward_frame``) on the bench_render random scenes.

Random scenes as in issue 2: N closed paths of 4-8 cubic segments with random control points over
the canvas, random fills with alpha 0.5-1. Prints, per (N, size), the median of 5 runs after a
warm-up of: the fused GL forward (``GLRasterizer.forward``), the backward on its frame
(``GLRasterizer.backward_frame``) for the fast (float atomics) and the fallback reduction, and one
forward + backward step (loss = MSE to a random target, fast path).

    python tools/bench_backward.py [--sizes 256 512] [--paths 16 64 256] [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from svgshade.raster.contract import PAINT_STRIDE
from svgshade.raster.gl import GLRasterizer


def random_scene(rng: np.random.Generator, n: int, size: int) -> tuple[np.ndarray, ...]:
    """(cubics, seg_flags, seg_item, items, item_color, item_width, paints) of n random fills."""
    cubics, seg_item = [], []
    for p in range(n):
        k = int(rng.integers(4, 9))
        pts = rng.uniform(0, size, (3 * k, 2))
        for j in range(k):
            q = np.concatenate([pts[3 * j:3 * j + 3], pts[(3 * j + 3) % (3 * k)][None]])
            cubics.append(q.ravel())
            seg_item.append(p)
    items = np.zeros((n, 4), np.int32)
    items[:, 1] = -1
    items[:, 3] = np.arange(n)
    color = np.concatenate([rng.uniform(0, 1, (n, 3)), rng.uniform(0.5, 1, (n, 1))], 1)
    return (np.array(cubics, np.float32), np.zeros(len(cubics), np.int32), np.array(seg_item, np.int32),
            items, color.astype(np.float32), np.zeros(n, np.float32), np.zeros((0, PAINT_STRIDE), np.float32))


CPU_MS: dict[int, float] = {}  # id(fn) -> median CPU ms of the last median_ms call


def median_ms(fn, runs: int) -> float:
    """Median wall ms of ``runs`` calls after a warm-up; the median CPU ms (all threads of this
    process, llvmpipe's included) goes to CPU_MS, a load-independent measure on a shared machine."""
    fn()
    ts, cs = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        ts.append((time.perf_counter() - t0) * 1000)
        cs.append((time.process_time() - c0) * 1000)
    CPU_MS[0] = statistics.median(cs)
    return statistics.median(ts)


def bench_case(ras: GLRasterizer, scene: tuple[np.ndarray, ...], size: int, runs: int,
               rng: np.random.Generator) -> dict[str, float]:
    """Median ms of forward, backward (fast and fallback) and forward+backward for one scene."""
    target = rng.uniform(0, 1, (size, size, 4)).astype(np.float32)
    state: dict[str, object] = {}

    def fwd() -> None:
        state["img"], state["fr"] = ras.forward(*scene, size, size)

    def step() -> None:
        img, fr = ras.forward(*scene, size, size)
        ras.backward_frame(fr, (2.0 / target.size) * (img - target))

    out = {"fwd": median_ms(fwd, runs)}
    out["fwd_cpu"] = CPU_MS[0]
    grad = (2.0 / target.size) * (state["img"] - target)  # type: ignore[operator]
    for mode, key in (("1", "fast"), ("0", "fallback")):
        os.environ["SVGSHADE_FLOAT_ATOMICS"] = mode
        out[key] = median_ms(lambda: ras.backward_frame(state["fr"], grad), runs)
        out[key + "_cpu"] = CPU_MS[0]
    os.environ.pop("SVGSHADE_FLOAT_ATOMICS")
    out["step"] = median_ms(step, runs)
    out["step_cpu"] = CPU_MS[0]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--paths", type=int, nargs="+", default=[16, 64, 256])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    ras = GLRasterizer()
    rng = np.random.default_rng(0)
    print("wall ms (CPU ms of all threads in brackets), median of", args.runs, "after a warm-up;",
          "load average", " ".join(f"{x:.1f}" for x in os.getloadavg()))
    print(f"{'paths':>5} {'size':>5} {'forward':>14} {'bwd fast':>14} {'bwd fallback':>14} {'fwd+bwd':>14}")
    for size in args.sizes:
        for n in args.paths:
            r = bench_case(ras, random_scene(rng, n, size), size, args.runs, rng)
            keys = ("fwd", "fast", "fallback", "step")
            cols = " ".join(f"{r[k]:7.1f} ({r[k + '_cpu']:5.1f})" for k in keys)
            print(f"{n:5d} {size:5d} {cols}")


if __name__ == "__main__":
    main()
