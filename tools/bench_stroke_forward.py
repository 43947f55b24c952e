"""Benchmark of the forward-only render of stroked SVGs (``render_array``, ``svgshade render``).

Not a test: it prints a table. Why beside ``bench_strokes.py`` (which times ``svgshade.render``,
torch, with its backward): the forward path expands strokes without torch, in numpy (the twin)
or in the shader stage ``stroke_expand.comp``; this times both, in one process, interleaved per
repeat, and one ``svgshade render`` of a stroked file from a fresh interpreter (torch's import
is what a stroked file cost there). The code measured is the ``svgshade`` first on ``sys.path``:
run it with ``PYTHONPATH=<checkout>`` to time another checkout in the same window.

Usage: ``python tools/bench_stroke_forward.py [--n 2048] [--size 512] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def stroked_svg(n: int, size: int, seed: int = 0) -> str:
    """n strokes: open curves (round caps, some dashed) and closed miter polygons."""
    rng = np.random.default_rng(seed)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}">']
    for i in range(n):
        x, y = rng.uniform(0, size, 2)
        col = "#" + "".join(f"{int(v):02x}" for v in rng.integers(0, 255, 3))
        w = rng.uniform(1, 10)
        if i % 8 == 7:  # a closed polygon, miter joins
            m = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, m))
            r = rng.uniform(10, 60, m)
            pts = " ".join(f"{x + a * np.cos(t):.2f},{y + a * np.sin(t):.2f}"
                           for t, a in zip(ang, r, strict=True))
            out.append(f'<polygon points="{pts}" fill="none" stroke="{col}" stroke-width="{w:.2f}"/>')
            continue
        d = [f"M{x:.2f} {y:.2f}"]
        for _ in range(int(rng.integers(1, 4))):
            c = rng.uniform(-40, 40, 6)
            d.append("c" + " ".join(f"{v:.2f}" for v in c))
        dash = ' stroke-dasharray="6 3"' if i % 5 == 0 else ""
        out.append(f'<path d="{" ".join(d)}" fill="none" stroke="{col}" stroke-width="{w:.2f}" '
                   f'stroke-linecap="round" stroke-linejoin="round" stroke-opacity="0.8"{dash}/>')
    out.append("</svg>")
    return "\n".join(out)


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) * 1000


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2048)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    import svgshade
    from svgshade.raster.forward import render_array

    src = stroked_svg(args.n, args.size)
    sc = svgshade.load_svg(src, tensors=False)
    modes = {"shader (stage)": ("shader", "shader"), "shader (twin outline)": ("shader", "twin"),
             "reference": ("reference", "twin")}
    res: dict[str, list[float]] = {m: [] for m in modes}
    for r in range(args.repeats + 1):  # the first round warms up (shader compiles)
        for m, (backend, stage) in modes.items():
            os.environ["SVGSHADE_STROKE_STAGE"] = stage
            t = timed(lambda backend=backend: render_array(sc, args.size, args.size, backend=backend))
            if r:
                res[m].append(t)
    os.environ.pop("SVGSHADE_STROKE_STAGE", None)
    cli = []
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "small.svg"
        f.write_text(stroked_svg(8, 64, seed=1))
        code = ("import sys; from svgshade.cli import main; "
                f"sys.exit(main(['render', {str(f)!r}, '-o', {str(Path(tmp) / 'o.png')!r}, "
                "'--width', '64']))")
        for _ in range(args.repeats):
            t = time.perf_counter()
            run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            if run.returncode:
                raise SystemExit(run.stderr)
            cli.append((time.perf_counter() - t) * 1000)
    print(f"svgshade from {Path(svgshade.__file__).parent}, median of {args.repeats}, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"| render_array, {args.n} strokes @ {args.size}² | ms |")
    print("|---|---|")
    for m, v in res.items():
        print(f"| {m} | {statistics.median(v):.0f} |")
    print(f"| `svgshade render` of 8 strokes @ 64², fresh interpreter | {statistics.median(cli):.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
