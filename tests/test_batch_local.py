"""`svgshade batch` on the local pool: results as customize makes them, reruns that do no work,
one job's failure (a bad file, a killed worker) isolated from the others, resume from checkpoints."""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import svgshade
from svgshade.batch import run_batch
from svgshade.cli import main

DATA = Path(svgshade.__file__).parent / "data"


def make_inputs(folder: Path) -> None:
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ex.svg").write_bytes((DATA / "exemplar.svg").read_bytes())
    img = svgshade.render(svgshade.load_svg(DATA / "target.svg"), 48, 48, background="white")
    Image.fromarray((img[..., :3].detach().numpy() * 255 + 0.5).astype(np.uint8)).save(folder / "t.png")
    (folder / "bad.png").write_bytes(b"this is not an image")


def summary(outdir: Path) -> dict[str, dict[str, str]]:
    with open(outdir / "summary.csv", newline="") as f:
        return {r["id"]: r for r in csv.DictReader(f)}


def points(svg: Path) -> np.ndarray:
    return np.concatenate([p.points.detach().numpy().ravel() for p in svgshade.load_svg(svg).paths])


def test_batch_equals_customize_and_rerun_does_no_work(tmp_path: Path, glr, one_thread) -> None:
    make_inputs(tmp_path / "in")
    m = tmp_path / "jobs.csv"
    m.write_text("id,exemplar,target,iterations,size,seed\n"
                 "a,in/ex.svg,in/t.png,3,32,0\n"
                 "b,in/ex.svg,in/t.png,2,32,1\n"
                 "c,in/ex.svg,in/bad.png,3,32,0\n"
                 "d,in/ex.svg,in/t.png,x,32,0\n")
    out = tmp_path / "out"
    res = run_batch(m, out, workers=0, progress=False)
    s = summary(out)
    assert [s[k]["status"] for k in "abcd"] == ["ok", "ok", "failed", "invalid"]
    assert "cannot read target image" in s["c"]["reason"]
    assert str(tmp_path / "in" / "bad.png") in s["c"]["reason"]
    assert s["d"]["line"] == "5" and s["d"]["reason"] == "option 'iterations' takes an integer, got 'x'"
    assert not res.ok and res.count("ok") == 2
    for k in "ab":
        for f in ("result.svg", "report.json", "contact.png"):
            assert (out / k / f).is_file()
        assert s[k]["result"] == str(out / k / "result.svg") and float(s[k]["sim_s"]) > 0
    rep = json.loads((out / "a" / "report.json").read_text())
    assert rep["config"]["iterations"] == 3 and rep["config"]["size"] == 32

    # the same job through `svgshade customize`: the same SVG
    assert main(["customize", str(tmp_path / "in" / "ex.svg"), "--target", str(tmp_path / "in" / "t.png"),
                 "-o", str(tmp_path / "one.svg"), "--iterations", "3", "--size", "32", "--quiet"]) == 0
    np.testing.assert_allclose(points(out / "a" / "result.svg"), points(tmp_path / "one.svg"), atol=1e-4)
    assert not np.allclose(points(out / "a" / "result.svg"), points(out / "b" / "result.svg"), atol=1e-3)

    # a rerun does no work: finished jobs are skipped, their files untouched
    stamp = {k: (out / k / "result.svg").stat().st_mtime_ns for k in "ab"}
    run_batch(m, out, workers=0, progress=False)
    s = summary(out)
    assert s["a"]["status"] == s["b"]["status"] == "skipped" and s["c"]["status"] == "failed"
    assert {k: (out / k / "result.svg").stat().st_mtime_ns for k in "ab"} == stamp
    # changing one row's options reruns that row only
    m.write_text(m.read_text().replace("b,in/ex.svg,in/t.png,2,", "b,in/ex.svg,in/t.png,3,"))
    run_batch(m, out, workers=0, progress=False)
    s = summary(out)
    assert s["a"]["status"] == "skipped" and s["b"]["status"] == "ok"
    assert json.loads((out / "b" / "report.json").read_text())["config"]["iterations"] == 3
    assert (out / "a" / "result.svg").stat().st_mtime_ns == stamp["a"]


def _kill_when_checkpointed(out: Path, job: str, box: dict, timeout: float = 300) -> None:
    """Kill the worker that runs ``job`` once the job has written a checkpoint (mid-job)."""
    t0 = time.time()
    while time.time() - t0 < timeout and not box.get("finished"):
        try:
            st = json.loads((out / ".batch" / "status.json").read_text())
        except (OSError, ValueError):
            st = {"workers": []}
        w = [x for x in st["workers"] if x["job"] == job and x["pid"]]
        if w and (out / job / "checkpoint.pt").is_file():
            os.kill(w[0]["pid"], signal.SIGKILL)
            box["killed"] = w[0]["pid"]
            return
        time.sleep(0.05)


def _run(m: Path, out: Path, retries: int, kill: str) -> dict:
    box: dict = {}
    t = threading.Thread(target=_kill_when_checkpointed, args=(out, kill, box), daemon=True)
    t.start()
    try:
        run_batch(m, out, workers=2, threads=1, retries=retries, progress=False)
    finally:
        box["finished"] = True
        t.join()
    return box


@pytest.mark.slow
def test_pool_killed_worker_fails_its_row_only_then_resumes(tmp_path: Path, glr) -> None:
    make_inputs(tmp_path / "in")
    m = tmp_path / "jobs.csv"
    m.write_text("id,exemplar,target,iterations,size,checkpoint-every\n"
                 "slow,in/ex.svg,in/t.png,50,32,2\n"
                 "quick,in/ex.svg,in/t.png,2,32,25\n")
    out = tmp_path / "out"
    # no retries: the killed job's row is failed with the reason, the others finish
    box = _run(m, out, retries=0, kill="slow")
    assert "killed" in box
    s = summary(out)
    assert s["slow"]["status"] == "failed" and "SIGKILL" in s["slow"]["reason"]
    assert s["quick"]["status"] == "ok"
    assert (out / "slow" / "checkpoint.pt").is_file() and not (out / "slow" / "result.svg").exists()
    # with a retry: killed again mid-job, run again on a fresh worker, resumed from its checkpoint
    box = _run(m, out, retries=1, kill="slow")
    assert "killed" in box
    s = summary(out)
    assert s["quick"]["status"] == "skipped"
    assert s["slow"]["status"] == "ok" and s["slow"]["attempts"] == "2"
    rep = json.loads((out / "slow" / "report.json").read_text())
    assert rep["resumed_from"] and 0 < rep["resumed_from"] < 50 and len(rep["loss"]["curve"]) == 50
    assert rep["batch"]["pid"] != box["killed"]
