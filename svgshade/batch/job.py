"""One manifest row -> one customize call: the only module that knows how a row becomes a config.

A row's columns are the batch's own (``id``, ``exemplar``, ``target``, ``prompt``), two
fine-tuning knobs ``customize`` does not expose (``finetune-steps``, ``finetune-size``), and
any :class:`~svgshade.config.CustomizeConfig` flat option (``iterations``, ``checkpoint-every``,
``lambda``, or a stage field such as ``align.min_fit``), checked by
:meth:`CustomizeConfig.from_options` and the pre-checks ``svgshade customize`` makes, so a batch
accepts what ``customize`` accepts. :func:`run_job` hands the config to
:func:`svgshade.pipeline.customize`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import CustomizeConfig
from ..errors import InputError, SvgshadeError

# columns the batch reads itself (``prompt`` is also handed to the config)
COLUMNS = ("id", "exemplar", "target", "prompt")
# config options the batch sets itself: a row may not name them.
RESERVED = ("output", "work", "quiet", "progress", "option", "help")
# Options of the concept fine-tuning that ``customize`` does not expose (it always uses the
# FinetuneConfig defaults); a row may name them to fine-tune shorter or smaller.
BATCH_OPTIONS: dict[str, type] = {"finetune-steps": int, "finetune-size": int}
# columns whose values are paths (resolved against the manifest's folder); tests check that
# every path field of CustomizeConfig and ConceptConfig is here
PATH_OPTIONS = ("exemplar", "target", "dino-model", "clip-model", "sd-model", "concept",
                "concept.sd-model", "concept.concept")
# config fields naming model folders: the job key holds their identity, not their path
MODEL_FIELDS = (("dino_model",), ("clip_model",), ("concept", "sd_model"), ("concept", "concept"))


@dataclass
class Job:
    """A checked row: its inputs, its customize configuration and the batch-only options."""

    exemplar: Path
    target: Path | None
    config: CustomizeConfig
    extra: dict[str, int] = field(default_factory=dict)


def path_options() -> tuple[str, ...]:
    return PATH_OPTIONS


def normalize_name(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def split_options(options: dict[str, Any]) -> tuple[dict[str, Any], dict[str, int]]:
    """(the config's flat options, the batch-only options) of a row; InputError for a column
    the batch sets itself."""
    flat: dict[str, Any] = {}
    extra: dict[str, int] = {}
    for raw, value in options.items():
        name = normalize_name(raw)
        if name in ("id", "exemplar", "target"):
            continue
        if name in BATCH_OPTIONS:
            try:
                extra[name] = BATCH_OPTIONS[name](value)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{raw}: not a valid {BATCH_OPTIONS[name].__name__}: {value!r}") from exc
            continue
        if name in RESERVED:
            raise InputError(f"option {raw!r} is set by the batch itself (OUTDIR/<id>/)")
        flat[name] = value
    return flat, extra


def parse_options(options: dict[str, Any], out_dir: str | os.PathLike[str] | None = None) -> Job:
    """The checked job of one row (``options``: column -> value, paths absolute); its config's
    work folder is ``out_dir``. InputError in one line for anything ``customize`` would refuse."""
    flat, extra = split_options(options)
    exemplar = options.get("exemplar")
    if exemplar in (None, ""):
        raise InputError("no exemplar")
    target = options.get("target")
    config = CustomizeConfig.from_options(flat)
    config.work = Path(out_dir) if out_dir is not None else None
    config.progress = False
    config.validate()
    job = Job(Path(str(exemplar)), Path(str(target)) if target not in (None, "") else None, config, extra)
    check(job)
    return job


def check(job: Job) -> None:
    """The checks ``svgshade customize`` makes before any work, and that the inputs exist."""
    cfg = job.config
    cfg.validate()
    for name in ("finetune-steps", "finetune-size"):
        if name in job.extra and job.extra[name] < 1:
            raise InputError(f"{name} must be >= 1")
    if "finetune-size" in job.extra and job.extra["finetune-size"] % 8:
        raise InputError("finetune-size must be a multiple of 8")
    for label, p in (("exemplar", job.exemplar), ("target", job.target)):
        if p is not None and not p.is_file():
            raise InputError(f"{label} {p} does not exist")
    for fields in MODEL_FIELDS:
        p = _get(cfg, fields)
        if p is not None and not Path(p).exists():
            raise InputError(f"{fields[-1].replace('_', '-')} {p} does not exist")


def _get(obj: Any, fields: tuple[str, ...]) -> Any:
    for f in fields:
        obj = getattr(obj, f)
    return obj


def file_sha(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def job_key(job: Job) -> str:
    """A digest of everything the job's result depends on: inputs by content, the config by
    value (its work folder and progress switch aside), model folders by identity."""
    from .. import __version__
    from ..concept.pipeline import _path_identity
    from ..config import copy_config
    from ..workdir import jsonable

    cfg = copy_config(job.config)
    cfg.work, cfg.progress = None, False
    for fields in MODEL_FIELDS:
        holder = _get(cfg, fields[:-1])
        setattr(holder, fields[-1], _path_identity(getattr(holder, fields[-1])))
    data = {"version": __version__, "config": jsonable(dataclasses.asdict(cfg)), "batch": job.extra,
            "exemplar": file_sha(job.exemplar),
            "target": file_sha(job.target) if job.target is not None else None}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:24]


@dataclass
class WorkerState:
    """What a worker keeps across jobs. The GL context and compiled shader programs are
    process-wide already (:mod:`svgshade.raster.gl`); loaded CLIP models and fine-tuned concepts
    are kept here."""

    concept_root: Path
    clips: dict[str, Any] = field(default_factory=dict)
    jobs: int = 0
    concepts_trained: int = 0

    def clip(self, path: str | os.PathLike[str] | None) -> Any:
        if path is None:
            return None
        key = str(Path(path).resolve())
        if key not in self.clips:
            from ..models.clip import load_clip

            self.clips[key] = load_clip(path)
        return self.clips[key]

    def concept(self, job: Job, exemplar: Any) -> tuple[Path, bool]:
        """The concept for this row's exemplar, fine-tuned once per exemplar content and
        fine-tuning options (a file lock keeps two workers of one machine from training it twice).
        Returns (folder, reused)."""
        import fcntl
        import shutil
        import tempfile
        from dataclasses import asdict, replace

        from ..concept.finetune import (
            FinetuneConfig,
            finetune,
            pick_device,
            read_concept_meta,
            render_exemplar,
        )
        from ..concept.models import model_identity

        cc = job.config.concept
        cfg = replace(FinetuneConfig(), seed=job.config.seed, progress=False)
        if "finetune-steps" in job.extra:
            cfg = replace(cfg, steps=job.extra["finetune-steps"])
        if "finetune-size" in job.extra:
            cfg = replace(cfg, image_size=job.extra["finetune-size"])
        cfg.validate()
        device = pick_device(cc.device)
        cfg_d = {k: v for k, v in asdict(cfg).items() if k != "progress"}
        key = hashlib.sha256(json.dumps(
            [file_sha(job.exemplar), model_identity(cc.sd_model), cfg_d, device],
            sort_keys=True, default=str).encode()).hexdigest()[:20]
        folder = self.concept_root / key
        self.concept_root.mkdir(parents=True, exist_ok=True)
        with open(self.concept_root / f"{key}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                read_concept_meta(folder)
                return folder, True
            except Exception:  # noqa: BLE001 - absent or damaged: train it
                shutil.rmtree(folder, ignore_errors=True)
            tmp = Path(tempfile.mkdtemp(dir=self.concept_root, prefix=f".{key}."))
            try:
                finetune(render_exemplar(exemplar, cfg.image_size), cc.sd_model, tmp, cfg, device=device)
                os.replace(tmp, folder)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            self.concepts_trained += 1
            return folder, False


def run_job(options: dict[str, Any], out_dir: str | os.PathLike[str], state: WorkerState,
            key: str | None = None) -> dict[str, Any]:
    """Run one row (``options``: column -> value, paths absolute) into the work folder ``out_dir``.

    The folder ends with customize's files (result.svg, report.json, contact.png, checkpoint.pt,
    ...); report.json gains a ``batch`` section with the job key that a rerun compares.
    """
    from ..cli._common import load_exemplar
    from ..images import load_image
    from ..pipeline import customize, target_from_prompt
    from ..workdir import check_work_folder, prepare_work_folder, write_json

    t0 = time.perf_counter()
    job = parse_options(options, out_dir)
    key = key or job_key(job)
    config = job.config
    check_work_folder(out_dir)
    exemplar = load_exemplar(job.exemplar)
    target = load_image(job.target) if job.target is not None else None
    work = prepare_work_folder(out_dir)
    concept: dict[str, Any] = {}
    if config.prompt is not None:
        if config.concept.concept is None:
            folder, reused = state.concept(job, exemplar)
            config.concept.concept = folder
            concept = {"folder": str(folder), "reused": reused}
        target = target_from_prompt(exemplar, config, work)
    res = customize(exemplar, target, config, clip=state.clip(config.clip_model))
    state.jobs += 1
    seconds = time.perf_counter() - t0
    report = res.report
    report["batch"] = {"key": key, "options": {k: str(v) for k, v in options.items()}, "seconds": seconds,
                       "concept": concept, "pid": os.getpid(), "worker_jobs": state.jobs}
    write_json(work / "report.json", report)
    return {"status": "ok", "seconds": seconds, "resumed_from": report.get("resumed_from")}


def failure_reason(exc: BaseException) -> str:
    """One line that says why a job failed."""
    if isinstance(exc, MemoryError):
        return "out of memory"
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, RuntimeError) and ("out of memory" in text.lower() or "can't allocate" in text):
        return f"out of memory: {text}"[:300]
    if isinstance(exc, SvgshadeError):
        return text[:300]
    return f"{type(exc).__name__}: {text}"[:300]


def execute(options: dict[str, Any], out_dir: str | os.PathLike[str], state: WorkerState,
            key: str | None = None) -> dict[str, Any]:
    """:func:`run_job`, with any exception turned into a failed result (traceback to stderr)."""
    t0 = time.perf_counter()
    try:
        return run_job(options, out_dir, state, key)
    except Exception as exc:  # noqa: BLE001 - one job's failure must not stop the worker
        traceback.print_exc()
        return {"status": "failed", "reason": failure_reason(exc), "seconds": time.perf_counter() - t0}
