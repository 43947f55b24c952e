"""Dual-softmax matching on constructed descriptors."""

from __future__ import annotations

import numpy as np

from svgshade.align.matching import cosine, dual_softmax, match


def _descs(n: int, d: int = 32, noise: float = 0.15,
           seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    paths = rng.normal(size=(n, d))
    perm = rng.permutation(n)
    comps = paths[perm] + noise * rng.normal(size=(n, d))
    return paths, comps, perm


def test_recovers_permutation_with_temperature() -> None:
    paths, comps, perm = _descs(20)
    m = match(paths, comps, temperature=0.05)
    assert (m.assignment == perm).all()


def test_without_temperature_nothing_passes_the_threshold_for_many_paths() -> None:
    paths, comps, _ = _descs(20)
    m = match(paths, comps, temperature=1.0)
    assert (m.assignment == -1).all()  # the degenerate case the docs measure
    # with a handful of paths the raw formula can still work
    p5, c5, perm5 = _descs(3, noise=0.05)
    m5 = match(p5, c5, temperature=1.0, threshold=0.2)
    assert (m5.assignment == perm5).all()


def test_new_component_is_left_unmatched() -> None:
    paths, comps, perm = _descs(10)
    rng = np.random.default_rng(5)
    extra = rng.normal(size=(1, paths.shape[1]))
    m = match(paths, np.vstack([comps, extra]), temperature=0.05)
    assert m.assignment[-1] == -1
    assert (m.assignment[:-1] == perm).all()


def test_split_region_components_can_share_a_path() -> None:
    paths, _, _ = _descs(6)
    comps = np.vstack([paths[2], paths[2] * 0.98, paths[4]])
    m = match(paths, comps, temperature=0.05, threshold=0.01)
    assert m.assignment.tolist() == [2, 2, 4]


def test_invalid_paths_never_win() -> None:
    paths, comps, perm = _descs(8)
    valid = np.ones(8, bool)
    valid[perm[0]] = False
    m = match(paths, comps, temperature=0.05, valid_paths=valid)
    assert m.assignment[0] != perm[0]


def test_dual_softmax_is_product_of_softmaxes() -> None:
    rng = np.random.default_rng(3)
    s = cosine(rng.normal(size=(4, 5)), rng.normal(size=(5, 5)))[:4]
    p = dual_softmax(s, 0.1)
    e = np.exp(s / 0.1)
    want = e / e.sum(1, keepdims=True) * (e / e.sum(0, keepdims=True))
    assert np.allclose(p, want)
