"""The batch driver: check the manifest, skip finished jobs, run the rest, write the summary.

OUTDIR layout::

    .svgshade-batch          marker: this folder is a batch output folder
    <id>/                    the job's customize work folder: result.svg, report.json, contact.png,
                             initial.svg, checkpoint.pt (resume), aligned.pt, target.png (prompt mode)
    _concepts/<key>/         fine-tuned concepts, one per exemplar content + fine-tuning options
    _gallery/                copies of exemplars and targets for index.html
    .batch/                  worker logs, status.json (which worker runs which job, its pid)
    summary.csv, index.html  one row per job

A job is skipped when its report.json carries the same job key (inputs by content, options by
value); a job that was stopped resumes from its work folder's checkpoint.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..fileio import atomic_write_json, atomic_write_text
from .manifest import Row, RowError, read_manifest

MARKER = ".svgshade-batch"
SUMMARY_FIELDS = (
    "id", "line", "mode", "status", "reason", "seconds", "attempts", "resumed_from",
    "sim_s", "smoothness", "sim_cus", "sim_clip", "paths_exemplar", "paths_result", "reused_paths",
    "traced_paths", "exemplar", "target", "prompt", "result", "report", "contact",
)


@dataclass
class BatchResult:
    outdir: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    errors: list[RowError] = field(default_factory=list)

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.records)

    @property
    def ok(self) -> bool:
        return all(r["status"] in ("ok", "skipped") for r in self.records)


def prepare_outdir(outdir: Path) -> Path:
    """Create OUTDIR, or reuse one this command made; refuse any other non-empty folder."""
    if outdir.exists() and not outdir.is_dir():
        raise InputError(f"output folder {outdir} exists and is not a folder")
    if outdir.is_dir() and any(outdir.iterdir()) and not (outdir / MARKER).exists():
        raise InputError(f"output folder {outdir} already holds other files; name an empty or new folder")
    outdir.mkdir(parents=True, exist_ok=True)
    if not (outdir / MARKER).exists():
        atomic_write_text(outdir / MARKER, "svgshade batch output folder\n")
    (outdir / ".batch").mkdir(exist_ok=True)
    return outdir


def read_report(folder: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((folder / "report.json").read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else None
    except (OSError, ValueError):
        return None


def finished(folder: Path, key: str) -> dict[str, Any] | None:
    """The report of a finished job with this key, else None."""
    rep = read_report(folder)
    if rep is None or (rep.get("batch") or {}).get("key") != key:
        return None
    if not all((folder / f).is_file() for f in ("result.svg", "contact.png")):
        return None
    return rep


def _record(row: Row, outdir: Path) -> dict[str, Any]:
    rec = {"id": row.id, "line": row.line, "mode": row.mode, "status": "pending", "reason": "",
           "exemplar": row.options.get("exemplar", ""), "target": row.options.get("target", ""),
           "prompt": row.options.get("prompt", "")}
    if row.mode == "prompt":
        rec["target"] = str(outdir / row.id / "target.png")
    return rec


def _from_report(rec: dict[str, Any], folder: Path) -> None:
    rep = read_report(folder) or {}
    m = rep.get("metrics") or {}
    for k in ("sim_s", "smoothness", "sim_cus", "sim_clip"):
        rec[k] = m.get(k)
    paths = rep.get("paths") or {}
    rec["paths_exemplar"], rec["paths_result"] = paths.get("exemplar"), paths.get("result")
    al = rep.get("alignment") or {}
    rec["reused_paths"] = len(al.get("matches") or []) if isinstance(al, dict) else None
    rec["traced_paths"] = len(al.get("traced") or []) if isinstance(al, dict) else None
    rec["resumed_from"] = rep.get("resumed_from")
    if rec.get("seconds") in (None, ""):
        rec["seconds"] = (rep.get("batch") or {}).get("seconds")
    for name in ("result", "report", "contact"):
        f = folder / f"{name}.{'svg' if name == 'result' else 'json' if name == 'report' else 'png'}"
        rec[name] = str(f) if f.is_file() else ""


def write_summary(outdir: Path, records: list[dict[str, Any]]) -> Path:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow({k: ("" if r.get(k) is None else (f"{r[k]:.4f}" if isinstance(r.get(k), float) else r[k]))
                    for k in SUMMARY_FIELDS})
    return atomic_write_text(outdir / "summary.csv", buf.getvalue())


class _Progress:
    """A progress bar over jobs (tqdm: rate and ETA), or nothing."""

    def __init__(self, total: int, enabled: bool, skipped: int) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, unit="job", desc="batch", disable=not enabled, file=sys.stderr,
                        dynamic_ncols=True, smoothing=0.1)
        self.failed = 0
        self.skipped = skipped

    def done(self, rec: dict[str, Any]) -> None:
        if rec["status"] == "failed":
            self.failed += 1
            self.bar.write(f"svgshade batch: {rec['id']} (line {rec['line']}) failed: {rec['reason']}",
                           file=sys.stderr)
        self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_batch(manifest: str | os.PathLike[str], outdir: str | os.PathLike[str], *, workers: int = 1,
              ray_address: str | None = None, retries: int = 1, progress: bool = True,
              threads: int | None = None, gallery: bool = True,
              log: Callable[[str], None] | None = None) -> BatchResult:
    """Run every good row of ``manifest`` into ``outdir`` (see the module docstring).

    ``workers`` 0 runs the jobs in this process, one after the other. ``ray_address`` runs them
    on long-lived Ray actors instead (:mod:`svgshade.batch.ray_runner`). ``retries``: how many
    times a job whose worker died is run again (a job that raises is not retried). ``log`` gets one
    line per bad row, before anything runs.
    """
    if ray_address is not None:
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            from .ray_runner import RAY_MISSING

            raise InputError(RAY_MISSING) from exc
    rows, errors = read_manifest(manifest)
    for e in errors:  # before anything runs
        if log is not None:
            log(f"bad row: {e}")
    out = prepare_outdir(Path(outdir))
    res = BatchResult(out, errors=errors)
    records: dict[str, dict[str, Any]] = {}
    todo: list[dict[str, Any]] = []
    for row in rows:
        rec = records[row.id] = _record(row, out)
        if finished(out / row.id, row.key) is not None:
            rec.update(status="skipped", reason="finished earlier (report matches the job)")
        else:
            todo.append({"id": row.id, "options": row.options, "out_dir": str(out / row.id), "key": row.key,
                         "mode": row.mode, "line": row.line})
    bar = _Progress(len(todo), progress, len(rows) - len(todo))
    status_file = out / ".batch" / "status.json"

    def status(workers_state: list[dict[str, Any]]) -> None:
        atomic_write_json(status_file, {"pid": os.getpid(), "time": time.time(), "workers": workers_state})

    def done(job: dict[str, Any], result: dict[str, Any]) -> None:
        rec = records[job["id"]]
        rec.update(status=result["status"], reason=result.get("reason", ""), seconds=result.get("seconds"),
                   attempts=result.get("attempts", 1))
        bar.done(rec)

    try:
        if todo:
            if ray_address is not None:
                from .ray_runner import RayPool

                RayPool(ray_address, workers, retries=retries, threads=threads, status=status).run(todo, done)
            elif workers <= 0:
                from .job import WorkerState, execute

                state = WorkerState(out / "_concepts")
                for job in todo:
                    status([{"worker": 0, "pid": os.getpid(), "job": job["id"], "since": time.time()}])
                    done(job, execute(job["options"], job["out_dir"], state, job["key"]))
            else:
                from .pool import LocalPool

                LocalPool(workers, out / ".batch", out / "_concepts", threads=threads, retries=retries,
                          status=status).run(todo, done)
    finally:
        bar.close()
        for row in rows:
            rec = records[row.id]
            if rec["status"] == "pending":
                rec.update(status="failed", reason="not run (the batch was stopped)")
            if rec["status"] in ("ok", "skipped"):  # a failed job's folder may hold an older report
                _from_report(rec, out / row.id)
        res.records = [records[r.id] for r in rows] + [
            {"id": e.id or "", "line": e.line, "status": "invalid", "reason": e.reason} for e in errors]
        res.records.sort(key=lambda r: r["line"])
        write_summary(out, res.records)
        if gallery:
            from .gallery import write_gallery

            write_gallery(out, res.records)
    return res
