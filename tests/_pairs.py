"""An exemplar -> target pair of the shared data as the alignment tests use it: both SVGs (their
unsupported-feature warnings silenced) and the target rendered by resvg over white."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import svgshade


def shared_pair(shared_data: Path, exemplar: str,
                target: str) -> tuple[svgshade.Scene, svgshade.Scene, np.ndarray]:
    """(exemplar Scene, target Scene, target RGB uint8); skips when resvg-py is missing."""
    pytest.importorskip("resvg_py")
    from _resvg import resvg_over_white

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = svgshade.load_svg(shared_data / exemplar)
        tg = svgshade.load_svg(shared_data / target)
    return ex, tg, resvg_over_white(str(shared_data / target))
