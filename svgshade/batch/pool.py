"""The local pool: N long-lived worker processes, one job at a time each.

A worker keeps its process-wide state (GL context, compiled shaders, loaded models, see
:class:`~svgshade.batch.job.WorkerState`) from one job to the next. The pool watches each
worker's process: one that dies mid-job (a crash, the kernel's OOM killer, a kill) is replaced by
a fresh one and its job is retried up to ``retries`` times, then marked failed with the reason;
the other jobs go on. Workers are spawned, never forked: a forked GL context or OpenMP pool is not
safe to use.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

JobMsg = dict[str, Any]  # {"id", "options", "out_dir", "key"}
Done = Callable[[JobMsg, dict[str, Any]], None]


def _worker_main(conn: Connection, log_path: str, threads: int, concept_root: str) -> None:
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver stops us; Ctrl-C goes to it
    import torch

    torch.set_num_threads(threads)
    from .job import WorkerState, execute

    state = WorkerState(Path(concept_root))
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        print(f"--- job {msg['id']} (pid {os.getpid()})", flush=True)
        res = execute(msg["options"], msg["out_dir"], state, msg.get("key"))
        res["pid"] = os.getpid()
        conn.send(res)


def death_reason(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        why = " (out of memory?)" if -code == signal.SIGKILL else ""
        return f"worker process died: killed by {name}{why}"
    return f"worker process died: exit code {code}"


@dataclass
class _Slot:
    index: int
    proc: Any
    conn: Connection
    job: JobMsg | None = None
    since: float = 0.0


class LocalPool:
    """``workers`` spawned processes; :meth:`run` feeds them jobs and calls ``done`` per job."""

    def __init__(self, workers: int, log_dir: Path, concept_root: Path, *, threads: int | None = None,
                 retries: int = 1, status: Callable[[list[dict[str, Any]]], None] | None = None) -> None:
        self.workers = max(1, workers)
        self.log_dir = log_dir
        self.concept_root = concept_root
        self.threads = threads or max(1, (os.cpu_count() or 1) // self.workers)
        self.retries = retries
        self.status = status
        self.ctx = mp.get_context("spawn")
        self.slots: list[_Slot] = []

    def _start(self, index: int) -> _Slot:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker_main, name=f"svgshade-batch-{index}", daemon=True,
                                args=(child, str(self.log_dir / f"worker-{index}.log"), self.threads,
                                      str(self.concept_root)))
        proc.start()
        child.close()
        return _Slot(index, proc, parent)

    def _report(self) -> None:
        if self.status is not None:
            self.status([{"worker": s.index, "pid": s.proc.pid, "job": s.job["id"] if s.job else None,
                          "since": s.since} for s in self.slots])

    def run(self, jobs: list[JobMsg], done: Done) -> None:
        pending: deque[JobMsg] = deque(jobs)
        attempts: dict[str, int] = {}
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.slots = [self._start(i) for i in range(min(self.workers, len(jobs)))]
        try:
            while pending or any(s.job is not None for s in self.slots):
                for i, s in enumerate(self.slots):
                    if s.job is None and pending:
                        if not s.proc.is_alive():  # died between jobs: its next job is not to blame
                            s.conn.close()
                            s = self.slots[i] = self._start(s.index)
                        s.job, s.since = pending.popleft(), time.time()
                        attempts[s.job["id"]] = attempts.get(s.job["id"], 0) + 1
                        try:
                            s.conn.send(s.job)
                        except OSError:
                            pass  # it died just now: its sentinel says so below
                        self._report()
                busy = [s for s in self.slots if s.job is not None]
                ready = wait([s.conn for s in busy] + [s.proc.sentinel for s in busy])
                for s in busy:
                    if s.conn not in ready and s.proc.sentinel not in ready:
                        continue
                    res = None
                    try:
                        if s.conn.poll():
                            res = s.conn.recv()
                    except (EOFError, OSError):
                        res = None
                    job = s.job
                    assert job is not None
                    if res is not None:
                        res["attempts"] = attempts[job["id"]]
                        s.job = None
                        done(job, res)
                        continue
                    s.proc.join(5)
                    reason = death_reason(s.proc.exitcode)
                    s.conn.close()
                    new = self._start(s.index)
                    self.slots[s.index] = new
                    if attempts[job["id"]] <= self.retries:
                        pending.appendleft(job)  # resumes from its checkpoint on the new worker
                    else:
                        done(job, {"status": "failed", "reason": reason, "seconds": time.time() - s.since,
                                   "attempts": attempts[job["id"]]})
                    self._report()
        finally:
            self.close()

    def close(self) -> None:
        for s in self.slots:
            try:
                s.conn.send(None)
            except (OSError, ValueError):
                pass
        deadline = time.time() + 10
        for s in self.slots:
            s.proc.join(max(0.1, deadline - time.time()))
            if s.proc.is_alive():
                s.proc.kill()
                s.proc.join(5)
        self.slots = []
