"""Benchmark ``svgshade render`` from the shell, beside resvg, in one window.

    python tools/bench_render_cli.py [--corpus ../shared/data/corpus/twemoji] [--width 256]
    python tools/bench_render_cli.py --repo /path/to/main --repo .   # two checkouts, interleaved

Times (wall and CPU of the child processes, median of ``--repeats``):
1. one small file, ``python -m svgshade render F -o F.png`` (target: under 0.5 s wall);
2. the same, with an empty Mesa shader cache (``MESA_SHADER_CACHE_DIR`` set to a new folder):
   what the first render on a fresh machine pays for compiling the shaders (one run);
3. the same file through the torch path (``svgshade.render``), what the command ran before;
4. where one file's time goes (one process, timed in it, median of ``--repeats``: numpy import,
   GL context, the first render with its shader compiles, a second render of the same file);
5. every file of the corpus folder in ONE invocation (target: 400 Twemoji at 256 px under 20 s);
6. resvg on the same files in the same window: the ``resvg`` binary, one process per file, when
   it is on PATH; otherwise resvg-py in one Python process (``svg_to_bytes`` + writing the PNG,
   system fonts skipped: the files have no text), which is what this prints as ``resvg-py``.

Python bytecode is warm, as in an installed package: each checkout gets one untimed run of each
command first with bytecode writing on (``PYTHONDONTWRITEBYTECODE`` is removed from the
children's environment), so no timed run compiles svgshade's sources. The Mesa shader cache is
whatever the environment gives (printed); item 2 shows what it saves.

With several ``--repo`` checkouts each timing runs them in turn (A B A B ...), so they share the
machine's load; the ratios to the first are printed. The machine's speed drifts and other jobs
share it: the load average is printed with the timings, and the claims to quote are ratios
measured in the same run.
"""

from __future__ import annotations

import argparse
import json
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

# Where one file's time goes, in one process. OPENBLAS_NUM_THREADS=1 as `svgshade render` sets it.
PHASES = """
import json, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
from svgshade.raster import gl_core
gl_core.context()
t2 = time.perf_counter()
from svgshade.svg import load_svg
from svgshade.raster.forward import render_array
t3 = time.perf_counter()
scene = load_svg(sys.argv[1], tensors=False)
t4 = time.perf_counter()
render_array(scene, int(sys.argv[2]), int(sys.argv[2]), backend=sys.argv[3])
t5 = time.perf_counter()
render_array(scene, int(sys.argv[2]), int(sys.argv[2]), backend=sys.argv[3])
t6 = time.perf_counter()
print(json.dumps({"numpy import": t1 - t0, "GL context": t2 - t1, "svg + forward imports": t3 - t2,
                  "parse": t4 - t3, "first render (shader compiles)": t5 - t4,
                  "second render": t6 - t5}))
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


def timed(cmd: list[str], env: dict[str, str], cwd: Path | None = None) -> tuple[float, float, str]:
    """(wall s, CPU s of the child and its threads, stdout) of one command; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise SystemExit(f"failed ({run.returncode}): {' '.join(cmd[:6])} ...\n{run.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, run.stdout


def load() -> str:
    return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def shader_cache_dir() -> str:
    """Where Mesa keeps compiled shaders for this environment (its own rule, Mesa 22)."""
    if os.environ.get("MESA_SHADER_CACHE_DISABLE", "").lower() in ("1", "true", "yes"):
        return "disabled (MESA_SHADER_CACHE_DISABLE)"
    if os.environ.get("MESA_SHADER_CACHE_DIR"):
        return os.environ["MESA_SHADER_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "mesa_shader_cache")


def repo_env(repo: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(repo) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its .pyc files
    return env


def describe(repo: Path) -> str:
    rev = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return f"{repo} ({rev or '?'}{', modified' if dirty else ''})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", type=Path, default=DEFAULT_CORPUS)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=5, help="runs of the one-file timings (median)")
    ap.add_argument("--folder-repeats", type=int, default=1, help="runs of the whole-folder timings (min)")
    ap.add_argument("--backend", default="shader", choices=("shader", "reference"))
    ap.add_argument("--limit", type=int, default=None, help="only the first N files of the corpus")
    ap.add_argument("--repo", type=Path, action="append", default=None,
                    help="svgshade checkout to time (repeatable; default: this one)")
    ap.add_argument("--skip-torch", action="store_true", help="leave out the torch-path timing")
    args = ap.parse_args(argv)
    files = sorted(args.corpus.glob("*.svg"))[: args.limit]
    if not files:
        raise SystemExit(f"no SVG files in {args.corpus}")
    repos = [r.resolve() for r in (args.repo or [REPO])]
    envs = [repo_env(r) for r in repos]
    names = [chr(ord("A") + i) for i in range(len(repos))]
    py = sys.executable
    one = files[0]
    w = str(args.width)
    print(f"{len(files)} files from {args.corpus}, {args.width} px, backend {args.backend}; "
          f"{os.cpu_count()} cores; Mesa shader cache: {shader_cache_dir()}")
    for n, r in zip(names, repos, strict=True):
        print(f"  {n}: {describe(r)}")
    print("bytecode: warm .pyc (one untimed run of each command per checkout writes them)")
    print(f"start: {load()}")

    def row(label: str, cmd_for, n_runs: int, env_extra: dict[str, str] | None = None,
            warm: bool = True) -> list[tuple[float, float]]:
        """Median (wall, CPU) of ``n_runs`` per checkout, the checkouts interleaved."""
        runs: list[list[tuple[float, float]]] = [[] for _ in repos]
        for k, r in enumerate(repos):
            if warm:
                timed(cmd_for(r), envs[k], cwd=r)
        for _ in range(n_runs):
            for k, r in enumerate(repos):
                runs[k].append(timed(cmd_for(r), dict(envs[k], **(env_extra or {})), cwd=r)[:2])
        out = [(statistics.median(x[0] for x in rk), statistics.median(x[1] for x in rk)) for rk in runs]
        cells = "  ".join(f"{n} {wall:6.2f} s wall {cpu:5.2f} s CPU"
                          for n, (wall, cpu) in zip(names, out, strict=True))
        ratio = "".join(f"  {n}/A {out[k][0] / out[0][0]:.2f}" for k, n in enumerate(names) if k)
        print(f"{label:<34} {cells}{ratio}  ({load()})")
        return out

    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        render_one = [py, "-m", "svgshade", "render", str(one), "-o", str(t / "one.png"), "--width", w,
                      "--backend", args.backend]
        row(f"one file ({one.name}), svgshade render", lambda r: render_one, args.repeats)
        cold = t / "mesa-cache"

        def cold_cmd(r: Path) -> list[str]:
            shutil.rmtree(cold, ignore_errors=True)
            cold.mkdir()
            return render_one

        row("  the same, empty shader cache", cold_cmd, 1, {"MESA_SHADER_CACHE_DIR": str(cold)})
        if not args.skip_torch:
            row("  the same, torch path (before)",
                lambda r: [py, "-c", TORCH_PATH, str(one), str(t / "torch.png"), w, args.backend],
                args.repeats)
        row("python -c pass (startup floor)", lambda r: [py, "-c", "pass"], args.repeats, warm=False)
        phase_cmd = [py, "-c", PHASES, str(one), w, args.backend]
        phase_envs = [dict(e, OPENBLAS_NUM_THREADS="1") for e in envs]
        phases: list[list[dict[str, float]]] = [[] for _ in repos]
        for k, r in enumerate(repos):
            timed(phase_cmd, phase_envs[k], cwd=r)  # warm-up
        for _ in range(args.repeats):
            for k, r in enumerate(repos):
                phases[k].append(json.loads(timed(phase_cmd, phase_envs[k], cwd=r)[2]))
        for k, runs in enumerate(phases):
            print(f"  {names[k]}, in one process (median): " + ", ".join(
                f"{key} {1000 * statistics.median(x[key] for x in runs):.0f} ms" for key in runs[0]))

        inputs = [str(args.corpus)] if args.limit is None else [str(f) for f in files]
        out = t / "svgshade"

        def folder_cmd(r: Path) -> list[str]:
            shutil.rmtree(out, ignore_errors=True)
            return [py, "-m", "svgshade", "render", *inputs, "-o", str(out), "--width", w,
                    "--backend", args.backend]

        ours = row(f"{len(files)} files, svgshade render", folder_cmd, args.folder_repeats, warm=False)
        n_ours = len(list(out.glob("*.png")))
        if n_ours != len(files):
            print(f"  note: svgshade wrote {n_ours} of {len(files)} PNGs")
        for n, (wall, _cpu) in zip(names, ours, strict=True):
            print(f"  {n}: {1000 * wall / len(files):.0f} ms/file wall")

        theirs = []
        binary = shutil.which("resvg")
        for _ in range(args.folder_repeats):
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
                theirs.append(timed([py, "-c", RESVG_PY, str(rout), w, *map(str, files)], envs[0])[:2])
        r_wall, r_cpu = min(theirs)
        name = "resvg (CLI, a process per file)" if binary else "resvg-py (in one process)"
        print(f"{len(files)} files, {name}: {r_wall:6.2f} s wall {r_cpu:5.2f} s CPU "
              f"({1000 * r_wall / len(files):.0f} ms/file; {load()})")
        for n, (o_wall, o_cpu) in zip(names, ours, strict=True):
            print(f"ratio svgshade {n} / resvg: {o_wall / r_wall:.2f} wall, "
                  f"{o_cpu / max(r_cpu, 1e-9):.2f} CPU")
    print(f"end: {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
