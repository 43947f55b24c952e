"""Benchmark ``svgshade render`` from the shell, beside resvg, in one window.

    python tools/bench_render_cli.py [--corpus ../shared/data/corpus/twemoji] [--width 256]

Times (wall and CPU of the child processes, median of ``--repeats``):
1. one small file, ``python -m svgshade render F -o F.png`` (target: under 0.5 s wall);
2. the same file through the torch path (``svgshade.render``), what the command ran before;
3. every file of the corpus folder in ONE invocation (target: 400 Twemoji at 256 px under 20 s);
4. resvg on the same files in the same window: the ``resvg`` binary, one process per file, when
   it is on PATH; otherwise resvg-py in one Python process (``svg_to_bytes`` + writing the PNG,
   system fonts skipped: the files have no text), which is what this prints as ``resvg-py``.

The machine's speed drifts and other jobs share it: the load average is printed with the timings,
and the claim to quote is the ratio to resvg measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CORPUS = REPO.parent / "shared" / "data" / "corpus" / "twemoji"

TORCH_PATH = """
import sys
import numpy as np
import svgshade
from svgshade.fileio import atomic_write_png
scene = svgshade.load_svg(sys.argv[1])
img = svgshade.render(scene, int(sys.argv[3]), int(sys.argv[3]), backend=sys.argv[4]).numpy()
atomic_write_png(sys.argv[2], np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8))
"""

RESVG_PY = """
import sys
from pathlib import Path
import resvg_py
out, width = Path(sys.argv[1]), int(sys.argv[2])
for f in sys.argv[3:]:
    png = resvg_py.svg_to_bytes(svg_path=f, width=width, skip_system_fonts=True)
    (out / (Path(f).stem + ".png")).write_bytes(bytes(png))
"""


def timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s of the child and its threads) of one command; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise SystemExit(f"failed ({run.returncode}): {' '.join(cmd[:6])} ...\n{run.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def median_of(n: int, cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    runs = [timed(cmd, env) for _ in range(n)]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", type=Path, default=DEFAULT_CORPUS)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=5, help="runs of the one-file timings (median)")
    ap.add_argument("--folder-repeats", type=int, default=1, help="runs of the whole-folder timings")
    ap.add_argument("--backend", default="shader", choices=("shader", "reference"))
    ap.add_argument("--limit", type=int, default=None, help="only the first N files of the corpus")
    args = ap.parse_args(argv)
    files = sorted(args.corpus.glob("*.svg"))[: args.limit]
    if not files:
        raise SystemExit(f"no SVG files in {args.corpus}")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    py = sys.executable
    one = files[0]
    w = str(args.width)
    print(f"{len(files)} files from {args.corpus}, {args.width} px, backend {args.backend}; "
          f"{os.cpu_count()} cores")
    print(f"start: {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        wall, cpu = median_of(args.repeats, [py, "-m", "svgshade", "render", str(one), "-o",
                                             str(t / "one.png"), "--width", w, "--backend", args.backend],
                              env)
        print(f"one file, svgshade render:        {wall:6.2f} s wall  {cpu:6.2f} s CPU  "
              f"({one.name}; {load()})")
        wall_t, cpu_t = median_of(args.repeats, [py, "-c", TORCH_PATH, str(one), str(t / "torch.png"), w,
                                                 args.backend], env)
        print(f"one file, torch path (before):    {wall_t:6.2f} s wall  {cpu_t:6.2f} s CPU  ({load()})")
        py_wall, py_cpu = median_of(args.repeats, [py, "-c", "pass"], env)
        print(f"python -c pass (startup floor):   {py_wall:6.2f} s wall  {py_cpu:6.2f} s CPU")

        ours, theirs = [], []
        binary = shutil.which("resvg")
        for _ in range(args.folder_repeats):
            out = t / "svgshade"
            shutil.rmtree(out, ignore_errors=True)
            inputs = [str(args.corpus)] if args.limit is None else [str(f) for f in files]
            ours.append(timed([py, "-m", "svgshade", "render", *inputs, "-o", str(out), "--width", w,
                               "--backend", args.backend], env))
            rout = t / "resvg"
            shutil.rmtree(rout, ignore_errors=True)
            rout.mkdir()
            if binary:
                t0 = time.perf_counter()
                c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                for f in files:
                    subprocess.run([binary, "-w", w, str(f), str(rout / (f.stem + ".png"))], check=True,
                                   capture_output=True)
                c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                theirs.append((time.perf_counter() - t0,
                               c1.ru_utime - c0.ru_utime + c1.ru_stime - c0.ru_stime))
            else:
                theirs.append(timed([py, "-c", RESVG_PY, str(rout), w, *map(str, files)], env))
            n_ours = len(list(out.glob("*.png")))
            if n_ours != len(files):
                print(f"  note: svgshade wrote {n_ours} of {len(files)} PNGs")
        o_wall, o_cpu = min(ours)
        r_wall, r_cpu = min(theirs)
        name = "resvg (CLI, a process per file)" if binary else "resvg-py (in one process)"
        print(f"{len(files)} files, svgshade render:    {o_wall:6.2f} s wall  {o_cpu:6.2f} s CPU  "
              f"({1000 * o_wall / len(files):.0f} ms/file)")
        print(f"{len(files)} files, {name}: {r_wall:6.2f} s wall  {r_cpu:6.2f} s CPU  "
              f"({1000 * r_wall / len(files):.0f} ms/file)")
        print(f"ratio svgshade / resvg: {o_wall / r_wall:.2f} wall, {o_cpu / max(r_cpu, 1e-9):.2f} CPU")
    print(f"end: {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
