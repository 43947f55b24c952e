"""Benchmark of ``svgshade.render``: forward / backward time and memory, both backends, plus resvg.

Not a test: it prints a table (and writes JSON with ``--json``). Scenes: N closed paths of 4-8
cubic segments with control points uniformly over the canvas and random fills (alpha 0.5-1),
N in {16, 64, 256}, canvases 256² and 512², plus a few real emoji from ../shared/data/twemoji.

Per scene and backend:
  * ``fwd ms``   ``svgshade.render(scene, W, H, backend=...)`` (the public path: pack, stages,
                 un-premultiply), median of ``--repeats`` after one warm-up run;
  * ``bwd ms``   ``loss.backward()`` for loss = MSE to a fixed random target, same statistics;
  * ``fused``    (shader only) the kernel-level path without torch: ``GLRasterizer.forward`` and
                 ``GLRasterizer.backward_frame`` on numpy buffers packed once;
  * ``MB``       peak resident memory (RSS, sampled every 1 ms by a thread) during one forward +
                 backward after the warm-up, minus the RSS just before it (what a warm
                 optimization loop adds per step; buffers are pooled). ``--mem-only`` measures
                 instead, each case in a fresh process, the peak beyond a baseline taken after
                 torch, the GL context and the shaders are loaded (a tiny warm-up render): the
                 memory the scene needs beyond torch's own. tracemalloc cannot see the GL buffers
                 (llvmpipe allocates them with malloc inside Mesa), so RSS is the measure;
  * ``resvg ms`` ``resvg_py.svg_to_bytes`` on the same scene written as SVG (includes its PNG
                 encoding, which svgshade does not do).
The reference (numpy) backend runs fewer repeats on the big cases (``--ref-repeats``, default 2
for N >= 256 or 512²); the table says how many. Timings on a shared machine are noisy: the load
average is printed with the table.

torch runs with one intra-op thread unless ``--torch-threads`` says otherwise: on 2 cores its
OpenMP workers spin while llvmpipe's threads work (measured: un-premultiplying a 256² image took
20 ms with 1 thread and 378 ms with 2 under load).

Usage: ``python tools/bench_render.py [--quick] [--repeats 5] [--json out.json] [--no-reference]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import svgshade  # noqa: E402
from svgshade.raster import gl, pack  # noqa: E402
from svgshade.scene import Canvas, Scene  # noqa: E402
from svgshade.scene import Path as SPath  # noqa: E402

EMOJI = ["1f408.svg", "1f3c3.svg", "1f401.svg", "1f600.svg", "1f9d1.svg"]


def random_scene(n: int, size: int, seed: int) -> Scene:
    """N closed paths of 4-8 cubics, control points over the canvas, fills with alpha 0.5-1."""
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(n):
        k = int(rng.integers(4, 9))
        pts = torch.tensor(rng.uniform(0, size, (3 * k, 2)), dtype=torch.float32, requires_grad=True)
        fill = torch.tensor([*rng.uniform(0, 1, 3), rng.uniform(0.5, 1.0)], dtype=torch.float32,
                            requires_grad=True)
        paths.append(SPath(points=pts, segments=[k], closed=[True], fill=fill))
    return Scene(Canvas(size, size, (0, 0, size, size)), paths)


def emoji_scenes(size: int) -> list[tuple[str, Scene]]:
    folder = REPO / ".." / "shared" / "data" / "twemoji"
    out = []
    for name in EMOJI:
        f = folder / name
        if f.is_file():
            sc = svgshade.load_svg(f)
            for p in sc.paths:
                p.points.requires_grad_(True)
                if p.fill is not None:
                    p.fill.requires_grad_(True)
            out.append((f"emoji {name[:-4]}", sc))
    return out


class RssSampler:
    """Peak RSS (bytes) of this process while active, sampled from /proc/self/statm."""

    def __init__(self, period: float = 0.001) -> None:
        self.period = period
        self.page = os.sysconf("SC_PAGE_SIZE")
        self.peak = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def rss(self) -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self.page

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.rss())
            time.sleep(self.period)

    def __enter__(self) -> RssSampler:
        self.base = self.rss()
        self.peak = self.base
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.peak = max(self.peak, self.rss())


class Timer:
    """Wall and process CPU time (all threads: llvmpipe's workers run inside this process)."""

    def __enter__(self) -> Timer:
        self.w, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.wall = (time.perf_counter() - self.w) * 1e3
        self.cpu = (time.process_time() - self.c) * 1e3


def median_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall ms and median CPU ms of ``repeats`` calls."""
    walls, cpus = [], []
    for _ in range(repeats):
        with Timer() as t:
            fn()
        walls.append(t.wall)
        cpus.append(t.cpu)
    return statistics.median(walls), statistics.median(cpus)


def bench_backend(sc: Scene, size: int, backend: str, repeats: int) -> dict[str, float]:
    target = torch.rand((size, size, 4), generator=torch.Generator().manual_seed(0))
    params = sc.parameters()

    def fwd() -> torch.Tensor:
        return svgshade.render(sc, size, size, backend=backend)

    def step() -> None:
        for p in params:
            p.grad = None
        loss = torch.mean((fwd() - target) ** 2)
        loss.backward()

    step()  # warm-up: shader compiles, buffer pools
    f_ms, f_cpu = median_ms(fwd, repeats)
    fb = []
    for _ in range(repeats):
        for p in params:
            p.grad = None
        with Timer() as t1:
            img = fwd()
        with Timer() as t2:
            loss = torch.mean((img - target) ** 2)
            loss.backward()
        fb.append((t1.wall, t2.wall, t1.cpu + t2.cpu, t2.cpu))
    with RssSampler() as mem:
        step()
    return {"fwd_ms": f_ms, "fwd_cpu_ms": f_cpu,
            "bwd_ms": statistics.median(x[1] for x in fb), "bwd_cpu_ms": statistics.median(x[3] for x in fb),
            "fwd_bwd_ms": statistics.median(x[0] + x[1] for x in fb),
            "fwd_bwd_cpu_ms": statistics.median(x[2] for x in fb),
            "mem_mb": (mem.peak - mem.base) / 2**20, "repeats": repeats}


def mem_case(spec: str, backend: str) -> dict[str, float]:
    """Peak RSS of one forward + backward in THIS (fresh) process beyond what torch, the GL
    context and the compiled shaders already hold: the baseline is taken after a warm-up render
    of a tiny scene (which compiles the shaders), so the delta is what the scene itself needs."""
    kind, n, size = spec.split(":")
    tiny = random_scene(2, 32, seed=1)
    t = torch.mean(svgshade.render(tiny, 32, 32, backend=backend))
    t.backward()
    sc = random_scene(int(n), int(size), seed=int(n) + int(size)) if kind == "random" else \
        dict(emoji_scenes(int(size)))[f"emoji {n}"]
    size = int(size)
    target = torch.rand((size, size, 4), generator=torch.Generator().manual_seed(0))
    sampler = RssSampler()
    base = sampler.rss()
    with sampler:
        loss = torch.mean((svgshade.render(sc, size, size, backend=backend) - target) ** 2)
        loss.backward()
    return {"base_mb": base / 2**20, "peak_delta_mb": (sampler.peak - base) / 2**20}


def mem_subprocess(spec: str, backend: str) -> dict[str, float] | None:
    """Run :func:`mem_case` in a fresh interpreter (so earlier cases' pools do not hide memory)."""
    import subprocess

    cmd = [sys.executable, __file__, "--mem-case", spec, "--mem-backend", backend]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=True).stdout
        return json.loads(out.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError) as exc:
        print(f"# memory measurement {spec} {backend} failed: {exc}", file=sys.stderr)
        return None


def bench_fused(sc: Scene, size: int, repeats: int) -> dict[str, float]:
    """GLRasterizer.forward + backward_frame on buffers packed once (no torch in the loop)."""
    p = {k: v.detach().cpu().numpy() for k, v in pack(sc, size, size).items()}
    args = (p["cubics"].astype(np.float32), p["seg_flags"].astype(np.int32), p["seg_item"].astype(np.int32),
            p["items"].astype(np.int32), p["item_color"].astype(np.float32),
            p["item_width"].astype(np.float32), p["paints"].astype(np.float32), size, size)
    glr = gl.GLRasterizer()
    grad = np.random.default_rng(1).standard_normal((size, size, 4)).astype(np.float32) * 1e-3
    img, fr = glr.forward(*args)
    glr.backward_frame(fr, grad)
    del fr
    f_ms, f_cpu = median_ms(lambda: glr.forward(*args), repeats)

    def both() -> None:
        _, fr = glr.forward(*args)
        glr.backward_frame(fr, grad)

    fb_ms, fb_cpu = median_ms(both, repeats)
    _, fr = glr.forward(*args)
    stats = {"lines": fr.n_lines, "path_tiles": fr.n_path_tiles, "refs": fr.n_refs}
    return {"fused_fwd_ms": f_ms, "fused_fwd_cpu_ms": f_cpu, "fused_fwd_bwd_ms": fb_ms,
            "fused_fwd_bwd_cpu_ms": fb_cpu, **stats}


def bench_resvg(sc: Scene, size: int, repeats: int) -> tuple[float, float] | None:
    try:
        import resvg_py
    except ImportError:
        return None
    from svgshade.svg.write import scene_to_svg_string

    text = scene_to_svg_string(sc)
    resvg_py.svg_to_bytes(svg_string=text, width=size, height=size)
    return median_ms(lambda: resvg_py.svg_to_bytes(svg_string=text, width=size, height=size), repeats)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ref-repeats", type=int, default=2, help="repeats of the reference on big cases")
    ap.add_argument("--quick", action="store_true", help="256² cases and two emoji only")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--torch-threads", type=int, default=1,
                    help="torch intra-op threads (default 1: with more, torch's OpenMP workers spin "
                         "on the same 2 cores llvmpipe's threads need; 0 keeps torch's default)")
    ap.add_argument("--mem-case", default=None, help=argparse.SUPPRESS)  # internal: random:N:size
    ap.add_argument("--mem-backend", default="shader", help=argparse.SUPPRESS)
    ap.add_argument("--mem-only", action="store_true", help="only the memory column (fresh processes)")
    args = ap.parse_args(argv)
    if args.torch_threads > 0:
        torch.set_num_threads(args.torch_threads)
    if args.mem_case:
        print(json.dumps(mem_case(args.mem_case, args.mem_backend)))
        return 0

    ctx = gl.context()
    cases: list[tuple[str, Scene, int, str]] = []
    sizes = [256] if args.quick else [256, 512]
    for size in sizes:
        for n in (16, 64, 256):
            cases.append((f"random N={n}", random_scene(n, size, seed=n + size), size, f"random:{n}:{size}"))
    for name, sc in emoji_scenes(256)[: 2 if args.quick else 5]:
        cases.append((name, sc, 256, f"emoji:{name.split()[1]}:256"))
    if args.mem_only:
        print("| scene | px | backend | baseline MB (torch + GL + shaders) | peak beyond baseline MB |")
        print("|---|---|---|---|---|")
        for name, _sc, size, spec in cases:
            for be in ("shader",) if args.no_reference else ("shader", "reference"):
                m = mem_subprocess(spec, be)
                if m:
                    print(f"| {name} | {size}² | {be} | {m['base_mb']:.0f} | {m['peak_delta_mb']:.1f} |",
                          flush=True)
        return 0

    print(f"# svgshade render benchmark — {ctx.info['GL_RENDERER']}, LP_NUM_THREADS="
          f"{os.environ.get('LP_NUM_THREADS', 'unset')}, {os.cpu_count()} CPUs, load average "
          f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    print(f"# median of {args.repeats} after a warm-up (reference: {args.ref_repeats} on N>=256 or 512²), "
          f"torch threads {torch.get_num_threads()}")
    print("# each time cell: wall ms / process CPU ms (CPU time is what the load of others does not inflate)")
    head = ("| scene | px | segs | lines | refs | shader fwd | shader bwd | shader f+b | fused fwd "
            "| fused f+b | shader MB | ref fwd | ref bwd | ref reps | ref MB | resvg fwd |")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))

    def cell(d: dict[str, Any] | None, key: str, digits: int = 1) -> str:
        if not d or key not in d:
            return "-"
        return f"{d[key]:.{digits}f} / {d[key.replace('_ms', '_cpu_ms')]:.{digits}f}"

    rows = []
    for name, sc, size, _spec in cases:
        segs = sum(sum(p.segments) for p in sc.paths)
        sh = bench_backend(sc, size, "shader", args.repeats)
        fu = bench_fused(sc, size, args.repeats)
        row: dict[str, Any] = {"scene": name, "size": size, "segments": segs, "shader": sh, "fused": fu}
        ref = None
        if not args.no_reference:
            big = size >= 512 or len(sc.paths) >= 256
            ref = bench_backend(sc, size, "reference", args.ref_repeats if big else args.repeats)
            row["reference"] = ref
        rv = bench_resvg(sc, size, args.repeats)
        row["resvg_ms"] = rv
        rows.append(row)
        rvs = "-" if rv is None else f"{rv[0]:.1f} / {rv[1]:.1f}"
        print(f"| {name} | {size}² | {segs} | {fu['lines']} | {fu['refs']} | {cell(sh, 'fwd_ms')} "
              f"| {cell(sh, 'bwd_ms')} | {cell(sh, 'fwd_bwd_ms')} | {cell(fu, 'fused_fwd_ms')} "
              f"| {cell(fu, 'fused_fwd_bwd_ms')} | {sh['mem_mb']:.0f} | {cell(ref, 'fwd_ms', 0)} "
              f"| {cell(ref, 'bwd_ms', 0)} | {(ref or {}).get('repeats', '-')} "
              f"| {'-' if ref is None else format(ref['mem_mb'], '.0f')} | {rvs} |", flush=True)
    if args.json is not None:
        fd, tmp = tempfile.mkstemp(dir=args.json.parent if str(args.json.parent) else ".", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({"renderer": ctx.info["GL_RENDERER"], "rows": rows}, f, indent=1)
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
