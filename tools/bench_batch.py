#!/usr/bin/env python
"""`svgshade batch` against one `svgshade customize` process per job, and on a local Ray cluster.

Jobs: the first N emoji pairs of ../shared/data/pairs.tsv in --target mode, the target being the
pair's target SVG rendered and degraded as tools/eval.py does (resvg at 512 px over white, then
blur, colour jitter, noise, JPEG q70, seeded by the pair's row). Weight-free defaults
(200 iterations at 224 px) unless --iterations / --size say otherwise. Three ways, one window:

* ``loop``: N `svgshade customize` processes one after the other (each pays imports, the GL
  context and shader compiles again);
* ``pool``: `svgshade batch --workers W` (W long-lived worker processes);
* ``ray``: `svgshade batch --ray ADDRESS --workers W` on a one-node Ray cluster this script starts
  (``ray start --head --num-cpus W``) and stops.

Reported: jobs per minute, peak memory (the sum of the resident sets of the run's process tree,
sampled every 0.2 s; for Ray the whole cluster's processes with it), and the per-stage seconds
of the jobs (from their report.json) that docs/batch.md's cluster estimate starts from.

    python tools/bench_batch.py [--jobs 24] [--workers 2] [--iterations 200] [--size 224]
        [--modes loop,pool,ray] [--out bench_batch_out]
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from statistics import median
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _eval_alignment() -> Any:
    spec = importlib.util.spec_from_file_location("eval_alignment", REPO / "tools" / "eval_alignment.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        kids.setdefault(ppid, []).append(int(d))
    return kids


def _rss(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def tree_rss(roots: list[int]) -> int:
    """Resident bytes of ``roots`` and all their descendants, now."""
    kids = _children()
    seen, stack, total = set(), list(roots), 0
    while stack:
        p = stack.pop()
        if p in seen:
            continue
        seen.add(p)
        total += _rss(p)
        stack += kids.get(p, [])
    return total


class PeakMemory:
    """Samples the process trees of ``roots()`` every 0.2 s in a thread; ``peak`` in bytes."""

    def __init__(self, roots: Any) -> None:
        self.roots, self.peak, self._stop = roots, 0, threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.2):
            self.peak = max(self.peak, tree_rss(self.roots()))

    def __enter__(self) -> PeakMemory:
        self._t.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._t.join()


def build_jobs(data: Path, out: Path, n: int, iterations: int, size: int) -> Path:
    import numpy as np
    from PIL import Image

    ea = _eval_alignment()
    with open(data / "pairs.tsv", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    inputs = out / "inputs"
    inputs.mkdir(parents=True, exist_ok=True)
    manifest = out / "manifest.csv"
    with open(manifest, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["id", "exemplar", "target", "iterations", "size"])
        for i, r in enumerate(rows[:n]):  # the degradation seed is the row, as in tools/eval.py
            png = inputs / f"pair{i:02d}.png"
            if not png.is_file():
                img = ea.degrade(ea.render_target(data / r["target_file"]), i)
                Image.fromarray(np.ascontiguousarray(img)).save(png)
            w.writerow([f"pair{i:02d}", str(data / r["exemplar_file"]), str(png), iterations, size])
    return manifest


def _svgshade(*args: str) -> list[str]:
    return [sys.executable, "-m", "svgshade", *args]


def run_loop(manifest: Path, out: Path, env: dict[str, str]) -> dict[str, Any]:
    with open(manifest, newline="") as f:
        rows = list(csv.DictReader(f))
    (out / "loop").mkdir(parents=True, exist_ok=True)
    current: list[int] = []
    failed = 0
    t0 = time.perf_counter()
    with PeakMemory(lambda: list(current)) as mem:
        for r in rows:
            cmd = _svgshade("customize", r["exemplar"], "--target", r["target"], "-o",
                            str(out / "loop" / f"{r['id']}.svg"), "--iterations", r["iterations"],
                            "--size", r["size"], "--quiet")
            p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            current[:] = [p.pid]
            failed += p.wait() != 0
    wall = time.perf_counter() - t0
    reports = [out / "loop" / f"{r['id']}_work" / "report.json" for r in rows]
    return {"wall_s": wall, "jobs": len(rows), "failed": failed, "peak_rss": mem.peak, "reports": reports}


def run_batch_cmd(manifest: Path, outdir: Path, env: dict[str, str], extra: list[str],
                  extra_roots: Any = lambda: []) -> dict[str, Any]:
    shutil.rmtree(outdir, ignore_errors=True)
    t0 = time.perf_counter()
    p = subprocess.Popen(_svgshade("batch", str(manifest), "-o", str(outdir), "--quiet", *extra),
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with PeakMemory(lambda: [p.pid, *extra_roots()]) as mem:
        text, _ = p.communicate()
    wall = time.perf_counter() - t0
    with open(outdir / "summary.csv", newline="") as f:
        s = list(csv.DictReader(f))
    return {"wall_s": wall, "jobs": len(s), "failed": sum(r["status"] != "ok" for r in s),
            "peak_rss": mem.peak, "reports": [outdir / r["id"] / "report.json" for r in s],
            "rc": p.returncode, "tail": text[-500:]}


class LocalRay:
    """A one-node Ray cluster in its own process group (stopped by killing that group)."""

    def __init__(self, cpus: int, root: Path, env: dict[str, str]) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.env = dict(env, RAY_AUTH_TOKEN=secrets.token_hex(16), RAY_USAGE_STATS_ENABLED="0")
        root.mkdir(parents=True, exist_ok=True)
        ray_bin = Path(sys.executable).parent / "ray"
        self.proc = subprocess.Popen(
            [str(ray_bin), "start", "--head", "--block", f"--port={self.port}", f"--num-cpus={cpus}",
             "--num-gpus=0", "--include-dashboard=false", f"--temp-dir={root / 'tmp'}",
             "--disable-usage-stats"],
            env=self.env, stdout=open(root / "ray.log", "wb"), stderr=subprocess.STDOUT,
            start_new_session=True)
        t0 = time.time()
        while time.time() - t0 < 180:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            if self.proc.poll() is not None:
                break
            time.sleep(0.5)
        raise RuntimeError(f"ray did not start: {(root / 'ray.log').read_text()[-1000:]}")

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def stop(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            time.sleep(3)
        self.proc.wait(10)


def stage_seconds(reports: list[Path]) -> dict[str, float]:
    """Median seconds per stage over the jobs' reports."""
    per: dict[str, list[float]] = {}
    for f in reports:
        try:
            t = json.loads(f.read_text())["timings"]
        except (OSError, ValueError, KeyError):
            continue
        for k in ("align", "metrics", "write", "total"):
            if isinstance(t.get(k), (int, float)):
                per.setdefault(k, []).append(float(t[k]))
        opt = t.get("optimize") or {}
        for k in ("total", "render", "backward"):
            if isinstance(opt.get(k), (int, float)):
                per.setdefault(f"optimize.{k}", []).append(float(opt[k]))
    return {k: round(median(v), 3) for k, v in per.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=Path("bench_batch_out"))
    ap.add_argument("--jobs", type=int, default=24)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--modes", default="loop,pool,ray")
    args = ap.parse_args(argv)
    if not (args.data / "pairs.tsv").is_file():
        print(f"bench_batch: no pairs.tsv in {args.data}", file=sys.stderr)
        return 2
    modes = [m for m in args.modes.split(",") if m]
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    manifest = build_jobs(args.data, out, args.jobs, args.iterations, args.size)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if not env.get("OMP_NUM_THREADS"):
        env.pop("OMP_NUM_THREADS", None)  # an empty value is an error to libgomp
    results: dict[str, Any] = {}
    for mode in modes:
        print(f"bench_batch: {mode} ...", file=sys.stderr, flush=True)
        if mode == "loop":
            shutil.rmtree(out / "loop", ignore_errors=True)
            r = run_loop(manifest, out, env)
        elif mode == "pool":
            r = run_batch_cmd(manifest, out / "pool", env, ["--workers", str(args.workers)])
        elif mode == "ray":
            cluster = LocalRay(args.workers, out / "ray-cluster", env)
            try:
                r = run_batch_cmd(manifest, out / "ray", cluster.env,
                                  ["--workers", str(args.workers), "--ray", cluster.address],
                                  extra_roots=lambda c=cluster: [c.proc.pid])
            finally:
                cluster.stop()
        else:
            print(f"bench_batch: unknown mode {mode}", file=sys.stderr)
            return 2
        r["jobs_per_min"] = r["jobs"] / r["wall_s"] * 60
        r["stages"] = stage_seconds(r.pop("reports"))
        results[mode] = r
        print(f"  {r['jobs']} jobs in {r['wall_s']:.0f} s: {r['jobs_per_min']:.2f} jobs/min, "
              f"peak {r['peak_rss'] / 2**30:.2f} GiB, {r['failed']} failed", file=sys.stderr, flush=True)
    loadavg = os.getloadavg()
    meta = {"jobs": args.jobs, "workers": args.workers, "iterations": args.iterations, "size": args.size,
            "cores": os.cpu_count(), "loadavg_at_end": loadavg, "time": time.strftime("%Y-%m-%d %H:%M:%S")}
    (out / "bench.json").write_text(json.dumps({"meta": meta, "results": results}, indent=2, default=str))
    print(f"\n{args.jobs} jobs ({args.iterations} iterations at {args.size} px), {args.workers} workers, "
          f"{os.cpu_count()} cores, load average at the end {loadavg[0]:.1f}\n")
    print("| mode | wall s | jobs/min | vs loop | peak memory GiB | failed |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    base = results.get("loop", {}).get("jobs_per_min")
    for mode, r in results.items():
        ratio = f"{r['jobs_per_min'] / base:.2f}x" if base else "-"
        print(f"| {mode} | {r['wall_s']:.0f} | {r['jobs_per_min']:.2f} | {ratio} "
              f"| {r['peak_rss'] / 2**30:.2f} | {r['failed']} |")
    for mode, r in results.items():
        print(f"\n{mode} median stage seconds per job: {r['stages']}")
    if "pool" in results and "ray" in results:
        ratio = results["ray"]["jobs_per_min"] / results["pool"]["jobs_per_min"]
        print(f"\nray / pool throughput: {ratio:.2f}")
    return 0 if all(r["failed"] == 0 for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
