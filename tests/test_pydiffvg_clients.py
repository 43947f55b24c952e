"""diffvg's own example scripts, unmodified, through ``python -m svgshade.pydiffvg`` in a scratch folder.

Each must exit 0 (they end by calling ffmpeg on their frames), print one loss per iteration, start
at the loss diffvg's CPU build printed (``reference.tsv``) and fall at least as far as it did there.
Each script runs in its own subprocess (the runner's own process, as a user would run it).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
APPS = (REPO / ".." / "shared" / "clients" / "diffvg-apps").resolve()
# single_path jitters its points with unseeded torch noise, and diffvg keeps a line's one point where
# svgshade's parser gives the line three cubic points (all jittered): its first loss is a draw
FIRST_LOSS_RTOL = {"single_path": 0.3}


def _reference() -> dict[str, tuple[float, float, float, int]]:
    out = {}
    for line in (APPS / "reference.tsv").read_text().splitlines():
        if line.startswith("#") or line.startswith("script") or not line.strip():
            continue
        name, _rc, first, last, secs, iters = line.split("\t")
        out[name] = (float(first), float(last), float(secs), int(iters))
    return out


SCRIPTS = sorted(_reference()) if (APPS / "reference.tsv").is_file() else []


@pytest.fixture(scope="module")
def apps() -> Path:
    if not SCRIPTS:
        pytest.skip("../shared/clients/diffvg-apps is not present")
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed (the scripts call it at the end; .ci/run installs it)")
    return APPS


@pytest.mark.parametrize("name", SCRIPTS or ["none"])
def test_client_script_runs_unmodified_and_its_loss_falls_as_with_diffvg(apps, tmp_path, name):
    first_ref, last_ref, secs_ref, iters = _reference()[name]
    shutil.copy(apps / f"{name}.py", tmp_path)
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    t = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "svgshade.pydiffvg", f"{name}.py"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    secs = time.perf_counter() - t
    assert proc.returncode == 0, proc.stderr[-2000:]
    losses = [float(v) for v in re.findall(r"^loss: (\S+)$", proc.stdout, re.M)]
    assert len(losses) == iters
    rtol = FIRST_LOSS_RTOL.get(name, 0.05)
    assert abs(losses[0] / first_ref - 1) < rtol, (losses[0], first_ref)
    assert losses[-1] <= last_ref, (losses[-1], last_ref)
    assert losses[-1] < losses[0] / 20
    out = tmp_path / "results" / name
    assert (out / "final.png").is_file() and (out / "out.mp4").stat().st_size > 0
    print(
        f"{name}: loss {losses[0]:.1f} -> {losses[-1]:.3f} in {secs:.1f} s "
        f"(diffvg: {first_ref} -> {last_ref} in {secs_ref} s)"
    )
