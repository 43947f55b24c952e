"""The evaluation tools' own code for tests that must see what tools/ measures (its degradation)."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np

REPO = Path(__file__).resolve().parents[1]


@functools.cache
def eval_alignment() -> ModuleType:
    spec = importlib.util.spec_from_file_location("eval_alignment", REPO / "tools" / "eval_alignment.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def degrade(img: np.ndarray, seed: int) -> np.ndarray:
    """tools/eval_alignment.py's degradation (blur, jitter, noise, JPEG): what it measures is tested."""
    return eval_alignment().degrade(img, seed)
