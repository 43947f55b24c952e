"""tools/align_probes.py's evidence score and search: a shape scores 1 where the image shows it,
less when moved off, and the search finds a known similarity move of it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np

TOOLS = Path(__file__).resolve().parents[1] / "tools"
sys.path.insert(0, str(TOOLS))  # the tool imports its neighbour split.py
SPEC = importlib.util.spec_from_file_location("align_probes", TOOLS / "align_probes.py")
ap = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(ap)  # type: ignore[union-attr]


def _blob(h: int = 96, w: int = 96) -> np.ndarray:
    """An asymmetric L-shaped part, so that a wrong rotation or scale cannot fit it."""
    m = np.zeros((h, w), np.uint8)
    m[20:50, 20:30] = 1
    m[40:50, 20:45] = 1
    return m.astype(bool)


def test_score_is_one_in_place_and_less_moved_off() -> None:
    part = _blob()
    ev = ap.evidence(part, np.zeros_like(part))
    assert ap.score_at(ev, part) > 0.99
    assert ap.score_at(ev, np.roll(part, 4, axis=1)) < 0.8
    # pixels of a reused path are neutral: a part hidden under one is neither for nor against
    hidden = np.zeros_like(part)
    hidden[20:35, 20:30] = True  # a third of it
    ev_h = ap.evidence(part & ~hidden, hidden)
    assert ap.score_at(ev_h, part) > 0.9
    hidden[35:50, 20:30] = True  # most of it: no placement is scored
    assert ap.score_at(ap.evidence(part & ~hidden, hidden), part) == 0.0


def test_boundary_search_finds_a_similarity_move() -> None:
    part = _blob()
    m = cv2.getRotationMatrix2D((32.0, 35.0), 20.0, 1.2)
    m[:, 2] += (18.0, 12.0)
    image_part = cv2.warpAffine(part.astype(np.uint8), m, part.shape[::-1], flags=cv2.INTER_NEAREST) > 0
    decoy = np.zeros_like(part)
    decoy[70:80, 5:15] = True  # another blob of the colour, a look-alike of nothing
    ev = ap.evidence(image_part | decoy, np.zeros_like(part))
    score, placed = ap.boundary_search(ev, part)
    assert score > 0.8
    inter = float((placed & image_part).sum())
    assert inter / float((placed | image_part).sum()) > 0.7
    assert ap.verdict(placed, image_part) == "right" and ap.verdict(placed, decoy) == "wrong"
    assert ap.verdict(placed, None) == "none"
