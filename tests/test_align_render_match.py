"""Match by rendering (issue 18): a real exemplar part moved by a known similarity, with a
look-alike of its colour drawn where the part used to be near (a distractor the descriptor
prefers), is matched to its true counterpart and placed there; the descriptor match alone takes
the distractor, whose registration does not fit, and loses the part."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

import svgshade
from svgshade.align import align
from svgshade.align.reuse import moved_path
from svgshade.geometry import outline_points, path_mask, pixel_affine
from svgshade.images import working_size

MONKEY = "twemoji/1f648.svg"  # see-no-evil monkey
MOUTH = 4  # the mouth on the muzzle: its colour is also the nostrils'


def _move(c: np.ndarray, theta_deg: float, scale: tuple[float, float],
          shift: tuple[float, float]) -> np.ndarray:
    th = np.deg2rad(theta_deg)
    r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) @ np.diag(scale)
    m = np.eye(3)
    m[:2, :2] = r
    m[:2, 2] = c - r @ c + np.asarray(shift, float)
    return m


@pytest.fixture(scope="module")
def case(shared_data):
    """(exemplar, image, the mouth's true pixel-space move, user->px affine)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = svgshade.load_svg(shared_data / MONKEY).flatten_layers()
    w, h = working_size(ex, 224, floor=8)
    a = pixel_affine(ex, w, h)
    ys, xs = np.nonzero(path_mask(ex.paths[MOUTH], w, h, a))
    c = np.array([xs.mean(), ys.mean()])
    m_true = _move(c, 15.0, (0.8, 0.8), (0.0, -28.0))  # turned, shrunk, moved up the muzzle
    m_look = _move(c, 0.0, (1.3, 0.5), (0.0, 24.0))  # a flat copy of it just below where it was
    scene = copy.copy(ex)
    scene.paths = list(ex.paths)
    scene.paths[MOUTH] = moved_path(ex.paths[MOUTH], MOUTH, np.linalg.inv(a) @ m_true @ a)
    scene.paths.insert(MOUTH, moved_path(ex.paths[MOUTH], len(ex.paths), np.linalg.inv(a) @ m_look @ a))
    img = svgshade.render(scene, w, h, background=(1.0, 1.0, 1.0), backend="reference")
    img = img.detach().numpy()[..., :3]
    return ex, img, m_true, a


def _outline_error(ex: svgshade.Scene, rep, m_true: np.ndarray, a: np.ndarray) -> float | None:
    """Largest distance (px) between the mouth's outline placed by alignment and moved truly;
    None when the mouth is not reused."""
    m = next((m for m in rep.matches if m.path_index == MOUTH), None)
    if m is None:
        return None
    m_px = a @ np.asarray(m.transform) @ np.linalg.inv(a)
    pts = outline_points(ex.paths[MOUTH], a, 128)
    p1 = np.c_[pts, np.ones(len(pts))]
    return float(np.abs(p1 @ m_px.T - p1 @ m_true.T)[:, :2].max())


def test_the_descriptor_match_alone_loses_the_moved_part(case) -> None:
    ex, img, m_true, a = case
    _, rep = align(ex, img, backend="reference", render_match=False)
    err = _outline_error(ex, rep, m_true, a)
    assert err is None or err > 4.0, err  # left out (its look-alike does not fit) or misplaced


def test_match_by_rendering_finds_the_moved_part(case) -> None:
    ex, img, m_true, a = case
    _, rep = align(ex, img, backend="reference", render_match=True)
    m = next(m for m in rep.matches if m.path_index == MOUTH)
    assert m.method == "render-match"
    err = _outline_error(ex, rep, m_true, a)
    assert err is not None and err <= 2.0, err  # within 2 px on its whole outline (224 px frame)
    # and the move was real: 4 px or more everywhere on the outline
    pts = outline_points(ex.paths[MOUTH], a, 128)
    p1 = np.c_[pts, np.ones(len(pts))]
    assert np.linalg.norm((p1 @ m_true.T - p1)[:, :2], axis=1).min() > 4.0
