"""Registration by rendering (issue 18): known similarity moves of real exemplar paths, with the
paths drawn above them (and an added occluder) covering part of them, are recovered from the
image alone; a region that is not the path's is reported unmatched rather than mis-placed."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

import svgshade
from svgshade.align.components import find_components
from svgshade.align.frame import Draft, Frame
from svgshade.align.options import AlignOptions
from svgshade.align.register import register_matches
from svgshade.align.render_register import path_evidence, register_by_rendering, score_moves
from svgshade.align.reuse import moved_path
from svgshade.align.segments import exemplar_segments
from svgshade.geometry import outline_points, path_mask, pixel_affine
from svgshade.images import working_size

MONKEY = "twemoji/1f648.svg"  # see-no-evil monkey: hands (drawn last) over the face's parts


def _similarity(c: np.ndarray, theta_deg: float, scale: float, shift: tuple[float, float]) -> np.ndarray:
    th = np.deg2rad(theta_deg)
    r = scale * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    m = np.eye(3)
    m[:2, :2] = r
    m[:2, 2] = c - r @ c + np.asarray(shift, float)
    return m


def _frame(shared_data, part: int, m_true: np.ndarray, occluder: tuple[int, tuple[float, float]] | None,
           backend: str):
    """The exemplar, and a Frame on the image of the exemplar with path ``part`` moved by the
    pixel-space ``m_true`` (every path above it still drawn over it; ``occluder``: one more
    exemplar path, shifted by the given px, drawn on top of everything)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = svgshade.load_svg(shared_data / MONKEY)
    w, h = working_size(ex, 224, floor=8)
    a = pixel_affine(ex, w, h)
    moved = copy.copy(ex)
    moved.paths = list(ex.paths)
    moved.paths[part] = moved_path(ex.paths[part], part, np.linalg.inv(a) @ m_true @ a)
    if occluder is not None:  # path j shifted so that its centre lands at d from the part's
        j, d = occluder
        mine = path_mask(moved.paths[part], w, h, a)
        theirs = path_mask(ex.paths[j], w, h, a)
        (y1, x1), (y2, x2) = np.argwhere(mine).mean(0), np.argwhere(theirs).mean(0)
        t = np.eye(3)
        t[:2, 2] = (x1 - x2 + d[0], y1 - y2 + d[1])
        moved.paths.append(moved_path(ex.paths[j], j, np.linalg.inv(a) @ t @ a))
    img = svgshade.render(moved, w, h, background=(1.0, 1.0, 1.0), backend=backend).detach().numpy()[..., :3]
    opt = AlignOptions(backend=backend)
    comps = find_components(img, w, h, opt.components)
    frame = Frame.build(ex, opt, comps, exemplar_segments(ex, w, h, backend))
    return ex, frame, a, moved


def _region(frame: Frame, moved: svgshade.Scene, part: int) -> tuple[np.ndarray, list[int]]:
    """The image components that show the moved part (what a descriptor match would hand on)."""
    ids = np.asarray(svgshade.render_ids(moved, frame.width, frame.height, backend="reference")[0])
    shown = ids == part
    lab = frame.comps.labels[shown]
    cnt = np.bincount(lab[lab >= 0], minlength=frame.comps.n)
    cs = [int(c) for c in np.nonzero(cnt >= 0.5 * np.maximum(frame.comps.area, 1))[0]]
    return np.isin(frame.comps.labels, cs), cs


@pytest.mark.parametrize("part,theta,scale,shift,occluder", [
    (4, 0.0, 1.0, (9.0, -6.0), (6, (-5.0, 0.0))),  # the mouth shifted, a nostril put over it
    (4, 0.0, 0.8, (2.0, -3.0), (5, (4.0, 0.0))),  # ... scaled down, the other nostril over it
    (4, 25.0, 1.25, (-5.0, 3.0), (7, (0.0, -6.0))),  # ... turned and grown, a face part over it
])
def test_render_registration_recovers_a_known_similarity_under_occluders(
        shared_data, part: int, theta: float, scale: float, shift: tuple[float, float],
        occluder: tuple[int, tuple[float, float]] | None) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex0 = svgshade.load_svg(shared_data / MONKEY)
    w, h = working_size(ex0, 224, floor=8)
    a = pixel_affine(ex0, w, h)
    full = path_mask(ex0.paths[part], w, h, a)
    ys, xs = np.nonzero(full)
    m_true = _similarity(np.array([xs.mean(), ys.mean()]), theta, scale, shift)
    ex, frame, a, moved = _frame(shared_data, part, m_true, occluder, "reference")
    region, cs = _region(frame, moved, part)
    ids = np.asarray(svgshade.render_ids(moved, w, h, backend="reference")[0])
    hidden = 1.0 - (ids == part).sum() / max(path_mask(moved.paths[part], w, h, a).sum(), 1)
    assert hidden > 0.05  # occluders really cover part of it
    j, m, _ = register_by_rendering(frame, part, region, None)
    ev = path_evidence(frame, part, region, frame.opt.register.render_delta_e)
    j_true = float(score_moves(ex.paths[part], a, ev, [m_true], "reference")[0])
    pts = outline_points(ex.paths[part], a, 128)
    p1 = np.c_[pts, np.ones(len(pts))]
    err = np.abs(p1 @ m.T - p1 @ m_true.T)[:, :2].max()
    # the outline lands within 2 px of where it was moved (the frame is 224 px; the search
    # refines large paths at a quarter of that resolution)
    assert err <= 2.0, (err, j)
    assert j >= j_true - 0.02 and j_true >= 0.75  # it scores as the true move does, and that well
    # recovered, not identity: the move was 4 px or more everywhere on the outline
    assert np.abs(p1 @ m_true.T - p1)[:, :2].max() > 4.0


def test_a_region_that_is_not_the_path_leaves_it_unmatched(shared_data) -> None:
    """The mouth gone from the image, and handed the region of the big muzzle (another colour,
    another shape), is left out with its reason; no move is taken."""
    part = 4
    gone = np.eye(3)
    gone[:2, 2] = (1000.0, 0.0)  # drawn off the canvas
    ex, frame, a, moved = _frame(shared_data, part, gone, None, "reference")
    muzzle, cs = _region(frame, moved, 10)
    draft = Draft.empty(frame.n_paths, frame.comps.n)
    draft.regions[part] = cs
    draft.prob[part, cs] = 1.0  # even a confident descriptor match
    opt = copy.deepcopy(frame.opt)
    opt.register.render_register = True
    frame.opt = opt
    moves = register_matches(frame, draft)
    assert moves[part].px is None
    assert draft.why[part].startswith("render score")
    j, _, _ = register_by_rendering(frame, part, muzzle, None)
    assert j < opt.register.render_min
