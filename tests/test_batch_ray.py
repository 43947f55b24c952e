"""`svgshade batch --ray` on a real local Ray cluster that the test starts (no mock): the jobs run
on long-lived actors, results come back into OUTDIR, and an actor killed mid-job is restarted and
its job retried and resumed, with nothing lost."""

from __future__ import annotations

import csv
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

import svgshade  # noqa: E402
from svgshade.batch.ray_runner import batch_token, scratch_dir  # noqa: E402

DATA = Path(svgshade.__file__).parent / "data"
SLOW = 200  # iterations of the job that is killed mid-way
REPO = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory):
    """A one-node Ray cluster (2 CPUs) in its own process group, stopped by killing that group
    (``ray stop`` would stop every Ray cluster of this machine)."""
    root = tmp_path_factory.mktemp("ray")
    port = _free_port()
    env = dict(os.environ, RAY_AUTH_TOKEN=secrets.token_hex(16), OMP_NUM_THREADS="1",
               RAY_USAGE_STATS_ENABLED="0")
    ray_bin = Path(sys.executable).parent / "ray"
    proc = subprocess.Popen(
        [str(ray_bin), "start", "--head", "--block", f"--port={port}", "--num-cpus=2", "--num-gpus=0",
         "--include-dashboard=false", f"--temp-dir={root / 'tmp'}", "--disable-usage-stats"],
        env=env, stdout=open(root / "ray.log", "wb"), stderr=subprocess.STDOUT, start_new_session=True)
    try:
        t0 = time.time()
        while time.time() - t0 < 120:
            if proc.poll() is not None:
                pytest.fail(f"ray start exited: {(root / 'ray.log').read_text()[-2000:]}")
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.5)
        else:
            pytest.fail("the Ray head did not come up in 120 s")
        yield {"address": f"127.0.0.1:{port}", "env": env}
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            time.sleep(3)
        proc.wait(10)


def make_inputs(folder: Path) -> None:
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ex.svg").write_bytes((DATA / "exemplar.svg").read_bytes())
    img = svgshade.render(svgshade.load_svg(DATA / "target.svg"), 48, 48, background="white")
    Image.fromarray((img[..., :3].detach().numpy() * 255 + 0.5).astype(np.uint8)).save(folder / "t.png")


@pytest.mark.slow
def test_ray_actor_killed_mid_job_is_retried_and_nothing_is_lost(tmp_path: Path, cluster, glr) -> None:
    make_inputs(tmp_path / "in")
    m = tmp_path / "jobs.jsonl"
    # long enough that the poll below sees a checkpoint before the job ends, on a fast machine too
    # (at 30 iterations it ended first about one run in five, and the kill never happened)
    rows = [{"id": "slow", "exemplar": "in/ex.svg", "target": "in/t.png", "iterations": SLOW, "size": 32,
             "checkpoint_every": 2},
            {"id": "quick", "exemplar": "in/ex.svg", "target": "in/t.png", "iterations": 2, "size": 32,
             "seed": 5}]
    m.write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "out"
    env = dict(cluster["env"], PYTHONPATH=str(REPO))
    driver = subprocess.Popen(
        [sys.executable, "-m", "svgshade", "batch", str(m), "-o", str(out), "--workers", "2",
         "--ray", cluster["address"], "--quiet"],
        env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    scratch = scratch_dir(batch_token(out)) / "slow"
    killed = None
    t0 = time.time()
    while driver.poll() is None and time.time() - t0 < 300 and killed is None:
        try:
            st = json.loads((out / ".batch" / "status.json").read_text())
        except (OSError, ValueError):
            st = {"workers": []}
        w = [x for x in st["workers"] if x["job"] == "slow" and x["pid"]]
        if w and (scratch / "checkpoint.pt").is_file():
            os.kill(w[0]["pid"], signal.SIGKILL)  # the actor's process, mid-job
            killed = w[0]["pid"]
        time.sleep(0.05)
    text, _ = driver.communicate(timeout=300)
    assert killed is not None, text
    assert driver.returncode == 0, text
    with open(out / "summary.csv", newline="") as f:
        s = {r["id"]: r for r in csv.DictReader(f)}
    assert {k: v["status"] for k, v in s.items()} == {"slow": "ok", "quick": "ok"}
    assert s["slow"]["attempts"] == "2" and s["quick"]["attempts"] == "1"
    rep = json.loads((out / "slow" / "report.json").read_text())
    assert rep["resumed_from"] and 0 < rep["resumed_from"] < SLOW and len(rep["loss"]["curve"]) == SLOW
    assert rep["batch"]["pid"] != killed
    assert not scratch.exists()  # the node's scratch copy is dropped once the files are in OUTDIR
    for k in s:  # results came back into OUTDIR: the files, and a result that is the job's own
        for f in ("result.svg", "report.json", "contact.png"):
            assert (out / k / f).is_file()
    assert json.loads((out / "quick" / "report.json").read_text())["config"]["seed"] == 5
    # a rerun against the cluster does no work
    again = subprocess.run(
        [sys.executable, "-m", "svgshade", "batch", str(m), "-o", str(out), "--ray", cluster["address"],
         "--quiet"], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "0 done, 2 skipped" in again.stdout, again.stdout + again.stderr
