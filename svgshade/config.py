"""``customize``'s configuration as data: :class:`CustomizeConfig`, composed of the stage configs.

The run's shared settings (iterations, size, backend, seed, loss, ...) sit at the top and are
handed to every stage that takes them; each stage config holds only its own knobs:
``align`` (:class:`~svgshade.align.align.AlignOptions`, set through :func:`set_align_option`),
``optimize`` (:class:`~svgshade.optimize.optimizer.OptimizeConfig`; its copies of the shared
settings are overwritten by the top level's), ``reclaim``
(:class:`~svgshade.optimize.reclaim.ReclaimConfig`), ``repair``
(:class:`~svgshade.optimize.repair.RepairConfig`, on by default) and ``concept`` (prompt mode).

:meth:`CustomizeConfig.from_options` builds one from flat ``NAME=VALUE`` options, the names of
``svgshade customize``'s long options (``iterations``, ``checkpoint-every``, ``lambda``, ...) or a
stage field qualified by its stage (``align.min_fit``, ``optimize.lr_points``,
``reclaim.min_iou``, ``repair.at``, ``concept.steps``); values may be typed or strings (a CSV manifest's
cells). A name or value it does not know is an :class:`InputError` in one line, before any work.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .align.align import AlignOptions
from .backends import DEFAULT as DEFAULT_BACKEND
from .backends import check_backend
from .errors import InputError
from .optimize.optimizer import OptimizeConfig
from .optimize.reclaim import ReclaimConfig
from .optimize.repair import RepairConfig

FEATURES = ("weightfree", "dino")
# OptimizeConfig / AlignOptions fields that the top level sets (one value for every stage)
SHARED_OPTIMIZE = ("iterations", "size", "loss", "backend", "seed", "checkpoint_every", "snapshot_every",
                   "gif", "progress")
SHARED_ALIGN = ("size", "backend")


@dataclass
class ConceptConfig:
    """Prompt mode (stage 1): the customized image is sampled from a fine-tuned concept."""

    sd_model: Path | None = None  # local Stable Diffusion 1.5 directory
    concept: Path | None = None  # a saved concept to reuse instead of fine-tuning
    samples: int = 8
    steps: int = 50
    negative_prompt: str | None = None
    device: str | None = None  # torch device for the diffusion model


@dataclass
class CustomizeConfig:
    """Everything one ``customize`` run depends on, apart from its inputs."""

    iterations: int = 200
    size: int = 224  # working resolution (longer side) of alignment and optimization
    backend: str = DEFAULT_BACKEND
    seed: int = 0
    features: str = "weightfree"  # alignment descriptors: weightfree or dino
    dino_model: Path | None = None  # local DINO ViT-B/8 weights (features dino)
    loss: str | dict[str, float] = "pyramid"  # pyramid, clip, or weighted "pyramid:1,clip:0.5"
    clip_model: Path | None = None  # local CLIP weights (clip loss, CLIP metrics, ranking)
    prompt: str | None = None  # recorded in the report; scored by Sim_CLIP
    metrics: bool = True
    work: Path | None = None  # work folder (svgshade.workdir); None: nothing written
    checkpoint_every: int = 25  # with a work folder
    resume: bool = True  # continue from the work folder's checkpoint of the same run
    snapshot_every: int = 0
    gif: bool = False
    progress: bool = True
    align: AlignOptions = field(default_factory=AlignOptions)
    optimize: OptimizeConfig = field(default_factory=OptimizeConfig)
    reclaim: ReclaimConfig = field(default_factory=ReclaimConfig)
    repair: RepairConfig = field(default_factory=RepairConfig)  # issue 18: residual repair, on by default
    concept: ConceptConfig = field(default_factory=ConceptConfig)

    def validate(self) -> None:
        """InputError for a setting no stage could run with (checked before any work)."""
        check_backend(self.backend)
        if self.features not in FEATURES:
            raise InputError(f"features must be one of {', '.join(FEATURES)}, got {self.features!r}")
        if self.iterations < 0:
            raise InputError(f"iterations must be >= 0, got {self.iterations}")
        if self.size < 16 or self.size > 4096:
            raise InputError(f"size must be between 16 and 4096, got {self.size}")
        if self.features == "dino" and self.dino_model is None:
            raise InputError("features dino needs dino-model DIR")
        from .optimize.losses import parse_loss_spec

        if "clip" in parse_loss_spec(self.loss) and self.clip_model is None:
            raise InputError("loss clip needs clip-model PATH")
        if self.prompt is not None and self.concept.sd_model is None and self.concept.concept is None:
            raise InputError("prompt needs sd-model DIR (or concept DIR)")
        if self.prompt is not None and not self.prompt.strip():
            raise InputError("the prompt is empty")

    def align_options(self) -> AlignOptions:
        """The alignment's options with the run's size and backend."""
        opts = copy_options(self.align)
        set_align_option(opts, "size", self.size)
        set_align_option(opts, "backend", self.backend)
        return opts

    def optimize_config(self, loss: dict[str, float], *, checkpoints: bool) -> OptimizeConfig:
        """The optimizer's config: its own knobs from ``optimize``, the shared ones from here."""
        return dataclasses.replace(
            self.optimize, iterations=self.iterations, size=self.size, loss=loss, backend=self.backend,
            seed=self.seed, checkpoint_every=self.checkpoint_every if checkpoints else 0,
            snapshot_every=self.snapshot_every, gif=self.gif, progress=self.progress)

    def resume_settings(self, loss: dict[str, float], *, initial: bool) -> dict[str, Any]:
        """What a work folder's saved alignment and checkpoint depend on (not the output knobs)."""
        own = {k: v for k, v in dataclasses.asdict(self.optimize).items() if k not in SHARED_OPTIMIZE}
        return {"features": self.features, "size": self.size, "backend": self.backend, "align": self.align,
                "initial": initial, "iterations": self.iterations, "loss": loss, "optimize": own,
                "seed": self.seed, "reclaim": self.reclaim, "repair": self.repair}

    @classmethod
    def from_options(cls, options: Mapping[str, Any], base: CustomizeConfig | None = None) -> CustomizeConfig:
        """A copy of ``base`` (default: the defaults) with ``options`` applied; None and blank
        values are skipped (an option not given, an empty CSV cell)."""
        cfg = copy_config(base) if base is not None else cls()
        for raw, value in options.items():
            if value is not None and not (isinstance(value, str) and not value.strip()):
                set_option(cfg, raw, value)
        return cfg


# -- flat options --------------------------------------------------------------------------------

_TOP = {  # name -> kind, for CustomizeConfig's own fields
    "iterations": "int", "size": "int", "backend": "backend", "seed": "int", "features": "features",
    "dino_model": "path", "loss": "str", "clip_model": "path", "prompt": "str", "metrics": "bool",
    "work": "path", "checkpoint_every": "int", "resume": "bool", "snapshot_every": "int", "gif": "bool",
    "progress": "bool",
}
# svgshade customize's long options whose name is not a field: name -> (field path, kind, negate)
_ALIASES = {
    "snapshots": ("snapshot_every", "int", False),
    "no_resume": ("resume", "bool", True),
    "quiet": ("progress", "bool", True),
    "reclaim": ("reclaim.enabled", "bool", False),
    "repair": ("repair.enabled", "bool", False),
    "procrustes": ("optimize.procrustes_reduction", "procrustes", False),
    "sd_model": ("concept.sd_model", "path", False),
    "concept": ("concept.concept", "path", False),
    "samples": ("concept.samples", "int", False),
    "steps": ("concept.steps", "int", False),
    "negative_prompt": ("concept.negative_prompt", "str", False),
    "device": ("concept.device", "str", False),
}
_STAGE_KINDS = {("reclaim", "iterations"): "int", ("reclaim", "size"): "int", ("concept", "sd_model"): "path",
                ("concept", "concept"): "path", ("concept", "negative_prompt"): "str",
                ("concept", "device"): "str"}
STAGES = ("align", "optimize", "reclaim", "repair", "concept")
OPTION_NAMES = tuple(sorted(set(_TOP) | set(_ALIASES) | {"lambda"}))


def set_option(cfg: CustomizeConfig, name: str, value: Any) -> None:
    """Set one flat option on ``cfg`` (see :meth:`CustomizeConfig.from_options`)."""
    key = name.strip().lstrip("-").replace("-", "_")
    if key == "lambda":  # START,END of the Procrustes ramp
        start, end = _coerce("lambda", value, "pair")
        cfg.optimize.lambda_start, cfg.optimize.lambda_end = start, end
        return
    if key in _TOP:
        setattr(cfg, key, _coerce(name, value, _TOP[key]))
        return
    if key in _ALIASES:
        target, kind, negate = _ALIASES[key]
        v = _coerce(name, value, kind)
        _set_path(cfg, target, (not v) if negate else v, name)
        return
    stage, dot, fld = key.partition(".")
    if not dot or stage not in STAGES:
        raise InputError(f"unknown customize option {name!r}: use {', '.join(OPTION_NAMES)}, or a stage "
                         f"field as {', '.join(s + '.NAME' for s in STAGES)}")
    _set_path(cfg, key, value, name)


def _set_path(cfg: CustomizeConfig, path: str, value: Any, name: str) -> None:
    stage, _, fld = path.partition(".")
    if not fld:
        setattr(cfg, stage, value)
        return
    obj = getattr(cfg, stage)
    if stage == "align":
        if fld in SHARED_ALIGN:
            raise InputError(f"option {name!r}: the alignment takes {fld} from the run's {fld!r} option")
        set_align_option(obj, fld, value)
        return
    if stage == "optimize" and fld in SHARED_OPTIMIZE:
        raise InputError(f"option {name!r}: the optimizer takes {fld} from the run's {fld!r} option")
    names = [f.name for f in dataclasses.fields(obj)]
    if fld not in names:
        raise InputError(f"unknown {stage} option {fld!r} ({name}): choose from {', '.join(names)}")
    kind = _STAGE_KINDS.get((stage, fld)) or _kind_of(getattr(obj, fld), name)
    setattr(obj, fld, _coerce(name, value, kind))


def set_align_option(opts: AlignOptions, name: str, value: Any) -> None:
    """The one place that sets an :class:`AlignOptions` field, by its flat name (InputError when
    it has none); a string value takes the type of the field's current value."""
    group = AlignOptions.flat_names().get(name, "")
    holder = opts if group is None else getattr(opts, group, None) if group else None
    if holder is None or dataclasses.is_dataclass(getattr(holder, name)):
        raise InputError(f"unknown alignment option {name!r}")
    setattr(holder, name, _coerce(f"align.{name}", value, _kind_of(getattr(holder, name), f"align.{name}")))


def copy_options(opts: AlignOptions) -> AlignOptions:
    import copy

    return copy.deepcopy(opts)


def copy_config(cfg: CustomizeConfig) -> CustomizeConfig:
    import copy

    return copy.deepcopy(cfg)


def _kind_of(default: Any, name: str) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    if isinstance(default, tuple):
        return "floats"
    raise InputError(f"option {name!r} cannot be set from a flat value")


_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


def _coerce(name: str, value: Any, kind: str) -> Any:
    """``value`` (typed, or a string from a command line or a CSV cell) as ``kind``."""
    text = value.strip() if isinstance(value, str) else None
    try:
        if kind == "bool":
            if isinstance(value, bool):
                return value
            if text is not None and text.lower() in _TRUE + _FALSE:
                return text.lower() in _TRUE
            if isinstance(value, int) and value in (0, 1):
                return bool(value)
        elif kind == "int":
            if isinstance(value, int) and not isinstance(value, bool):
                return value
            if isinstance(value, float) and value.is_integer():
                return int(value)
            if text is not None:
                return int(text)
        elif kind == "float":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                v = float(value)
            elif text is not None:
                v = float(text)
            else:
                v = math.nan
            if math.isfinite(v):
                return v
        elif kind in ("pair", "floats"):
            parts = text.split(",") if text is not None else list(value)
            vals = tuple(float(p) for p in parts)
            if (kind == "floats" or len(vals) == 2) and all(math.isfinite(v) for v in vals):
                return vals
        elif kind == "path":
            if isinstance(value, (str, os.PathLike)) and str(value):
                return Path(value)
        elif kind == "str":
            if isinstance(value, str):
                return value
        elif kind == "backend":
            return check_backend(text if text is not None else value)
        elif kind == "features" and text in FEATURES:
            return text
        elif kind == "procrustes" and text in ("mean", "sum"):
            return text
    except (TypeError, ValueError):
        pass
    expected = {"bool": "true or false", "int": "an integer", "float": "a finite number",
                "pair": "START,END", "floats": "numbers separated by commas", "path": "a path",
                "str": "text", "backend": "shader or reference", "features": " or ".join(FEATURES),
                "procrustes": "mean or sum"}[kind]
    raise InputError(f"option {name!r} takes {expected}, got {value!r}")
