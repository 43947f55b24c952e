"""Tracing: rendered trace within 1 px of the component's boundary, corners kept, holes kept."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage.draw import disk, ellipse, polygon

from svgshade.align.trace import chains_mask, chains_to_path, contours, find_corners, trace_mask
from svgshade.geometry import path_mask

H = W = 224


def _boundary(m: np.ndarray) -> np.ndarray:
    return m & ~cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=0).astype(bool)


def boundary_hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Hausdorff distance between the boundary pixels of two masks, chessboard metric (px)."""
    ba, bb = _boundary(a), _boundary(b)
    da = cv2.distanceTransform((~bb).astype(np.uint8), cv2.DIST_C, 3)
    db = cv2.distanceTransform((~ba).astype(np.uint8), cv2.DIST_C, 3)
    return float(max(da[ba].max(), db[bb].max()))


def _masks() -> dict[str, np.ndarray]:
    out = {}
    m = np.zeros((H, W), bool)
    m[40:180, 30:200] = True
    rr, cc = disk((110, 110), 40)
    m[rr, cc] = False
    out["rect_with_hole"] = m
    m = np.zeros((H, W), bool)
    rr, cc = polygon([20, 200, 120], [30, 60, 210])
    m[rr, cc] = True
    out["triangle"] = m
    m = np.zeros((H, W), bool)
    rr, cc = ellipse(112, 112, 30, 80, rotation=0.4)
    m[rr, cc] = True
    out["ellipse"] = m
    m = np.zeros((H, W), bool)
    for cy, cx, r in ((60, 60, 6), (150, 150, 50), (60, 170, 20)):
        rr, cc = disk((cy, cx), r)
        m[rr, cc] = True
    out["disks"] = m
    rng = np.random.default_rng(0)
    out["blob"] = cv2.GaussianBlur(rng.normal(size=(H, W)).astype(np.float32), (0, 0), 12) > 0.0
    return out


@pytest.mark.parametrize("name", list(_masks()))
def test_trace_within_one_pixel(name: str) -> None:
    m = _masks()[name]
    chains = trace_mask(m)
    r = chains_mask(chains, W, H)
    assert boundary_hausdorff(m, r) <= 1.0
    assert (m ^ r).sum() < 0.02 * m.sum() + 60


def test_rectangle_is_four_segments_with_exact_corners() -> None:
    m = np.zeros((H, W), bool)
    m[40:180, 30:200] = True
    (chain,) = trace_mask(m)
    assert len(chain) == 4
    ends = chain[:, 0]
    want = np.array([[30, 40], [200, 40], [200, 180], [30, 180]], float)
    for w in want:
        assert np.linalg.norm(ends - w, axis=1).min() < 0.5


def test_circle_has_no_corners_and_few_segments() -> None:
    m = np.zeros((H, W), bool)
    rr, cc = disk((112, 112), 60)
    m[rr, cc] = True
    (c,) = contours(m)
    assert find_corners(c) == []
    (chain,) = trace_mask(m)
    assert len(chain) <= 8
    # G1 at every join: incoming and outgoing handles are collinear
    for k in range(len(chain)):
        a = chain[k, 3] - chain[k, 2]
        b = chain[(k + 1) % len(chain), 1] - chain[(k + 1) % len(chain), 0]
        cross = a[0] * b[1] - a[1] * b[0]
        assert abs(cross) <= 1e-6 * np.linalg.norm(a) * np.linalg.norm(b) + 1e-9
        assert np.dot(a, b) > 0


def test_holes_are_subpaths_and_path_renders_like_the_chains() -> None:
    m = _masks()["rect_with_hole"]
    chains = trace_mask(m)
    assert len(chains) == 2
    a = np.diag([0.5, 0.5, 1.0])  # pixels -> user units of a 112-unit viewBox
    p = chains_to_path(chains, a, np.array([1, 0, 0, 1.0]), "t0")
    assert p.fill_rule == "evenodd" and p.attrs["data-source"] == "traced"
    assert p.segments == [len(c) for c in chains]
    back = path_mask(p, W, H, np.linalg.inv(a))
    assert (back == chains_mask(chains, W, H)).mean() > 0.999
    assert not back[110, 110]  # the hole stays empty
