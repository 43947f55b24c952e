"""What a reused exemplar path becomes: its name, its moved copy, and the record every phase
passes on (:class:`Placed`)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
import torch

from ..scene import Path
from .components import Components
from .report import Match


@dataclass
class Placed:
    """One output path before layer order: a reused exemplar path, or a traced component."""

    path: Path
    mask: np.ndarray  # [H, W] bool: what it covers at the working resolution
    owners: list[int]  # image components it stands for
    source: int | None  # exemplar path index; None for a traced path
    px: np.ndarray = field(default_factory=lambda: np.eye(3))  # pixel-space move of a reused path
    match: Match | None = None  # its report entry; None for a traced path

    @property
    def moved(self) -> bool:
        return not np.allclose(self.px, np.eye(3))


def path_key(path: Path, index: int) -> str:
    """The name a reused exemplar path goes by (its id, or ``p<index>`` when it has none)."""
    return path.id or f"p{index}"


def moved_path(path: Path, index: int, m_user: np.ndarray) -> Path:
    """Copy of an exemplar path moved by a user-space affine, with its id and provenance."""
    q = copy.copy(path)
    pts = path.points.detach().cpu().numpy().astype(np.float64)
    q.points = torch.tensor(pts @ m_user[:2, :2].T + m_user[:2, 2], dtype=torch.float32)
    q.attrs = dict(path.attrs)
    q.id = path_key(path, index)
    q.attrs["data-source"] = f"exemplar:{q.id}"
    q.fill = None if path.fill is None else path.fill.detach().clone()
    if path.stroke is not None:
        q.stroke = copy.copy(path.stroke)
        k = float(np.sqrt(abs(np.linalg.det(m_user[:2, :2]))))
        q.stroke.color = path.stroke.color.detach().clone()
        q.stroke.width = path.stroke.width.detach().clone() * k
    return q


def owned_components(mask: np.ndarray, colour: np.ndarray, comps: Components, delta_e: float) -> list[int]:
    """Components of about ``colour`` (Lab) that ``mask`` covers at least half of: the regions a
    part reused without a descriptor match stands for, so they are not traced a second time."""
    lab = comps.labels[mask]
    cnt = np.bincount(lab[lab >= 0], minlength=comps.n)
    return [int(c) for c in np.nonzero(cnt >= 0.5 * np.maximum(comps.area, 1))[0]
            if np.linalg.norm(comps.lab[c] - colour) < delta_e]
