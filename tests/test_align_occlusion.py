"""A moved part partly covered by a new one (a face under a hat or a helmet): its disagreeing
pixels that land on other foreground are not held against it, those landing on background are."""

from __future__ import annotations

import numpy as np
import pytest
from _lab import lab_canvas
from _pairs import shared_pair

from svgshade.align import align
from svgshade.align.evidence import colour_agreement, occluded_share
from svgshade.evaluation.degrade import degrade
from svgshade.geometry import mask_iou, path_mask, pixel_affine


def test_occluded_share_counts_disagreement_on_foreground_only() -> None:
    yellow, brown = (0.95, 0.8, 0.2), (0.5, 0.25, 0.1)
    seg = lab_canvas([(10, 30, 10, 30, yellow)])
    vis = np.zeros((64, 64), bool)
    vis[10:30, 10:30] = True
    m = np.eye(3)
    m[:2, 2] = (20, 20)  # lands on rows 30..50, cols 30..50
    # the image: the part there, its top quarter under a hat
    img = lab_canvas([(30, 50, 30, 50, yellow), (30, 35, 25, 55, brown)])
    fg = np.zeros((64, 64), bool)
    fg[30:50, 25:55] = True
    agree = colour_agreement(vis, seg, img, m, 20.0, reach=0)
    occ = occluded_share(vis, seg, img, m, fg, 20.0, reach=0)
    assert abs(agree - 0.75) < 1e-9 and abs(occ - 0.25) < 1e-9
    # the same quarter cut off, with background there: nothing hides it, nothing is excused
    img_cut = lab_canvas([(35, 50, 30, 50, yellow)])
    fg_cut = np.zeros((64, 64), bool)
    fg_cut[35:50, 30:50] = True
    assert abs(colour_agreement(vis, seg, img_cut, m, 20.0, reach=0) - 0.75) < 1e-9
    assert occluded_share(vis, seg, img_cut, m, fg_cut, 20.0, reach=0) == 0.0


@pytest.mark.parametrize("exemplar,target,part,seed", [
    ("openmoji/1F642.svg", "openmoji/1F920.svg", 0, None),   # face under a cowboy hat
    ("openmoji/1F468.svg", "openmoji/1F468-200D-1F373.svg", 2, 11),  # face under a toque, degraded
    ("openmoji/1F9D1.svg", "openmoji/1F9D1-200D-1F680.svg", 2, None),  # face in a helmet
])
def test_a_face_under_a_new_hat_is_reused(shared_data, exemplar: str, target: str, part: int,
                                          seed: int | None) -> None:
    ex, tg, img = shared_pair(shared_data, exemplar, target)
    if seed is not None:
        img = degrade(img, seed)
    out, rep = align(ex, img, backend="reference")
    m = next(m for m in rep.matches if m.path_index == part)
    assert m.agree < 0.8  # the plain test would have dropped it
    w, h = rep.size
    mine = path_mask(next(p for p in out.paths if p.id == m.path_id), w, h, pixel_affine(out, w, h))
    a_tg = pixel_affine(tg, w, h)
    assert max(mask_iou(mine, path_mask(p, w, h, a_tg)) for p in tg.paths) >= 0.5  # on a target shape
    # with the occlusion allowance off it is left out, for its agreement
    _, rep0 = align(ex, img, backend="reference", occluded_floor=1.0)
    assert part not in {m.path_index for m in rep0.matches}
    assert rep0.left_out[part].startswith("moved agreement")
