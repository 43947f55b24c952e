"""Parts that move with what holds them: align()'s follow_container step on a real pair, where a
head-only exemplar comes back as a smaller head on a body (fluent-emoji-flat's woman -> woman
scientist) and the eyes' own matches fail while the head's succeeds."""

from __future__ import annotations

import numpy as np
import pytest
from _pairs import shared_pair

import svgshade
from svgshade.align import align
from svgshade.evaluation.degrade import degrade
from svgshade.geometry import mask_iou, path_mask, pixel_affine


def _good_reuses(out: svgshade.Scene, rep, target: svgshade.Scene) -> dict[int, float]:
    """Exemplar index -> best IoU of its reused path with any target path, at the working size."""
    w, h = rep.size
    a_out, a_tg = pixel_affine(out, w, h), pixel_affine(target, w, h)
    tmasks = [path_mask(p, w, h, a_tg) for p in target.paths]
    by_id = {p.id: p for p in out.paths}
    return {m.path_index: max(mask_iou(path_mask(by_id[m.path_id], w, h, a_out), t) for t in tmasks)
            for m in rep.matches}


@pytest.mark.parametrize("seed", [None, 70])
def test_eye_parts_move_with_the_scaled_head(shared_data, seed: int | None) -> None:
    ex, tg, img = shared_pair(shared_data, "fluent-emoji-flat/woman.svg",
                              "fluent-emoji-flat/woman-scientist.svg")
    if seed is not None:
        img = degrade(img, seed)
    out, rep = align(ex, img, backend="reference")
    followed = [m for m in rep.matches if m.method.startswith("with-")]
    assert len(followed) >= 3
    iou = _good_reuses(out, rep, tg)
    for m in followed:
        # each followed part moved by the transform of the part holding it, in the user space
        assert m.agree >= 0.95 and not np.allclose(m.transform, np.eye(3))
    right = [m.path_index for m in followed if iou[m.path_index] >= 0.5]
    assert len(right) >= 3
    # without the step those parts are not reused at all
    out0, rep0 = align(ex, img, backend="reference", follow_container=False)
    assert not any(m.method.startswith("with-") for m in rep0.matches)
    assert not set(right) & {m.path_index for m in rep0.matches}


def test_a_part_gone_from_the_moved_holder_stays_out() -> None:
    """The holder's motion is a hypothesis for its parts, tested per part: a part whose pixels, so
    moved, land on other colours (it was painted over) is not brought back."""
    from _raster_scenes import rect_path

    from svgshade.scene import Canvas, Scene

    grey, red, blue = (0.55, 0.55, 0.6, 1.0), (0.9, 0.15, 0.1, 1.0), (0.1, 0.2, 0.9, 1.0)
    ex = Scene(canvas=Canvas(100.0, 100.0, (0.0, 0.0, 100.0, 100.0)),
               paths=[rect_path(10, 10, 60, 60, grey), rect_path(20, 20, 20, 20, red),
                      rect_path(45, 45, 15, 15, blue)])
    for i, p in enumerate(ex.paths):
        p.id = f"s{i}"
    img = np.full((200, 200, 3), 255, np.uint8)  # the holder moved by (+40, +40) px, the red part gone
    img[60:180, 60:180] = (140, 140, 153)
    img[130:160, 130:160] = (25, 51, 230)
    out, rep = align(ex, img, backend="reference")
    by = {m.path_index: m for m in rep.matches}
    assert 0 in by and not np.allclose(by[0].transform, np.eye(3))
    assert 1 not in by


def test_a_part_left_out_moves_as_a_reused_neighbour_moved() -> None:
    """``follow_any``: parts move together without one holding the other. An ear beside a head,
    both scaled 0.6 and moved, the ear now touching a new scarf of its colour (one component, so
    its own registration fails ``min_fit``). The head's motion, tried on the ear, agrees: the ear
    comes back where it is, not only when a container or a motion group carries it."""
    from _raster_scenes import rect_path

    from svgshade.raster.forward import render_array
    from svgshade.scene import Canvas, Scene

    yellow, orange, blue = (0.98, 0.8, 0.2, 1.0), (0.9, 0.5, 0.1, 1.0), (0.2, 0.3, 0.8, 1.0)
    canvas = Canvas(100.0, 100.0, (0.0, 0.0, 100.0, 100.0))
    ex = Scene(canvas=canvas, paths=[rect_path(30, 30, 40, 40, yellow), rect_path(22, 42, 8, 14, orange),
                                     rect_path(40, 72, 20, 20, blue)])
    for i, p in enumerate(ex.paths):
        p.id = f"s{i}"
    moved = Scene(canvas=canvas, paths=[rect_path(14, 14, 24, 24, yellow),  # 0.6 x, then -4 units
                                        rect_path(9.2, 21.2, 4.8, 8.4, orange),
                                        rect_path(4, 29.6, 10, 30, orange),  # the scarf, touching the ear
                                        rect_path(40, 72, 20, 20, blue)])
    img = (np.clip(render_array(moved, 200, 200, background=(1, 1, 1))[..., :3], 0, 1) * 255).astype(np.uint8)
    out, rep = align(ex, img, backend="reference", follow_any=True)
    by = {m.path_index: m for m in rep.matches}
    assert 1 in by and by[1].method == "with-part:0" and by[1].agree >= 0.95
    assert np.allclose(by[1].transform, by[0].transform)
    w, h = rep.size
    ear = path_mask(out.paths[[p.id for p in out.paths].index("s1")], w, h, pixel_affine(out, w, h))
    assert mask_iou(ear, path_mask(moved.paths[1], w, h, pixel_affine(moved, w, h))) >= 0.7
    # without it (the default) the ear is left out: it has no container and no motion group
    _, rep0 = align(ex, img, backend="reference")
    assert 1 not in {m.path_index for m in rep0.matches}
    assert rep0.left_out[1].startswith("fit ")
