"""``customize``'s work folder: the marker, resuming, the saved alignment and the report.

The folder gets ``result.svg``, ``initial.svg`` (the aligned Scene before optimization),
``contact.png`` (exemplar | target | initial | result), ``report.json`` (matches, metrics,
timings, the loss curve), ``aligned.pt`` (the alignment, so a resumed run skips it),
``checkpoint.pt`` (the optimizer's) and, on request, ``snapshots/``. A folder is only reused
when it carries the ``.svgshade-work`` marker this module writes; any other non-empty folder is
refused so that nothing of the user's is overwritten. Every file goes through ``fileio``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import torch

from .errors import InputError
from .fileio import atomic_write_bytes, save_torch
from .scene import Scene

MARKER = ".svgshade-work"
WORK_FILES = {
    MARKER, "result.svg", "initial.svg", "contact.png", "report.json", "checkpoint.pt", "aligned.pt",
    "target.png", "snapshots", "concept",
}


def check_work_folder(work: str | os.PathLike[str]) -> FsPath:
    """Raise InputError unless ``work`` is new, empty, or a work folder svgshade made."""
    path = FsPath(work)
    if path.exists() and not path.is_dir():
        raise InputError(f"work folder {path} exists and is not a folder")
    if path.is_dir():
        entries = {p.name for p in path.iterdir()}
        if entries and MARKER not in entries:
            raise InputError(f"work folder {path} already holds other files; name an empty or new folder")
        foreign = sorted(e for e in entries - WORK_FILES if not e.startswith("."))
        if foreign:
            names = ", ".join(foreign[:3])
            raise InputError(f"work folder {path} holds files svgshade did not write: {names}")
    return path


def prepare_work_folder(work: str | os.PathLike[str]) -> FsPath:
    """Check ``work`` (see :func:`check_work_folder`), create it and mark it as ours."""
    path = check_work_folder(work)
    path.mkdir(parents=True, exist_ok=True)
    if not (path / MARKER).exists():
        atomic_write_bytes(path / MARKER, b"svgshade customize work folder\n")
    return path


class WorkFolder:
    """A prepared work folder and the names of its files."""

    def __init__(self, work: str | os.PathLike[str]) -> None:
        self.path = prepare_work_folder(work)

    @property
    def aligned(self) -> FsPath:
        return self.path / "aligned.pt"

    @property
    def checkpoint(self) -> FsPath:
        return self.path / "checkpoint.pt"

    @property
    def snapshots(self) -> FsPath:
        return self.path / "snapshots"

    def load_aligned(self) -> dict[str, Any] | None:
        """The saved alignment (with the ``key`` of the run that saved it), None when absent."""
        if not self.aligned.exists():
            return None
        return torch.load(self.aligned, map_location="cpu", weights_only=False)

    def save_aligned(self, scene: Scene, report: Any, key: str, **extra: Any) -> None:
        save_torch(self.aligned, {"scene": scene, "report": jsonable(report), "key": key, **extra})

    def write_report(self, report: dict[str, Any]) -> FsPath:
        path = self.path / "report.json"
        write_json(path, report)
        return path


def input_key(exemplar: Scene, target: np.ndarray, settings: dict[str, Any]) -> str:
    """A digest of what a run depends on, so that a work folder is only resumed for the same run."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(target, dtype=np.float32).tobytes())
    h.update(repr(target.shape).encode())
    for p in exemplar.paths:
        h.update(p.points.detach().cpu().numpy().astype(np.float32).tobytes())
        if p.fill is not None:
            h.update(p.fill.detach().cpu().numpy().astype(np.float32).tobytes())
    h.update(json.dumps(jsonable(settings), sort_keys=True).encode())
    return h.hexdigest()


def jsonable(obj: Any) -> Any:
    """Best-effort JSON form of reports (dataclasses, numpy, tensors, paths)."""
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return jsonable(obj.to_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return jsonable(obj.detach().cpu().tolist())
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, Scene):
        return {"paths": len(obj.paths)}
    return repr(obj)


def write_json(path: FsPath, data: Any) -> None:
    atomic_write_bytes(path, (json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n").encode())
