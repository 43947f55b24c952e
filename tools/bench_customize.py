"""Speed benchmark of ``svgshade customize --target`` (issue 4's target: ≤ 20 s, < 1.5 GB).

Runs the real command in a child process on a ~20-path Twemoji pair at 224², 200 iterations,
pyramid loss, and prints its wall time, its peak resident memory (the child's ru_maxrss) and where
the time went (from the run's report.json). Uses ../shared/data when present, else the shipped pair.

    python tools/bench_customize.py [--backend shader|reference] [--iterations 200] [--size 224]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from svgshade.backends import DEFAULT, RENDER_BACKENDS  # noqa: E402

DATA = REPO.parent / "shared" / "data"
# woman -> woman scientist: the customized result has 20 paths.
PAIR = ("twemoji/1f469.svg", "twemoji/1f469-200d-1f52c.svg")
SHIPPED = (REPO / "svgshade" / "data" / "exemplar.svg", REPO / "svgshade" / "data" / "target.svg")


def render_target(svg: Path, png: Path, size: int) -> None:
    import numpy as np
    import torch
    from PIL import Image

    import svgshade

    scene = svgshade.load_svg(svg)
    with torch.no_grad():
        rgba = svgshade.render(scene, size, size, backend="reference").numpy()
    Image.fromarray((np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8), "RGBA").save(png)


def run_child(cmd: list[str]) -> tuple[int, float, float, float, str]:
    """(exit code, wall seconds, CPU seconds, peak RSS in MB, stderr) of one child process."""
    import resource

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    # communicate() reaped the child; RUSAGE_CHILDREN covers every child so far: run one at a time.
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    return proc.returncode, wall, cpu, r1.ru_maxrss / 1024.0, err + out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default=DEFAULT, choices=RENDER_BACKENDS)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--exemplar", type=Path)
    ap.add_argument("--target-svg", type=Path, help="SVG rendered to the target PNG (not timed)")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    ap.add_argument("--option", "-O", action="append", default=[], metavar="NAME=VALUE",
                    help="passed on to customize (e.g. repair.enabled=false), repeatable")
    args = ap.parse_args(argv)
    if args.exemplar and args.target_svg:
        ex, tg = args.exemplar, args.target_svg
    elif (DATA / PAIR[0]).is_file():
        ex, tg = DATA / PAIR[0], DATA / PAIR[1]
    else:
        ex, tg = SHIPPED
    with tempfile.TemporaryDirectory(prefix="svgshade-bench-") as tmp:
        tmpd = Path(tmp)
        png = tmpd / "target.png"
        render_target(tg, png, args.size)
        cmd = [sys.executable, "-m", "svgshade", "customize", str(ex), "--target", str(png),
               "-o", str(tmpd / "out.svg"), "--work", str(tmpd / "work"),
               "--iterations", str(args.iterations),
               "--size", str(args.size), "--backend", args.backend, "--loss", "pyramid", "--quiet"]
        for opt in args.option:
            cmd += ["--option", opt]
        rc, wall, cpu, peak, log = run_child(cmd)
        if rc != 0:
            print(log, file=sys.stderr)
            print(f"customize failed with exit code {rc}", file=sys.stderr)
            return 1
        report = json.loads((tmpd / "work" / "report.json").read_text())
    t = report["timings"]
    o = t["optimize"]
    # the loop's per-step timings cover the iterations after the repair probe (when it resumed)
    n_it = max(o.get("iterations_timed", o.get("iterations_run", args.iterations)), 1)
    print(f"pair: {ex.name} -> {tg.name}; result {report['paths']['result']} paths "
          f"({report['paths']['initial']} after alignment); {args.size}², {args.iterations} iterations, "
          f"backend {args.backend}, {os.cpu_count()} CPUs, options {args.option or 'defaults'}, "
          f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"wall {wall:.1f} s (target <= 20 s), CPU {cpu:.1f} s, "
          f"peak RSS {peak:.0f} MB (target < 1536 MB)")
    print(f"  align {t['align']:.2f} s, optimize {o['total']:.2f} s "
          f"(per iteration {1000 * o['total'] / n_it:.1f} ms: render {1000 * o['render'] / n_it:.1f}, "
          f"loss {1000 * o['loss'] / n_it:.1f}, backward {1000 * o['backward'] / n_it:.1f}, "
          f"step {1000 * o['step'] / n_it:.1f}, checkpoints {o['checkpoint']:.2f} s total), "
          f"repair {t.get('repair', 0):.2f} s, metrics {t['metrics']:.2f} s, "
          f"write {t.get('write', 0):.2f} s, "
          f"in-process total {t['total']:.2f} s (the rest of the wall time is start-up and imports)")
    ok = wall <= 20.0 and peak < 1536
    print("PASS" if ok else "MISS")
    if args.json:
        args.json.write_text(json.dumps({"wall_s": wall, "cpu_s": cpu, "peak_rss_mb": peak, "timings": t,
                                         "paths": report["paths"], "backend": args.backend}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
