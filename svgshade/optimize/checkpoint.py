"""The optimization loop's checkpoint: everything the next iteration depends on (points, colours,
the initial Scene, Adam's state, every RNG state, the iteration and the loss history), so that a
run resumed from one ends exactly where an uninterrupted run ends. Written through ``fileio``."""

from __future__ import annotations

import dataclasses
import os
import random
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import torch

from ..errors import InputError
from ..fileio import save_torch
from ..scene import Scene

CHECKPOINT_VERSION = 2  # 2: stroke widths have their own Adam group (lr_widths)


def state_tensors(scene: Scene) -> list[torch.Tensor]:
    """Every tensor the loop changes or depends on, in a fixed order."""
    out: list[torch.Tensor] = []
    for p in scene.paths:
        out.append(p.points)
        if p.fill is not None:
            out.append(p.fill)
        if p.stroke is not None:
            out += [p.stroke.color, p.stroke.width]
    return out


def fingerprint(scene: Scene) -> list[Any]:
    return [[list(p.segments), list(p.closed), p.fill is not None, p.stroke is not None] for p in scene.paths]


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the same user error
        raise InputError(f"cannot read checkpoint {path}: {exc}") from exc


def check_checkpoint(state: dict[str, Any], path: FsPath, scene: Scene, iterations: int) -> None:
    """InputError unless ``state`` was made for ``scene``'s structure and ``iterations``."""
    if state.get("version") != CHECKPOINT_VERSION or state.get("fingerprint") != fingerprint(scene):
        raise InputError(f"checkpoint {path} belongs to a different scene or version")
    if state.get("config", {}).get("iterations") != iterations:
        raise InputError(f"checkpoint {path} was made for {state['config']['iterations']} "
                         f"iterations, not {iterations}")


def restore_scenes(state: dict[str, Any], initial: Scene, current: Scene) -> None:
    with torch.no_grad():
        for t, v in zip(state_tensors(initial), state["initial"], strict=True):
            t.copy_(v)
        for t, v in zip(state_tensors(current), state["current"], strict=True):
            t.copy_(v)


def restore_rng(state: dict[str, Any], generators: list[torch.Generator]) -> None:
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(state["rng"]["numpy"])
    random.setstate(state["rng"]["python"])
    for g, s in zip(generators, state["rng"]["generators"], strict=False):
        g.set_state(s)


def save_checkpoint(path: FsPath, *, scene: Scene, config: Any, next_iter: int, initial: Scene,
                    current: Scene, optimizer: Any, history: list[dict[str, float]],
                    generators: list[torch.Generator]) -> None:
    payload = {
        "version": CHECKPOINT_VERSION,
        "fingerprint": fingerprint(scene),
        "config": dataclasses.asdict(config),
        "iteration": next_iter,
        "initial": [t.detach().clone() for t in state_tensors(initial)],
        "current": [t.detach().clone() for t in state_tensors(current)],
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "history": history,
        "rng": {
            "torch": torch.get_rng_state(),
            "numpy": np.random.get_state(),
            "python": random.getstate(),
            "generators": [g.get_state() for g in generators],
        },
    }
    save_torch(path, payload)
