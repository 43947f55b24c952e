"""Layered scenes: the fine stage's blend stack against composite.py's separate passes.

Usage: python tools/bench_layers.py [--size 256] [--paths 24] [--scenes 4] [--repeats 5]
                                    [--only forward|reference-grad|shader-grad]

Forward (``render_array`` on the shader backend, ``forward.LAYER_STACK`` on / off), on the
reference backend forward + backward of ``render`` (``render.LAYER_STACK_GRAD`` on / off), and
on the shader backend forward + backward of ``render`` on scenes whose layers all blend
source-over and on scenes of every mode (``render.SHADER_STACK_GRAD`` on / off: backward.comp
through the stack against composite.py's passes), interleaved, on random nested layered scenes
(tests/_raster_scenes.random_layered_scene).
Prints median process CPU seconds per pass over all scenes and the ratio stack / composite
(CPU time: what other processes' load inflates least; the machine is shared).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import torch  # noqa: E402
from _raster_scenes import random_layered_scene  # noqa: E402

import svgshade  # noqa: E402
from svgshade.raster import forward  # noqa: E402
from svgshade.raster import render as render_mod  # noqa: E402
from svgshade.raster.contract import BLEND_MODES  # noqa: E402


def _forward(scenes: list, size: int) -> None:
    for sc in scenes:
        forward.premult_array(sc, size, size, "shader")


def _fwd_bwd(scenes: list, size: int, backend: str = "reference") -> None:
    for sc in scenes:
        for p in sc.paths:
            p.points.requires_grad_(True)
            p.points.grad = None
        img = svgshade.render(sc, size, size, backend=backend)
        img.sum().backward()


def _fwd_bwd_shader(scenes: list, size: int) -> None:
    _fwd_bwd(scenes, size, "shader")


def _time(fn, scenes, size, set_flag, repeats: int) -> tuple[float, float]:
    """Median CPU seconds of fn with the stack on and off, interleaved (after a warm-up each)."""
    out: dict[bool, list[float]] = {True: [], False: []}
    for flag in (True, False):
        set_flag(flag)
        fn(scenes, size)
    for _ in range(repeats):
        for flag in (True, False):
            set_flag(flag)
            t = time.process_time()
            fn(scenes, size)
            out[flag].append(time.process_time() - t)
    return statistics.median(out[True]), statistics.median(out[False])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--paths", type=int, default=24)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", choices=("forward", "reference-grad", "shader-grad"))
    a = ap.parse_args()
    torch.set_num_threads(1)
    scenes = [random_layered_scene(s, a.paths, a.size, BLEND_MODES) for s in range(a.scenes)]
    print(f"{a.scenes} scenes, {a.paths} paths, {sum(len(s.layers) for s in scenes)} layers, {a.size}²")

    def fwd_flag(v: bool) -> None:
        forward.LAYER_STACK = v

    def grad_flag(v: bool) -> None:
        render_mod.LAYER_STACK_GRAD = ("reference",) if v else ()

    def shader_flag(v: bool) -> None:
        render_mod.SHADER_STACK_GRAD = v

    if a.only in (None, "forward"):
        st, co = _time(_forward, scenes, a.size, fwd_flag, a.repeats)
        print(f"shader forward (render_array)        stack {st:.3f} s  composite {co:.3f} s  "
              f"ratio {st / co:.2f}")
    small = max(64, a.size // 2)
    if a.only in (None, "reference-grad"):
        scenes_small = [random_layered_scene(s, a.paths, small, BLEND_MODES) for s in range(a.scenes)]
        st, co = _time(_fwd_bwd, scenes_small, small, grad_flag, max(1, a.repeats // 2))
        print(f"reference forward+backward at {small}²  stack {st:.3f} s  composite {co:.3f} s  "
              f"ratio {st / co:.2f}")
    if a.only in (None, "shader-grad"):
        for name, modes in (("source-over", ("normal",)), ("every mode", BLEND_MODES)):
            sc = [random_layered_scene(s, a.paths, a.size, modes) for s in range(a.scenes)]
            st, co = _time(_fwd_bwd_shader, sc, a.size, shader_flag, a.repeats)
            print(f"shader forward+backward ({name}, {sum(len(s.layers) for s in sc)} layers)  "
                  f"stack {st:.3f} s  composite {co:.3f} s  ratio {st / co:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
