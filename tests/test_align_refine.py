"""The registration polish: a local search recovers a known similarity that the coarse candidates miss."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
from _resvg import resvg_over_white

import svgshade
from svgshade.align import align
from svgshade.align.register import fit_score, refine_fit, warp_mask
from svgshade.evaluation.degrade import degrade


def _blob(h: int = 160, w: int = 160) -> np.ndarray:
    """An asymmetric shape (no rotation or mirror of it looks like itself)."""
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    r = 30 + 8 * np.cos(3 * t) + 4 * np.sin(2 * t)
    pts = np.stack([70 + r * np.cos(t), 80 + 0.7 * r * np.sin(t)], 1)
    m = np.zeros((h, w), np.uint8)
    cv2.fillPoly(m, [np.rint(pts).astype(np.int32)], 1)
    return m.astype(bool)


def _similarity(scale: float, theta: float, shift: tuple[float, float], centre: np.ndarray) -> np.ndarray:
    c, s = scale * np.cos(theta), scale * np.sin(theta)
    m = np.eye(3)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:2, 2] = centre + np.array(shift) - m[:2, :2] @ centre
    return m


def test_refine_recovers_a_turned_scaled_part_from_a_centroid_shift() -> None:
    vis = _blob()
    ys, xs = np.nonzero(vis)
    centre = np.array([xs.mean(), ys.mean()])
    truth = _similarity(1.12, 0.2, (6.0, -4.0), centre)
    region = warp_mask(vis, truth)
    bg = ~region
    # the coarse guess: the centroids aligned, no turn, no scale (what "translation" gives)
    ry, rx = np.nonzero(region)
    m0 = np.eye(3)
    m0[:2, 2] = np.array([rx.mean(), ry.mean()]) - centre
    f0 = fit_score(warp_mask(vis, m0), region, bg)
    m, f = refine_fit(vis, region, bg, m0, f0)
    assert f0 < 0.75  # the guess is off enough to fail a strict test
    assert f > 0.93 and f > f0 + 0.15
    # and it found the transform itself, not just some other pose that overlaps well
    corners = np.array([[20, 20, 1], [140, 20, 1], [20, 140, 1], [140, 140, 1]], float).T
    assert np.abs((m - truth) @ corners)[:2].max() < 3.0


def test_refine_never_returns_a_worse_fit() -> None:
    vis = _blob()
    region = np.zeros_like(vis)
    region[10:40, 100:150] = True  # nothing like the part: no move helps much
    bg = ~region
    f0 = fit_score(vis, region, bg)
    m, f = refine_fit(vis, region, bg, np.eye(3), f0)
    assert f >= f0
    assert np.isclose(fit_score(warp_mask(vis, m), region, bg), f)


@pytest.mark.parametrize("seed", [None, 76])
def test_a_turned_clock_hand_is_rescued_by_the_polish(shared_data, seed: int | None) -> None:
    """fluent's one o'clock -> two o'clock: the hour hand turns 30 degrees about the dial's centre;
    no coarse candidate fits it (0.54), the polished move fits it almost exactly."""
    pytest.importorskip("resvg_py")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = svgshade.load_svg(shared_data / "fluent-emoji-flat/one-oclock.svg")
    img = resvg_over_white(str(shared_data / "fluent-emoji-flat/two-oclock.svg"))
    if seed is not None:
        img = degrade(img, seed)
    _, rep = align(ex, img, backend="reference")
    m = next(m for m in rep.matches if m.path_index == 2)
    assert m.method.endswith("+refined") and m.fit >= 0.85
    theta = np.degrees(np.arctan2(m.transform[1][0], m.transform[0][0]))
    assert 20 <= abs(theta) <= 40  # it turned the hand, by about the hour's 30 degrees
    _, rep0 = align(ex, img, backend="reference", refine_rescue=2.0)  # no rescue: left out
    assert rep0.left_out[2].startswith("fit ")
