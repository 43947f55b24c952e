"""CPD against known similarity / affine transforms, with noise and outliers."""

from __future__ import annotations

import numpy as np
import pytest

from svgshade.align.cpd import bbox_similarity, cpd, is_degenerate


def _shape(n: int = 90) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 30 + 8 * np.cos(3 * t) + 4 * np.sin(2 * t)  # no symmetry that CPD could confuse
    return np.stack([r * np.cos(t), 0.7 * r * np.sin(t)], 1)


def _rot(th: float) -> np.ndarray:
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


@pytest.mark.parametrize("scale,theta,shift", [(1.2, 0.3, (10.0, -5.0)), (0.8, -0.5, (-4.0, 7.0)),
                                               (1.0, 0.0, (15.0, 3.0))])
def test_similarity_recovers_transform_with_noise_and_outliers(scale: float, theta: float,
                                                               shift: tuple) -> None:
    rng = np.random.default_rng(1)
    y = _shape()
    x = scale * y @ _rot(theta).T + np.array(shift) + rng.normal(0, 0.3, y.shape)
    x = np.vstack([x, rng.uniform(-70, 70, (12, 2))])  # 12 % outliers
    res = cpd(x, y, mode="similarity", w=0.2)
    want = np.eye(3)
    want[:2, :2] = scale * _rot(theta)
    want[:2, 2] = shift
    assert np.allclose(res.matrix[:2, :2], want[:2, :2], atol=0.02)
    assert np.allclose(res.matrix[:2, 2], want[:2, 2], atol=0.5)


def test_affine_recovers_shear_and_anisotropic_scale() -> None:
    rng = np.random.default_rng(0)
    y = _shape()
    a = np.array([[1.15, 0.25], [-0.1, 0.85]])
    x = y @ a.T + np.array([3.0, 4.0]) + rng.normal(0, 0.3, y.shape)
    ang, rad = rng.uniform(0, 2 * np.pi, 8), rng.uniform(60, 90, 8)  # 8 % outliers around it
    x = np.vstack([x, np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)])
    res = cpd(x, y, mode="affine", w=0.1)
    assert np.allclose(res.matrix[:2, :2], a, atol=0.03)
    assert np.allclose(res.matrix[:2, 2], [3.0, 4.0], atol=0.6)


def test_similarity_cannot_express_shear() -> None:
    y = _shape()
    a = np.array([[1.3, 0.4], [0.0, 0.8]])
    res = cpd(y @ a.T, y, mode="similarity")
    b = res.matrix[:2, :2]
    assert np.allclose(b @ b.T, (b @ b.T)[0, 0] * np.eye(2), atol=1e-6)  # a scaled rotation


def test_bbox_similarity_maps_box_centre_and_size() -> None:
    src = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 20.0], [0.0, 20.0]])
    dst = src * 2 + 5
    m = bbox_similarity(src, dst)
    moved = src @ m[:2, :2].T + m[:2, 2]
    assert np.allclose(moved, dst)


def test_degenerate_sets() -> None:
    line = np.stack([np.linspace(0, 50, 20), np.linspace(0, 25, 20)], 1)
    assert is_degenerate(line)
    assert is_degenerate(np.zeros((3, 2)))
    assert not is_degenerate(_shape())
