"""The same jobs on a Ray cluster: long-lived actors, inputs and results shipped by value.

Each actor is one worker (:class:`~svgshade.batch.job.WorkerState` kept across jobs). A job's
exemplar and target travel with the task, so the nodes need not share a filesystem; model
folders (``sd-model``, ``clip-model``, ...) must exist at the same path on every node. The job
runs in a node-local scratch folder and its files come back into ``OUTDIR/<id>/`` (report.json
last, so that a half-copied job is never taken for a finished one). A killed actor is restarted by
Ray and the job retried (``max_task_retries``); on the same node it resumes from the scratch
folder's checkpoint. Prompt-mode jobs ask for a GPU (stage 1 is diffusion) where the cluster has
one; target-mode jobs ask for CPUs only (the rasterizer runs on llvmpipe or any GL 4.3 device).
The svgshade package itself is shipped to the cluster (``runtime_env`` ``py_modules``), so the
nodes run the driver's code.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..fileio import atomic_write_bytes, atomic_write_text

INPUTS = ("exemplar", "target")
RAY_MISSING = 'Ray is not installed: pip install "svgshade[ray]" (or pip install ray)'


def batch_token(outdir: str | os.PathLike[str]) -> str:
    """The name of a batch's scratch folders: a digest of OUTDIR, so a rerun finds its checkpoints."""
    return hashlib.sha256(str(Path(outdir).resolve()).encode()).hexdigest()[:16]


def scratch_dir(token: str) -> Path:
    """Where a node keeps the work folders of the batch ``token``."""
    return Path(tempfile.gettempdir()) / f"svgshade-batch-{token}"


class BatchWorker:
    """The actor (wrapped by ``ray.remote`` at run time, so this module imports without Ray)."""

    def __init__(self, threads: int, token: str) -> None:
        import torch

        from .job import WorkerState

        torch.set_num_threads(threads)
        self.scratch = scratch_dir(token)
        self.scratch.mkdir(parents=True, exist_ok=True)
        self.state = WorkerState(self.scratch / "_concepts")

    def pid(self) -> int:
        return os.getpid()

    def forget(self, job_id: str) -> None:
        """Drop a job's scratch folders once its files are safely in OUTDIR."""
        import shutil

        for name in (job_id, f"{job_id}.inputs"):
            shutil.rmtree(self.scratch / name, ignore_errors=True)

    def run(self, job: dict[str, Any], inputs: dict[str, tuple[str, bytes]]) -> dict[str, Any]:
        from .job import execute

        options = dict(job["options"])
        in_dir = self.scratch / f"{job['id']}.inputs"
        in_dir.mkdir(exist_ok=True)
        tries = in_dir / "attempts"  # survives a killed actor: Ray's retries are counted here
        attempts = (int(tries.read_text()) if tries.is_file() else 0) + 1
        atomic_write_text(tries, str(attempts))
        for name, (base, data) in inputs.items():
            dest = in_dir / f"{name}-{base}"
            atomic_write_bytes(dest, data)
            options[name] = str(dest)
        out = self.scratch / job["id"]
        res = execute(options, out, self.state, job["key"])
        tries.unlink()
        for name in inputs:  # say the user's path, not the scratch copy's
            res["reason"] = res.get("reason", "").replace(options[name], job["options"][name])
        res["pid"] = os.getpid()
        res["attempts"] = attempts
        res["files"] = ({f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}
                        if out.is_dir() else {})
        return res


def _ship_back(out_dir: Path, files: dict[str, bytes]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    order = sorted(files, key=lambda n: (n == "report.json", n != ".svgshade-work", n))
    for name in order:
        if "/" in name or name.startswith(".") and name != ".svgshade-work":
            continue
        atomic_write_bytes(out_dir / name, files[name])


class RayPool:
    """``workers`` actors on the cluster at ``address``; :meth:`run` as :class:`LocalPool`'s."""

    def __init__(self, address: str, workers: int, *, retries: int = 1, threads: int | None = None,
                 status: Callable[[list[dict[str, Any]]], None] | None = None) -> None:
        try:
            import ray
        except ImportError as exc:
            raise InputError(RAY_MISSING) from exc
        self.ray = ray
        self.address = address
        self.workers = max(1, workers)
        self.retries = retries
        self.threads = threads or 1
        self.status = status

    def _connect(self) -> None:
        import svgshade

        if self.ray.is_initialized():
            return
        pkg = str(Path(svgshade.__file__).parent)
        try:
            self.ray.init(address=self.address, log_to_driver=False, logging_level="ERROR",
                          runtime_env={"py_modules": [pkg], "excludes": ["__pycache__", "*.pyc"]})
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise InputError(f"cannot reach the Ray cluster at {self.address}: {exc}") from exc

    def run(self, jobs: list[dict[str, Any]], done: Callable[[dict[str, Any], dict[str, Any]], None]) -> None:
        ray = self.ray
        self._connect()
        # scratch folders are named after OUTDIR, so that a rerun on the same node finds its checkpoints
        token = batch_token(Path(jobs[0]["out_dir"]).parent)
        has_gpu = ray.cluster_resources().get("GPU", 0) > 0
        remote = ray.remote(BatchWorker)
        queues: dict[bool, deque[dict[str, Any]]] = {False: deque(), True: deque()}
        for j in jobs:
            gpu = has_gpu and j.get("mode") == "prompt" and j["options"].get("device") != "cpu"
            queues[gpu].append(j)
        actors: list[dict[str, Any]] = []
        for gpu, q in queues.items():
            for _ in range(min(self.workers, len(q))):
                a = remote.options(num_cpus=self.threads, num_gpus=1 if gpu else 0, max_restarts=-1,
                                   max_task_retries=self.retries, name=None).remote(self.threads, token)
                actors.append({"actor": a, "gpu": gpu, "index": len(actors), "job": None, "ref": None,
                               "pid": None, "pid_ref": a.pid.remote()})
        t_start: dict[str, float] = {}
        try:
            while any(queues.values()) or any(a["job"] for a in actors):
                for a in actors:
                    q = queues[a["gpu"]]
                    if a["job"] is None and q:
                        job = q.popleft()
                        inputs = {n: (Path(job["options"][n]).name, Path(job["options"][n]).read_bytes())
                                  for n in INPUTS if job["options"].get(n)}
                        a["job"], a["ref"] = job, a["actor"].run.remote(job, inputs)
                        t_start[job["id"]] = time.time()
                self._report(actors, t_start)
                refs = [a["ref"] for a in actors if a["job"] is not None]
                ready, _ = ray.wait(refs, num_returns=1, timeout=2.0)
                for a in actors:
                    if a["ref"] is None or a["ref"] not in ready:
                        continue
                    job, a["job"], ref, a["ref"] = a["job"], None, a["ref"], None
                    try:
                        res = ray.get(ref)
                    except ray.exceptions.RayActorError as exc:
                        res = {"status": "failed", "reason": f"worker process died: {type(exc).__name__} "
                               f"(retried {self.retries} times)", "seconds": time.time() - t_start[job["id"]]}
                        a["pid_ref"] = a["actor"].pid.remote()
                    except ray.exceptions.RayError as exc:
                        res = {"status": "failed", "reason": f"{type(exc).__name__}: "
                               f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"[:300],
                               "seconds": time.time() - t_start[job["id"]]}
                    files = res.pop("files", None)
                    if files:
                        _ship_back(Path(job["out_dir"]), files)
                    if res["status"] == "ok":
                        a["actor"].forget.remote(job["id"])
                    done(job, res)
        finally:
            if actors:  # let the last forget() calls run before the actors go
                ray.wait([a["actor"].pid.remote() for a in actors], num_returns=len(actors), timeout=10)
            for a in actors:
                try:
                    ray.kill(a["actor"], no_restart=True)
                except Exception:  # noqa: BLE001 - already gone
                    pass
            ray.shutdown()

    def _report(self, actors: list[dict[str, Any]], t_start: dict[str, float]) -> None:
        for a in actors:
            if a["pid_ref"] is not None:
                ready, _ = self.ray.wait([a["pid_ref"]], timeout=0)
                if ready:
                    try:
                        a["pid"] = self.ray.get(a["pid_ref"])
                    except self.ray.exceptions.RayError:
                        a["pid"] = None
                    a["pid_ref"] = None
        if self.status is not None:
            self.status([{"worker": a["index"], "pid": a["pid"], "job": a["job"]["id"] if a["job"] else None,
                          "since": t_start.get(a["job"]["id"]) if a["job"] else None, "gpu": a["gpu"]}
                         for a in actors])
