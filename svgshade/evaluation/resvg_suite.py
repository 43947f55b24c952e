"""resvg's test suite, one test at a time, with the project's pass criterion (issue 15).

Shared by ``tools/resvg_suite.py`` (the whole suite, per-category counts, diff PNGs) and the
tests that hold single suite files to it: a test is rendered at its reference PNG's size, both
images are composited over white, and it passes when at most 0.1 % of its pixels differ by more
than 32/255 in some channel. A refusal (``SvgshadeError``) fails; the worker process lets the
tool count any other exception, a dead worker or a timeout as a crash and go on.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
import warnings
from pathlib import Path
from typing import Any

import numpy as np

THRESHOLD = 32.0 / 255.0  # a pixel differs when some channel is off by more than this
MAX_BAD_FRACTION = 0.001  # a test passes with at most 0.1 % differing pixels


def over_white(rgba: np.ndarray) -> np.ndarray:
    """Straight RGBA [H, W, 4] in [0, 1] → RGB over an opaque white background."""
    a = rgba[..., 3:4]
    return rgba[..., :3] * a + (1.0 - a)


def compare(ref_rgba: np.ndarray, ours_rgba: np.ndarray) -> tuple[float, np.ndarray]:
    """(fraction of differing pixels, boolean mask of them), both over white."""
    bad = (np.abs(over_white(ref_rgba) - over_white(ours_rgba)) > THRESHOLD).any(axis=-1)
    return float(bad.mean()), bad


def _diff_png(path: Path, ref_rgba: np.ndarray, ours_rgba: np.ndarray | None, bad: np.ndarray | None) -> None:
    from PIL import Image

    h, w = ref_rgba.shape[:2]
    ref = over_white(ref_rgba)
    ours = over_white(ours_rgba) if ours_rgba is not None else np.full_like(ref, 0.5)
    mask = np.ones_like(ref)
    if bad is not None:
        mask = 0.85 * ref + 0.15
        mask[bad] = (1.0, 0.0, 0.0)
    gap = np.full((h, 4, 3), 0.6)
    img = np.concatenate([ref, gap, ours, gap, mask], axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    Image.fromarray(np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)).save(tmp)
    tmp.replace(path)


def _load(svg: Path, resources: Path | None) -> Any:
    import inspect

    import svgshade

    kwargs: dict[str, Any] = {}
    if resources is not None and "resources" in inspect.signature(svgshade.load_svg).parameters:
        kwargs["resources"] = resources
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = svgshade.load_svg(svg, **kwargs)
    return scene, sorted({str(c.message) for c in caught})


def run_one(svg: Path, backend: str, out_dir: Path | None, name: str,
            resources: Path | None = None) -> dict[str, Any]:
    """Load, render and judge one test (runs in the worker process)."""
    from PIL import Image

    import svgshade
    from svgshade.errors import SvgshadeError

    ref = np.asarray(Image.open(svg.with_suffix(".png")).convert("RGBA"), dtype=np.float64) / 255.0
    h, w = ref.shape[:2]
    res: dict[str, Any] = {"warnings": []}
    ours = bad = None
    try:
        scene, res["warnings"] = _load(svg, resources)
        img = svgshade.render(scene, w, h, backend=backend)
        ours = img.detach().double().cpu().numpy()
        frac, bad = compare(ref, ours)
        res["bad_fraction"] = frac
        res["status"] = "pass" if frac <= MAX_BAD_FRACTION else "fail"
    except SvgshadeError as exc:
        res["status"] = "refused"
        res["message"] = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - a crash is a result here, reported loudly
        res["status"] = "crash"
        res["message"] = f"{type(exc).__name__}: {exc}"
        res["traceback"] = traceback.format_exc(limit=8)
    if res["status"] != "pass" and out_dir is not None:
        _diff_png(out_dir / (name.replace("/", "__") + ".png"), ref, ours, bad)
    return res


def _worker(conn: Any, backend: str, out_dir: str | None, resources: str | None) -> None:
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    out = Path(out_dir) if out_dir else None
    while True:
        job = conn.recv()
        if job is None:
            return
        svg, name = job
        conn.send(run_one(Path(svg), backend, out, name, Path(resources) if resources else None))


class SuitePool:
    """One worker process at a time; replaced after a timeout or a death."""

    def __init__(self, backend: str, out_dir: Path | None, resources: Path | None) -> None:
        self.backend, self.out_dir, self.resources = backend, out_dir, resources
        self.ctx = mp.get_context("spawn")
        self.proc: Any = None
        self.conn: Any = None

    def _start(self) -> None:
        parent, child = self.ctx.Pipe()
        args = (child, self.backend, str(self.out_dir) if self.out_dir else None,
                str(self.resources) if self.resources else None)
        self.proc = self.ctx.Process(target=_worker, args=args, daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent

    def _kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.join(5)
        self.proc = self.conn = None

    def run(self, svg: Path, name: str, timeout: float) -> dict[str, Any]:
        if self.proc is None or not self.proc.is_alive():
            self._start()
        self.conn.send((str(svg), name))
        if self.conn.poll(timeout):
            try:
                return self.conn.recv()
            except EOFError:
                pass
            code = self.proc.exitcode
            self._kill()
            return {"status": "crash", "message": f"worker died (exit code {code})", "warnings": []}
        self._kill()
        return {"status": "crash", "message": f"timeout: over {timeout:g} s", "warnings": []}

    def close(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            try:
                self.conn.send(None)
                self.proc.join(5)
            except (BrokenPipeError, OSError):
                pass
        self._kill()
