"""Dual semantic matching of exemplar paths and image components.

``P = softmax_rows(S / T) * softmax_cols(S / T)`` with S the cosine similarities (paths x
components). Without a temperature (T = 1) cosines live in [-1, 1], so each softmax is close to
uniform: with 20 paths and 20 components every entry is about 1/400, far below the paper's
threshold 1/16, and nothing matches. A temperature makes the softmax peak on clear winners; the
value is measured in docs/alignment.md. A component is matched to its argmax path when that
entry reaches the threshold; components matched to one path form its target region.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_TEMPERATURE = 0.02
DEFAULT_THRESHOLD = 0.0625


@dataclass
class Matching:
    similarity: np.ndarray  # [P, C] cosine
    probability: np.ndarray  # [P, C] dual softmax
    assignment: np.ndarray  # [C] path index or -1
    score: np.ndarray  # [C] probability of the assigned pair (0 if none)


def cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cosine similarity matrix [len(a), len(b)]; zero rows give 0."""
    na = np.linalg.norm(a, axis=1, keepdims=True)
    nb = np.linalg.norm(b, axis=1, keepdims=True)
    return (a / np.maximum(na, 1e-12)) @ (b / np.maximum(nb, 1e-12)).T


def _softmax(x: np.ndarray, axis: int) -> np.ndarray:
    z = x - x.max(axis=axis, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=axis, keepdims=True)


def dual_softmax(sim: np.ndarray, temperature: float) -> np.ndarray:
    """Row softmax times column softmax of sim / temperature."""
    if sim.size == 0:
        return sim.copy()
    s = sim / float(temperature)
    return _softmax(s, 1) * _softmax(s, 0)


def match(path_desc: np.ndarray, comp_desc: np.ndarray, *, temperature: float = DEFAULT_TEMPERATURE,
          threshold: float = DEFAULT_THRESHOLD, valid_paths: np.ndarray | None = None) -> Matching:
    """Match every component to at most one path (argmax of the dual softmax above threshold)."""
    if temperature <= 0:
        raise ValueError("temperature must be positive")
    n_p, n_c = path_desc.shape[0], comp_desc.shape[0]
    if n_p == 0 or n_c == 0:
        z = np.zeros((n_p, n_c))
        return Matching(z, z, np.full(n_c, -1), np.zeros(n_c))
    sim = cosine(path_desc, comp_desc)
    if valid_paths is not None:
        sim = np.where(np.asarray(valid_paths, bool)[:, None], sim, -1e3 * temperature)  # never wins
    prob = dual_softmax(sim, temperature)
    if valid_paths is not None:
        prob[~np.asarray(valid_paths, bool)] = 0.0
    best = prob.argmax(0)
    score = prob[best, np.arange(n_c)]
    assign = np.where(score >= threshold, best, -1)
    return Matching(sim, prob, assign, np.where(assign >= 0, score, 0.0))
