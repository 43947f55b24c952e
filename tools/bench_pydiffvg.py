"""Benchmark of the pydiffvg drop-in (``svgshade.pydiffvg``) beside diffvg's CPU build.

Not a test: it prints a table (``--json`` writes it too). Cases, those of
``../shared/clients/diffvg-apps/reference_speed.tsv`` (diffvg's numbers come from that file):

* ``painterly N@S``: N random open cubic strokes as diffvg's ``painterly_rendering.py`` makes them
  (``random.seed(1234)``; 1-3 segments within 0.05 of the canvas, stroke_width 1, random RGBA
  stroke), one iteration = serialize + render + composite over white + MSE to a random target +
  backward + Adam step on points, widths and colours (+ the script's clamps);
* ``closed N@256``: N random closed cubic paths (4-8 segments, control points uniform over the
  canvas, RGBA fill with alpha 0.5-1, nonzero), forward and forward + backward of an MSE to a
  random RGBA target, through ``RenderFunction.apply``;
* ``baseline``: ``svgshade.render`` of the closed 64-path scene at 256², forward + backward, in
  the same run (the machine's speed drifts: compare ratios measured in one window). "speed-up"
  is diffvg's time over this run's; "norm" first scales this run's times to the speed of the
  window diffvg was timed in (``REF_BASELINE_MS`` over the baseline of this run).

Each time is the median of ``--repeats`` after one warm-up. ``--memory`` measures, in a fresh
process, the peak resident memory (``ru_maxrss``) of 3 painterly iterations at 2,048 strokes
512² and the RSS just before them. ``--clients`` also runs the eight example scripts of
``diffvg-apps`` through ``python -m svgshade.pydiffvg`` in a scratch folder and prints their
first / last loss and seconds beside ``reference.tsv``. The machine is shared (2 cores): the load
average is printed with the table. Each painterly row also prints the median of its phases
(serialize; render = ``RenderFunction.apply``; loss = the script's composite and MSE; backward;
adam = the script's three Adam steps over one tensor per stroke and its clamps), so that the part
the drop-in does not own (adam) can be told from the part it does.

``--stage-times`` only prints the ms each shader takes in a painterly 512 iteration (a
``finish`` after each dispatch). ``--ab-pass1`` only compares, in alternating iterations of
painterly 512, the backward that reads its first pass from the forward
(``svgshade.raster.gl.Z_FROM_FINE``) with the one that recomputes it.

Usage: ``python tools/bench_pydiffvg.py [--quick] [--repeats 3] [--memory] [--clients] [--json F]``
or ``python tools/bench_pydiffvg.py --ab-pass1 | --stage-times [--repeats 4]``
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import svgshade  # noqa: E402
from svgshade import pydiffvg  # noqa: E402
from svgshade.scene import Canvas, Scene  # noqa: E402
from svgshade.scene import Path as SPath  # noqa: E402

APPS = (REPO / ".." / "shared" / "clients" / "diffvg-apps").resolve()
# svgshade.render's closed 64-path fwd+bwd in the window where reference_speed.tsv's diffvg numbers
# were taken (issue 16: 13.7 s diffvg, 0.15 s svgshade): the "norm" column scales this run's times
# by REF_BASELINE_MS / (this run's baseline) before dividing diffvg's by them.
REF_BASELINE_MS = 150.0


def painterly_scene(n: int, size: int) -> tuple[list[Any], list[Any]]:
    """diffvg's painterly_rendering.py initialisation, random.seed(1234)."""
    random.seed(1234)
    shapes, groups = [], []
    for _ in range(n):
        segs = random.randint(1, 3)
        p0 = (random.random(), random.random())
        pts = [p0]
        for _ in range(segs):
            r = 0.05
            p1 = (p0[0] + r * (random.random() - 0.5), p0[1] + r * (random.random() - 0.5))
            p2 = (p1[0] + r * (random.random() - 0.5), p1[1] + r * (random.random() - 0.5))
            p3 = (p2[0] + r * (random.random() - 0.5), p2[1] + r * (random.random() - 0.5))
            pts += [p1, p2, p3]
            p0 = p3
        t = torch.tensor(pts) * size
        shapes.append(pydiffvg.Path(torch.zeros(segs, dtype=torch.int32) + 2, t, False, torch.tensor(1.0)))
        groups.append(
            pydiffvg.ShapeGroup(
                torch.tensor([len(shapes) - 1]),
                None,
                stroke_color=torch.tensor([random.random() for _ in range(4)]),
            )
        )
    return shapes, groups


def closed_scene(n: int, size: int, seed: int) -> tuple[list[Any], list[Any]]:
    rng = np.random.default_rng(seed)
    shapes, groups = [], []
    for i in range(n):
        k = int(rng.integers(4, 9))
        pts = torch.tensor(rng.uniform(0, size, (3 * k, 2)), dtype=torch.float32, requires_grad=True)
        shapes.append(pydiffvg.Path(torch.full((k,), 2, dtype=torch.int32), pts, True))
        fill = torch.tensor(
            [*rng.uniform(0, 1, 3), rng.uniform(0.5, 1.0)], dtype=torch.float32, requires_grad=True
        )
        groups.append(pydiffvg.ShapeGroup(torch.tensor([i]), fill, use_even_odd_rule=False))
    return shapes, groups


def baseline_scene(n: int, size: int, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(n):
        k = int(rng.integers(4, 9))
        pts = torch.tensor(rng.uniform(0, size, (3 * k, 2)), dtype=torch.float32, requires_grad=True)
        fill = torch.tensor(
            [*rng.uniform(0, 1, 3), rng.uniform(0.5, 1.0)], dtype=torch.float32, requires_grad=True
        )
        paths.append(SPath(points=pts, segments=[k], closed=[True], fill=fill))
    return Scene(Canvas(size, size, (0, 0, size, size)), paths)


def _median_ms(fn: Any, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def painterly_step(n: int, size: int, phases: dict[str, list[float]] | None = None) -> Any:
    """One painterly iteration as a function; with ``phases``, each call appends the seconds of
    its phases (serialize, render, loss, backward, adam: the optimizer steps and the clamps)."""
    shapes, groups = painterly_scene(n, size)
    pts = [s.points.requires_grad_(True) for s in shapes]
    widths = [s.stroke_width.requires_grad_(True) for s in shapes]
    cols = [g.stroke_color.requires_grad_(True) for g in groups]
    opt_p = torch.optim.Adam(pts, lr=1.0)
    opt_w = torch.optim.Adam(widths, lr=0.1)
    opt_c = torch.optim.Adam(cols, lr=0.01)
    target = torch.rand(size, size, 3, generator=torch.Generator().manual_seed(0))

    def step() -> None:
        t = [time.perf_counter()]
        for o in (opt_p, opt_w, opt_c):
            o.zero_grad()
        args = pydiffvg.RenderFunction.serialize_scene(size, size, shapes, groups)
        t.append(time.perf_counter())
        img = pydiffvg.RenderFunction.apply(size, size, 2, 2, 0, None, *args)
        t.append(time.perf_counter())
        img = img[:, :, 3:4] * img[:, :, :3] + torch.ones(size, size, 3) * (1 - img[:, :, 3:4])
        loss = (img - target).pow(2).mean()
        t.append(time.perf_counter())
        loss.backward()
        t.append(time.perf_counter())
        for o in (opt_p, opt_w, opt_c):
            o.step()
        with torch.no_grad():
            for w in widths:
                w.clamp_(1.0, 3.0)
            for c in cols:
                c.clamp_(0.0, 1.0)
        t.append(time.perf_counter())
        if phases is not None:
            for name, a, b in zip(PHASES, t[:-1], t[1:], strict=True):
                phases.setdefault(name, []).append(b - a)

    return step


PHASES = ("serialize", "render", "loss", "backward", "adam")


def closed_fns(n: int, size: int) -> tuple[Any, Any]:
    shapes, groups = closed_scene(n, size, seed=n + size)
    target = torch.rand(size, size, 4, generator=torch.Generator().manual_seed(1))

    def fwd() -> torch.Tensor:
        args = pydiffvg.RenderFunction.serialize_scene(size, size, shapes, groups)
        return pydiffvg.RenderFunction.apply(size, size, 2, 2, 0, None, *args)

    def fwd_bwd() -> None:
        ((fwd() - target) ** 2).mean().backward()

    return (lambda: fwd()), fwd_bwd


def baseline_ms(repeats: int) -> float:
    sc = baseline_scene(64, 256, seed=64 + 256)
    target = torch.rand(256, 256, 4, generator=torch.Generator().manual_seed(1))

    def fb() -> None:
        ((svgshade.render(sc, 256, 256) - target) ** 2).mean().backward()

    return _median_ms(fb, repeats)


def reference_speed() -> dict[tuple[str, int, int], tuple[float | None, float]]:
    out: dict[tuple[str, int, int], tuple[float | None, float]] = {}
    f = APPS / "reference_speed.tsv"
    if not f.is_file():
        return out
    for line in f.read_text().splitlines():
        if line.startswith("#") or line.startswith("scene") or not line.strip():
            continue
        scene, paths, pixels, fwd, it = line.split("\t")
        out[(scene, int(paths), int(pixels))] = (None if fwd == "-" else float(fwd), float(it))
    return out


def ab_pass1(repeats: int) -> dict[str, dict[str, float]]:
    """Painterly 512@256 with the backward's pass 1 read from the forward (``gl.Z_FROM_FINE``)
    and recomputed, alternating per iteration; median ms of the render and backward phases."""
    from svgshade.raster import gl

    phases: dict[str, list[float]] = {}
    step = painterly_step(512, 256, phases)
    out: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    try:
        for z in (True, False):  # warm-up: both shader variants compiled
            gl.Z_FROM_FINE = z
            step()
        for _ in range(repeats):
            for z in (True, False):
                gl.Z_FROM_FINE = z
                phases.clear()
                step()
                out[z].append((phases["render"][0], phases["backward"][0]))
    finally:
        gl.Z_FROM_FINE = True
    return {
        f"z_from_fine={z}": {
            "render_ms": 1e3 * statistics.median(r for r, _ in v),
            "backward_ms": 1e3 * statistics.median(b for _, b in v),
        }
        for z, v in out.items()
    }


def stage_times(n: int, size: int, repeats: int) -> dict[str, float]:
    """Per painterly iteration: ms in each shader (a ``finish`` after every dispatch, so the
    stages do not overlap) and the whole iteration, means over ``repeats`` after two warm-ups."""
    from svgshade.raster import gl, gl_backward, gl_core

    names: dict[int, str] = {}
    spent: dict[str, float] = {}
    orig = gl_core.dispatch

    def timed(prog: Any, groups: Any, uniforms: Any = None) -> None:
        if id(prog) not in names:
            for key, p in [*gl_core._programs.items(), *gl_backward._programs.items()]:
                names[id(p)] = key[0]
        t = time.perf_counter()
        orig(prog, groups, uniforms)
        gl_core.context().finish()
        name = names.get(id(prog), "?")
        spent[name] = spent.get(name, 0.0) + time.perf_counter() - t

    step = painterly_step(n, size)
    step()
    step()
    gl_core.dispatch = gl.dispatch = timed  # type: ignore[assignment]
    try:
        spent.clear()
        t = time.perf_counter()
        for _ in range(repeats):
            step()
        total = time.perf_counter() - t
    finally:
        gl_core.dispatch = gl.dispatch = orig  # type: ignore[assignment]
    out = {k: 1e3 * v / repeats for k, v in sorted(spent.items(), key=lambda kv: -kv[1])}
    out["all shaders"] = sum(out.values())
    out["iteration"] = 1e3 * total / repeats
    return out


def memory_child() -> None:
    step = painterly_step(2048, 512)
    step()  # warm-up: context, shaders, pools
    before = _rss_now_mb()
    for _ in range(3):
        step()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"rss_before_mb": before, "peak_rss_mb": peak}))


def _rss_now_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run_clients() -> list[dict[str, Any]]:
    ref = {}
    for line in (APPS / "reference.tsv").read_text().splitlines():
        if line.startswith("#") or line.startswith("script"):
            continue
        name, rc, first, last, secs, iters = line.split("\t")
        ref[name] = (float(first), float(last), float(secs), int(iters))
    rows = []
    for name in sorted(ref):
        with tempfile.TemporaryDirectory(prefix="bench_pydiffvg_") as tmp:
            shutil.copy(APPS / f"{name}.py", tmp)
            env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
            t = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-m", "svgshade.pydiffvg", f"{name}.py"],
                cwd=tmp,
                env=env,
                capture_output=True,
                text=True,
            )
            secs = time.perf_counter() - t
        losses = [float(m) for m in re.findall(r"^loss: (\S+)$", proc.stdout, re.M)]
        rows.append(
            {
                "script": name,
                "rc": proc.returncode,
                "first": losses[0] if losses else None,
                "last": losses[-1] if losses else None,
                "seconds": secs,
                "iterations": len(losses),
                "diffvg_first": ref[name][0],
                "diffvg_last": ref[name][1],
                "diffvg_seconds": ref[name][2],
            }
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="skip the 2,048-stroke 512² case")
    ap.add_argument("--memory", action="store_true")
    ap.add_argument("--clients", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--stage-times", action="store_true",
                    help="only: ms per shader stage in a painterly 512 iteration")
    ap.add_argument("--ab-pass1", action="store_true",
                    help="only: painterly 512 with the backward's pass 1 from the forward vs recomputed")
    ap.add_argument("--memory-child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.memory_child:
        memory_child()
        return 0
    if a.stage_times:
        st = stage_times(512, 256, a.repeats)
        print(f"load average {os.getloadavg()}; painterly 512@256, ms per iteration: "
              + ", ".join(f"{k} {v:.1f}" for k, v in st.items()))
        return 0
    if a.ab_pass1:
        print(f"load average {os.getloadavg()}; painterly 512@256, {a.repeats} alternations: "
              f"{ab_pass1(a.repeats)}")
        return 0
    ref = reference_speed()
    rows: list[dict[str, Any]] = []
    base0 = baseline_ms(a.repeats)
    cases = [("painterly", 512, 256)] + ([] if a.quick else [("painterly", 2048, 512)])
    for kind, n, size in cases:
        phases: dict[str, list[float]] = {}
        step = painterly_step(n, size, phases)
        ms = _median_ms(step, a.repeats)
        rows.append(
            {
                "case": f"{kind} {n}@{size}",
                "fwd_ms": None,
                "iter_ms": ms,
                "diffvg_iter_ms": ref.get((kind, n, size), (None, None))[1],
                # the warm-up's phases left out
                "phases_ms": {k: 1e3 * statistics.median(v[1:]) for k, v in phases.items()},
            }
        )
    for n in (16, 64):
        f, fb = closed_fns(n, 256)
        rows.append(
            {
                "case": f"closed {n}@256",
                "fwd_ms": _median_ms(f, a.repeats),
                "iter_ms": _median_ms(fb, a.repeats),
                "diffvg_fwd_ms": ref.get(("closed", n, 256), (None, None))[0],
                "diffvg_iter_ms": ref.get(("closed", n, 256), (None, None))[1],
            }
        )
    base1 = baseline_ms(a.repeats)
    print(
        f"load average {os.getloadavg()}; torch threads 1; baseline svgshade.render closed 64@256 "
        f"fwd+bwd: {base0:.1f} ms before, {base1:.1f} ms after"
    )
    base = (base0 + base1) / 2
    print(f"{'case':<20}{'fwd ms':>10}{'iter ms':>10}{'diffvg iter':>13}{'speed-up':>10}{'norm':>8}")
    for r in rows:
        d = r.get("diffvg_iter_ms")
        su = f"{d / r['iter_ms']:.1f}x" if d else "-"
        r["speedup_normalized"] = d / (r["iter_ms"] * REF_BASELINE_MS / base) if d else None
        norm = f"{r['speedup_normalized']:.1f}x" if d else "-"
        fwd = f"{r['fwd_ms']:.1f}" if r["fwd_ms"] is not None else "-"
        print(f"{r['case']:<20}{fwd:>10}{r['iter_ms']:>10.1f}{(d or 0):>13.0f}{su:>10}{norm:>8}")
        if "phases_ms" in r:
            print("    phases (median ms): " + ", ".join(f"{k} {v:.1f}" for k, v in r["phases_ms"].items()))
    out: dict[str, Any] = {"baseline_ms": [base0, base1], "cases": rows, "load": os.getloadavg()}
    if a.memory:
        proc = subprocess.run(
            [sys.executable, __file__, "--memory-child"],
            capture_output=True,
            text=True,
            env=dict(os.environ, OMP_NUM_THREADS="1"),
        )
        mem = (
            json.loads(proc.stdout.strip().splitlines()[-1])
            if proc.returncode == 0
            else {"error": proc.stderr[-500:]}
        )
        print(f"memory, painterly 2048@512 (3 iterations after a warm-up): {mem}")
        out["memory"] = mem
    if a.clients:
        crow = run_clients()
        print(f"{'client':<20}{'first':>10}{'last':>10}{'s':>8} | {'diffvg first':>12}{'last':>10}{'s':>8}")
        for r in crow:
            print(
                f"{r['script']:<20}{r['first'] or 0:>10.1f}{r['last'] or 0:>10.3f}{r['seconds']:>8.1f} | "
                f"{r['diffvg_first']:>12.1f}{r['diffvg_last']:>10.3f}{r['diffvg_seconds']:>8.1f}"
            )
        out["clients"] = crow
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
