"""Benchmark of differentiable gradient paints: forward + backward of one scene three ways.

Not a test: prints process CPU ms and wall ms per ``render`` + ``backward`` (median of
``--repeats`` blocks of ``--iters`` steps after a warm-up), for the same random scene (N filled
paths, every third painted with one of two gradients, one linear and one radial, at 128²) with

  * ``flat``    no gradient paints at all (the path a fills-only scene takes);
  * ``floats``  the gradients as floats (forward-only paints: the shader without PAINT_GRAD);
  * ``tensors`` the gradients' coords, transform, offsets and stop colours requiring grad
                (the backward's PAINT_GRAD variant and the torch-built records).

CPU time counts llvmpipe's threads too and is what the load of other processes inflates least;
compare rows of one run only (the machine's speed drifts).

Usage: ``python tools/bench_gradient_params.py [--paths 48] [--iters 20] [--repeats 3] [--backend shader]
[--modes flat,floats,tensors]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path as _P

sys.path.insert(0, str(_P(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from svgshade import render  # noqa: E402
from svgshade.scene import Canvas, Gradient, GradientStop, Path, Scene  # noqa: E402

SIZE = 128


def scene(n: int, paints: str) -> Scene:
    rng = np.random.default_rng(0)
    grads = [
        Gradient("linear", (10.0, 20.0, 110.0, 90.0),
                 [GradientStop(0.1, (0.9, 0.2, 0.1, 1.0)), GradientStop(0.9, (0.1, 0.3, 0.9, 0.8))]),
        Gradient("radial", (64.0, 60.0, 40.0, 55.0, 52.0),
                 [GradientStop(0.0, (1.0, 1.0, 0.2, 1.0)), GradientStop(0.5, (0.2, 0.8, 0.3, 0.9)),
                  GradientStop(1.0, (0.1, 0.1, 0.4, 1.0))], spread="reflect"),
    ]
    if paints == "tensors":
        for g in grads:
            g.requires_grad_(transform=True)
    paths = []
    for i in range(n):
        c, r = rng.uniform(10, SIZE - 10, 2), rng.uniform(5, 30)
        corners = [c + r * np.array([np.cos(a), np.sin(a)]) for a in np.sort(rng.uniform(0, 2 * np.pi, 5))]
        pts = []
        for k in range(5):
            a, b = corners[k], corners[(k + 1) % 5]
            pts += [a, a + (b - a) / 3 + rng.normal(0, 2, 2), a + 2 * (b - a) / 3 + rng.normal(0, 2, 2)]
        fill = torch.tensor([*rng.uniform(0, 1, 3), rng.uniform(0.5, 1)], dtype=torch.float32)
        g = grads[(i // 3) % 2] if paints != "flat" and i % 3 == 0 else None
        paths.append(Path(torch.tensor(np.array(pts), dtype=torch.float32).requires_grad_(), [5], [True],
                          fill=fill.requires_grad_(), fill_paint=g))
    return Scene(Canvas(SIZE, SIZE, (0, 0, SIZE, SIZE)), paths)


def run(sc: Scene, iters: int, repeats: int, backend: str) -> tuple[float, float]:
    target = torch.rand(SIZE, SIZE, 4, generator=torch.Generator().manual_seed(1))

    def step() -> None:
        ((render(sc, SIZE, SIZE, backend=backend) - target) ** 2).mean().backward()

    for _ in range(3):
        step()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(iters):
            step()
        cpu.append((time.process_time() - c0) * 1000 / iters)
        wall.append((time.perf_counter() - w0) * 1000 / iters)
    return statistics.median(cpu), statistics.median(wall)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", type=int, default=48)
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backend", default="shader")
    ap.add_argument("--modes", default="flat,floats,tensors", help="comma-separated subset (flat and floats "
                    "run on a commit without differentiable paints too)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    print(f"# {a.paths} paths at {SIZE}², backend {a.backend}, load average "
          + " ".join(f"{v:.1f}" for v in os.getloadavg()))
    print("| paints | CPU ms / step | wall ms / step |\n|---|---|---|")
    for mode in a.modes.split(","):
        cpu, wall = run(scene(a.paths, mode), a.iters, a.repeats, a.backend)
        print(f"| {mode} | {cpu:.1f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
