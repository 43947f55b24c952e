"""One manifest row -> one customize call: the only module that knows customize's options.

A row's options are checked by the ``customize`` subcommand's own argparse parser (so a batch
accepts exactly what ``svgshade customize`` accepts, with the same types and choices), then by the
same pre-checks ``svgshade customize`` makes before any work. :func:`run_job` is the translation to
:func:`svgshade.pipeline.customize`; when the pipeline's options become a typed configuration,
this file is the one to change.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError, SvgshadeError

# customize options the batch sets itself: a row may not name them.
RESERVED = ("output", "work", "quiet", "help")
# Options of the concept fine-tuning that ``customize`` does not expose (it always uses the
# FinetuneConfig defaults); a row may name them to fine-tune shorter or smaller.
BATCH_OPTIONS: dict[str, type] = {"finetune-steps": int, "finetune-size": int}
TRUE = ("1", "true", "yes", "on")
FALSE = ("0", "false", "no", "off", "")


class _RowParserError(InputError):
    pass


def _raise(message: str) -> None:
    raise _RowParserError(message)


@functools.lru_cache(maxsize=1)
def customize_parser() -> argparse.ArgumentParser:
    """The ``customize`` subcommand's parser, its errors turned into :class:`InputError`."""
    from .. import pipeline_cli

    top = argparse.ArgumentParser(prog="svgshade", add_help=False)
    sub = top.add_subparsers(dest="command")
    pipeline_cli.register(sub)
    parser: argparse.ArgumentParser = sub.choices["customize"]
    parser.error = _raise  # type: ignore[method-assign]
    return parser


@functools.lru_cache(maxsize=1)
def option_table() -> dict[str, argparse.Action]:
    """Long option name without dashes (``dino-model``) -> its argparse action."""
    table = {}
    for action in customize_parser()._actions:
        for s in action.option_strings:
            if s.startswith("--"):
                table[s[2:]] = action
    return table


def path_options() -> tuple[str, ...]:
    """Options whose values are paths (resolved against the manifest's folder)."""
    return ("exemplar",) + tuple(n for n, a in option_table().items() if a.type is Path)


def normalize_name(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def to_argv(options: dict[str, Any]) -> tuple[list[str], dict[str, Any]]:
    """customize's argv for ``options`` (exemplar included), and the batch-only options."""
    table = option_table()
    argv: list[str] = []
    extra: dict[str, Any] = {}
    for raw, value in options.items():
        name = normalize_name(raw)
        if name in ("exemplar", "id"):
            continue
        if name in BATCH_OPTIONS:
            try:
                extra[name] = BATCH_OPTIONS[name](value)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{raw}: not a valid {BATCH_OPTIONS[name].__name__}: {value!r}") from exc
            continue
        if name in RESERVED:
            raise InputError(f"option {raw!r} is set by the batch itself (OUTDIR/<id>/)")
        action = table.get(name)
        if action is None:
            raise InputError(f"unknown option {raw!r} (not a `svgshade customize` option)")
        flag = f"--{name}"
        if action.nargs == 0:  # store_true
            text = str(value).strip().lower()
            if text in TRUE:
                argv.append(flag)
            elif text not in FALSE:
                raise InputError(f"{raw} is a switch: true or false, got {value!r}")
            continue
        if value is None or (isinstance(value, str) and value == ""):
            continue
        argv += [flag, str(value)]
    exemplar = options.get("exemplar")
    if exemplar in (None, ""):
        raise InputError("no exemplar")
    return [str(exemplar), *argv], extra


def parse_options(options: dict[str, Any], out_dir: str | os.PathLike[str]) -> argparse.Namespace:
    """The Namespace ``svgshade customize`` would get for this row, checked as customize checks it."""
    argv, extra = to_argv(options)
    out = Path(out_dir)
    fixed = ["-o", str(out / "result.svg"), "--work", str(out), "--quiet"]
    args = customize_parser().parse_args(argv + fixed)
    args.batch = extra
    check(args)
    return args


def check(args: argparse.Namespace) -> None:
    """The checks ``svgshade customize`` makes before any work, and that the inputs exist."""
    from ..optimize.losses import parse_loss_spec

    if args.iterations < 0:
        raise InputError("iterations must be >= 0")
    if args.size < 16 or args.size > 4096:
        raise InputError("size must be between 16 and 4096")
    if args.features == "dino" and args.dino_model is None:
        raise InputError("features dino needs dino-model DIR")
    if "clip" in parse_loss_spec(args.loss) and args.clip_model is None:
        raise InputError("loss clip needs clip-model PATH")
    if args.prompt is not None and args.sd_model is None and args.concept is None:
        raise InputError("prompt needs sd-model DIR (or concept DIR)")
    if args.prompt is not None and not args.prompt.strip():
        raise InputError("the prompt is empty")
    lambda_ramp(args)
    for name in ("finetune-steps", "finetune-size"):
        if name in args.batch and args.batch[name] < 1:
            raise InputError(f"{name} must be >= 1")
    if "finetune-size" in args.batch and args.batch["finetune-size"] % 8:
        raise InputError("finetune-size must be a multiple of 8")
    for label, p in (("exemplar", args.exemplar), ("target", args.target)):
        if p is not None and not Path(p).is_file():
            raise InputError(f"{label} {p} does not exist")
    for name in ("dino_model", "clip_model", "sd_model", "concept"):
        p = getattr(args, name)
        if p is not None and not Path(p).exists():
            raise InputError(f"{name.replace('_', '-')} {p} does not exist")


def lambda_ramp(args: argparse.Namespace) -> dict[str, Any]:
    opt: dict[str, Any] = {"procrustes_reduction": args.procrustes}
    if args.lam:
        try:
            a, b = (float(v) for v in args.lam.split(","))
        except ValueError as exc:
            raise InputError(f"lambda takes START,END, got {args.lam!r}") from exc
        opt.update(lambda_start=a, lambda_end=b)
    return opt


def file_sha(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def job_key(args: argparse.Namespace) -> str:
    """A digest of everything the job's result depends on: inputs by content, options by value."""
    from .. import __version__
    from ..concept.pipeline import _path_identity

    skip = {"output", "work", "quiet", "func", "exemplar", "target", "batch"}
    opts = {k: v for k, v in vars(args).items() if k not in skip}
    for name in ("dino_model", "clip_model", "sd_model", "concept"):
        opts[name] = _path_identity(opts.get(name))
    data = {"version": __version__, "options": opts, "batch": args.batch,
            "exemplar": file_sha(args.exemplar),
            "target": file_sha(args.target) if args.target is not None else None}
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

    def concept(self, args: argparse.Namespace, exemplar: Any) -> tuple[Path, bool]:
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

        cfg = replace(FinetuneConfig(), seed=args.seed, progress=False)
        if "finetune-steps" in args.batch:
            cfg = replace(cfg, steps=args.batch["finetune-steps"])
        if "finetune-size" in args.batch:
            cfg = replace(cfg, image_size=args.batch["finetune-size"])
        cfg.validate()
        device = pick_device(args.device)
        cfg_d = {k: v for k, v in asdict(cfg).items() if k != "progress"}
        key = hashlib.sha256(json.dumps(
            [file_sha(args.exemplar), model_identity(args.sd_model), cfg_d, device],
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
                finetune(render_exemplar(exemplar, cfg.image_size), args.sd_model, tmp, cfg, device=device)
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
    import numpy as np

    from ..optimize.optimizer import save_png
    from ..pipeline import check_work_folder, customize, prepare_work_folder, write_json
    from ..pipeline_cli import load_exemplar, load_target_image

    t0 = time.perf_counter()
    args = parse_options(options, out_dir)
    key = key or job_key(args)
    check_work_folder(out_dir)
    exemplar = load_exemplar(args.exemplar)
    work = prepare_work_folder(out_dir)
    concept: dict[str, Any] = {}
    if args.prompt is not None:
        from ..concept.pipeline import prompt_to_image

        concept_dir = args.concept
        if concept_dir is None:
            concept_dir, reused = state.concept(args, exemplar)
            concept = {"folder": str(concept_dir), "reused": reused}
        target = prompt_to_image(
            exemplar, args.prompt, sd_model=args.sd_model, clip_model=args.clip_model, samples=args.samples,
            steps=args.steps, concept=concept_dir, work=work / "concept", seed=args.seed,
            negative_prompt=args.negative_prompt, device=args.device, progress=False)
        save_png(work / "target.png", np.asarray(target, dtype=np.float32))
    else:
        target = load_target_image(args.target)
    res = customize(
        exemplar, target, work=work, iterations=args.iterations, size=args.size, features=args.features,
        dino_model=args.dino_model, loss=args.loss, clip=state.clip(args.clip_model), backend=args.backend,
        seed=args.seed, checkpoint_every=args.checkpoint_every, resume=not args.no_resume,
        snapshot_every=args.snapshots, gif=args.gif, progress=False, prompt=args.prompt,
        optimize_options=lambda_ramp(args), reclaim=args.reclaim,
    )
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
