"""Shape and colour evidence in align(): recoloured parts stay in place, a part whose own component
fits it is not mistaken for a reshaped one, a moved part may not leave the part it sits in, and the
image's global colour shift is fitted before the colour tests."""

from __future__ import annotations

import numpy as np
from _raster_scenes import rect_path as _rect
from _raster_scenes import scene

from svgshade.align import align
from svgshade.align.components import find_components
from svgshade.align.evidence import colour_calibration, edge_support
from svgshade.align.frame import container
from svgshade.align.keep import recolored_in_place
from svgshade.align.segments import exemplar_segments
from svgshade.lab import to_lab
from svgshade.scene import Scene


def _scene(paths: list) -> Scene:
    return scene(paths, 100, 100)


def _image(boxes: list[tuple[int, int, int, int, tuple]], size: int = 100) -> np.ndarray:
    img = np.full((size, size, 3), 255, np.uint8)
    for y0, y1, x0, x1, rgb in boxes:
        img[y0:y1, x0:x1] = rgb
    return img


RED = (0.86, 0.16, 0.16, 1.0)
BLUE = (0.16, 0.16, 0.86, 1.0)
NO_MATCH = dict(backend="polygon", size=100, threshold=1.01)  # no descriptor match can pass


def _sources(scene: Scene) -> list[str]:
    return [p.attrs["data-source"] for p in scene.paths]


def test_a_recoloured_part_stays_in_place() -> None:
    ex = _scene([_rect(20, 20, 30, 30, RED), _rect(60, 60, 20, 20, BLUE)])
    img = _image([(20, 50, 20, 50, (40, 180, 60)), (60, 80, 60, 80, (40, 40, 220))])  # red -> green
    out, rep = align(ex, img, **NO_MATCH)
    methods = {m.path_index: m.method for m in rep.matches}
    assert methods[0].startswith("recolored")
    assert "exemplar:p0" in _sources(out)
    moved = next(p for p in out.paths if p.attrs["data-source"] == "exemplar:p0")
    assert np.allclose(moved.points.numpy(), ex.paths[0].points.numpy())
    off, _ = align(ex, img, recolor_iou=0.0, **NO_MATCH)  # the rule off: the green square is traced
    assert "exemplar:p0" not in _sources(off)
    assert _sources(off).count("traced") == 1


def test_parts_recoloured_into_one_region_stay_in_place_together() -> None:
    ex = _scene([_rect(20, 20, 20, 40, RED), _rect(40, 20, 20, 40, (0.95, 0.6, 0.1, 1.0))])
    merged = _image([(20, 60, 20, 60, (30, 30, 30))])  # both now black: one component
    out, rep = align(ex, merged, **NO_MATCH)
    assert {m.path_index for m in rep.matches if m.method.startswith("recolored")} == {0, 1}
    assert "traced" not in _sources(out)
    # the black block 15 px to the right no longer lies where the parts are: nothing is kept
    shifted, _ = align(ex, _image([(20, 60, 35, 75, (30, 30, 30))]), **NO_MATCH)
    assert "exemplar:p0" not in _sources(shifted) and "exemplar:p1" not in _sources(shifted)


def test_recolored_in_place_needs_the_parts_to_tile_the_component() -> None:
    ex = _scene([_rect(20, 20, 20, 20, RED)])
    segs = exemplar_segments(ex, 100, 100, "polygon")
    valid = np.ones(1, bool)
    tight = find_components(_image([(20, 40, 20, 40, (40, 180, 60))]), 100, 100)
    big = find_components(_image([(20, 60, 20, 60, (40, 180, 60))]), 100, 100)  # 4x the part
    assert recolored_in_place(segs.ids, valid, tight, 0.85, 0.8) == [(0, [0])]
    assert recolored_in_place(segs.ids, valid, big, 0.85, 0.8) == []


def test_a_part_whose_own_component_fits_it_is_not_a_reshaped_one() -> None:
    # a dark wheel on a body that turned dark grey: the wheel's surroundings now have nearly its
    # colour (spill), but the wheel's own component still has exactly its shape
    ex = _scene([_rect(20, 20, 60, 50, RED), _rect(40, 40, 12, 12, (0.12, 0.12, 0.12, 1.0))])
    img = _image([(20, 70, 20, 80, (85, 85, 85)), (40, 52, 40, 52, (30, 30, 30))])
    out, rep = align(ex, img, backend="polygon", size=100)
    assert "exemplar:p1" in _sources(out)
    spill = {m.path_index: m.spill for m in rep.matches}[1]
    assert spill > 0.5  # the old rule alone would have dropped it
    strict, _ = align(ex, img, backend="polygon", size=100, spill_fit=1.01)
    assert "exemplar:p1" not in _sources(strict)


def test_container_is_the_smallest_earlier_path_holding_the_part() -> None:
    masks = {}
    for k, (y0, y1, x0, x1) in enumerate([(0, 100, 0, 100), (20, 80, 20, 80), (40, 50, 40, 50),
                                          (45, 60, 45, 60), (85, 95, 85, 95)]):
        m = np.zeros((100, 100), bool)
        m[y0:y1, x0:x1] = True
        masks[k] = m
    full = masks.__getitem__
    assert container(2, full) == 1  # the inner square, not the frame
    assert container(1, full) == 0
    assert container(0, full) is None
    assert container(3, full) == 1  # path 2 holds only a ninth of it
    assert container(4, full) == 0  # outside square 1


def test_a_part_may_not_leave_the_part_it_sits_in() -> None:
    eye = _rect(40, 40, 10, 10, (0.1, 0.1, 0.1, 1.0))
    ex = _scene([_rect(20, 20, 60, 60, RED), eye])
    img = _image([(20, 80, 20, 80, (220, 40, 40)), (84, 94, 84, 94, (25, 25, 25))])  # eye outside the face
    loose, rep = align(ex, img, backend="polygon", size=100, container_share=0.0)
    assert "exemplar:p1" in _sources(loose)  # without the rule the eye is moved onto the dark blob
    assert not np.allclose(rep.matches[[m.path_index for m in rep.matches].index(1)].transform, np.eye(3))
    out, _ = align(ex, img, backend="polygon", size=100)
    assert "exemplar:p1" not in _sources(out)
    assert _sources(out) == ["exemplar:p0", "traced"]


def test_colour_calibration_recovers_a_known_gain_and_offset() -> None:
    rng = np.random.default_rng(3)
    ex = np.repeat(np.repeat(rng.uniform(0.1, 0.9, (8, 8, 3)), 8, 0), 8, 1).astype(np.float32)
    g, o = np.array([1.06, 0.95, 1.02]), np.array([-0.03, 0.02, 0.01])
    img = np.clip(ex * g + o + rng.normal(0, 0.01, ex.shape), 0, 1).astype(np.float32)
    mask = np.ones(ex.shape[:2], bool)
    img[:16, :16] = (0.1, 0.9, 0.1)  # a recoloured part: not part of the fit
    g_fit, o_fit = colour_calibration(ex, img, mask)
    assert np.abs(g_fit - g).max() < 0.03 and np.abs(o_fit - o).max() < 0.02
    # too few agreeing pixels: identity, never a guess
    g0, o0 = colour_calibration(ex, img, np.zeros_like(mask))
    assert np.array_equal(g0, np.ones(3)) and np.array_equal(o0, np.zeros(3))


def test_calibration_lets_a_shifted_palette_stay_in_place() -> None:
    ex = _scene([_rect(20, 20, 30, 30, RED), _rect(60, 60, 20, 20, BLUE)])
    # the whole image 0.8x + 0.02: Delta E 16-18 from the exemplar, beyond the tolerances used here
    shifted = _image([(20, 50, 20, 50, (180, 38, 38)), (60, 80, 60, 80, (38, 38, 180))])
    tight = dict(recolor_iou=0.0, agree_delta_e=12.0, in_place_delta_e=12.0, **NO_MATCH)
    out, rep = align(ex, shifted, **tight)
    assert _sources(out) == ["exemplar:p0", "exemplar:p1"]
    assert all(m.method.startswith("in-place") for m in rep.matches)
    raw, _ = align(ex, shifted, calibrate=False, **tight)
    assert _sources(raw) == ["traced", "traced"]


def test_a_part_inside_a_dropped_stray_is_handled() -> None:
    # the eye leaves the face and is dropped; its pupil (whose container is the eye) must not trip
    # over the dropped entry (a crash found on fluent person -> astronaut)
    light = (0.55, 0.75, 0.95, 1.0)
    pupil = _rect(26, 26, 8, 8, (0.1, 0.1, 0.1, 1.0))
    ex = _scene([_rect(10, 10, 50, 50, RED), _rect(20, 20, 20, 20, light), pupil])
    img = _image([(10, 60, 10, 60, (220, 40, 40)), (70, 90, 70, 90, (140, 190, 242)),
                  (76, 84, 76, 84, (25, 25, 25))])
    out, rep = align(ex, img, backend="polygon", size=100)
    methods = {m.path_index: m.method for m in rep.matches}
    assert methods[0].startswith("in-place") and 1 not in methods
    assert _sources(out)[0] == "exemplar:p0"


def test_a_recoloured_part_takes_its_regions_colour() -> None:
    ex = _scene([_rect(20, 20, 30, 30, RED), _rect(60, 60, 20, 20, BLUE)])
    img = _image([(20, 50, 20, 50, (40, 180, 60)), (60, 80, 60, 80, (40, 40, 220))])  # red -> green
    out, _ = align(ex, img, **NO_MATCH)
    moved = next(p for p in out.paths if p.attrs["data-source"] == "exemplar:p0")
    assert np.allclose(moved.fill.numpy()[:3], np.array([40, 180, 60]) / 255, atol=0.03)
    kept = next(p for p in out.paths if p.attrs["data-source"] == "exemplar:p1")
    assert np.allclose(kept.fill.numpy(), BLUE)  # an in-place part keeps the exemplar's fill


def test_a_component_its_claimants_barely_cover_is_traced_too() -> None:
    # an orange block with a yellow patch in its corner; the image: one big yellow block with the
    # same corner. The patch stays in place on the yellow component, the orange block is dropped
    # (another colour, another size), and the rest of the yellow block must not vanish with it
    ex = _scene([_rect(10, 10, 30, 30, (0.95, 0.55, 0.1, 1.0)), _rect(10, 10, 8, 8, (0.98, 0.85, 0.2, 1.0))])
    img = _image([(10, 90, 10, 90, (250, 217, 51))])
    out, rep = align(ex, img, **NO_MATCH)
    assert {m.path_index for m in rep.matches} == {1}
    assert rep.left_out == {0: "no match"}
    assert _sources(out) == ["traced", "exemplar:p1"]  # the traced block beneath the patch
    seg = exemplar_segments(out, 100, 100, "polygon")
    assert (seg.ids >= 0).sum() >= 0.95 * 80 * 80
    off, _ = align(ex, img, claim_cover=0.0, leftover_share=0.0, **NO_MATCH)  # both rules off:
    assert _sources(off) == ["exemplar:p1"]  # only the patch is left
    # the leftover rule alone traces what the patch leaves of the block (residual.split_leftovers)
    piece, rep = align(ex, img, claim_cover=0.0, **NO_MATCH)
    assert sorted(_sources(piece)) == ["exemplar:p1", "traced"] and list(rep.pieces.values()) == [0]
    seg = exemplar_segments(piece, 100, 100, "polygon")
    assert (seg.ids >= 0).sum() >= 0.95 * 80 * 80


def test_the_report_says_why_each_path_was_left_out() -> None:
    # a block hidden under a later one but for 2 px, and a block whose image part moved 15 px
    ex = _scene([_rect(20, 20, 30, 30, RED), _rect(20, 20, 30, 28, BLUE), _rect(60, 60, 20, 20, RED)])
    img = _image([(20, 50, 20, 50, (40, 40, 220)), (60, 80, 75, 95, (220, 40, 40))])
    _, rep = align(ex, img, backend="polygon", size=100, accept_agree=1.01, keep_agree=1.01,
                   min_visible=100, keep_hidden=False)
    assert set(rep.left_out) == set(rep.unmatched_paths)
    assert rep.left_out[0] == "60 visible px < min_visible"
    assert rep.left_out[2].startswith("moved agreement")  # found and moved, but held to agree > 1


def test_a_part_whose_outline_is_gone_is_not_kept_in_place() -> None:
    # a hand of nearly the face's colour over the face; the image shows the face alone. Every
    # pixel of the hand "agrees" (Delta E < 30), but the step between hand and face is gone
    # (Delta E 14); an unchanged blue block keeps the colour calibration honest
    skin, hand = (0.84, 0.62, 0.52, 1.0), (0.70, 0.47, 0.37, 1.0)
    ex = _scene([_rect(10, 10, 60, 80, skin), _rect(25, 30, 25, 30, hand), _rect(75, 10, 20, 80, BLUE)])
    face, blue = (10, 90, 10, 70, (214, 158, 133)), (10, 90, 75, 95, (41, 41, 219))
    out, rep = align(ex, _image([face, blue]), **NO_MATCH)
    assert rep.agree_in_place[1] > 0.9  # the colour evidence alone would keep it
    assert rep.left_out[1].startswith("outline gone")
    assert _sources(out) == ["exemplar:p0", "exemplar:p2"]
    kept, _ = align(ex, _image([face, blue]), min_edges=0.0, **NO_MATCH)  # the rule off: it stays
    assert _sources(kept) == ["exemplar:p0", "exemplar:p1", "exemplar:p2"]
    # the image showing the hand: its outline is there, it stays
    shown, _ = align(ex, _image([face, (30, 60, 25, 50, (178, 120, 94)), blue]), **NO_MATCH)
    assert _sources(shown) == ["exemplar:p0", "exemplar:p1", "exemplar:p2"]


def test_outlines_on_a_changed_part_are_no_evidence_either_way() -> None:
    # a black ring on an orange body; in the image the body turned black: the ring's edge to the
    # body is gone, but the body changed, so that says nothing about the ring
    ids = np.full((40, 40), -1)
    ids[5:35, 5:35] = 0
    ids[12:28, 12:28] = 1
    orange, black = to_lab(np.array([[[0.95, 0.55, 0.1]]]))[0, 0], to_lab(np.array([[[0.1, 0.1, 0.1]]]))[0, 0]
    seg = np.where((ids == 1)[..., None], black, orange).astype(np.float32)
    img = np.broadcast_to(black, seg.shape).astype(np.float32)
    support, n = edge_support(ids, 1, seg, img, np.array([True, True]))
    assert n > 0 and support == 0.0  # an unchanged body would mean the ring is gone
    assert edge_support(ids, 1, seg, img, np.array([False, True])) == (1.0, 0)  # a changed one: no samples
    assert edge_support(ids, 1, seg, seg, np.array([True, True]))[0] == 1.0  # the image as the exemplar


def test_a_recoloured_part_split_in_two_by_an_occluder_stays_in_place() -> None:
    # a red bar under a blue post: its visible segment is two pieces, and so is the image's region
    ex = _scene([_rect(10, 40, 80, 20, RED), _rect(45, 20, 10, 60, BLUE)])
    segs = exemplar_segments(ex, 100, 100, "polygon")
    valid = np.ones(2, bool)
    green = find_components(_image([(40, 60, 10, 90, (40, 180, 60)), (20, 80, 45, 55, (40, 40, 220))]),
                            100, 100)
    pairs = dict(recolored_in_place(segs.ids, valid, green, 0.85, 0.8))
    assert 0 in pairs and len(pairs[0]) == 2
    out, rep = align(ex, _image([(40, 60, 10, 90, (40, 180, 60)), (20, 80, 45, 55, (40, 40, 220))]),
                     **NO_MATCH)
    assert {m.path_index: m.method for m in rep.matches}[0].startswith("recolored")
    assert _sources(out).count("traced") == 0
    # repainted in two colours (green left, yellow right), the pieces are not one recoloured part
    two = find_components(_image([(40, 60, 10, 50, (40, 180, 60)), (40, 60, 50, 90, (230, 200, 40)),
                                  (20, 80, 45, 55, (40, 40, 220))]), 100, 100)
    assert 0 not in dict(recolored_in_place(segs.ids, valid, two, 0.85, 0.8))


def test_a_split_part_of_unchanged_colour_is_not_called_recoloured() -> None:
    # the same red bar under its post, still red: the pieces rule is for a colour that changed
    ex = _scene([_rect(10, 40, 80, 20, RED), _rect(45, 20, 10, 60, BLUE)])
    segs = exemplar_segments(ex, 100, 100, "polygon")
    red = find_components(_image([(40, 60, 10, 90, (219, 41, 41)), (20, 80, 45, 55, (40, 40, 220))]),
                          100, 100)
    seg_lab = to_lab(segs.image)
    assert 0 in dict(recolored_in_place(segs.ids, np.ones(2, bool), red, 0.85, 0.8))
    assert 0 not in dict(recolored_in_place(segs.ids, np.ones(2, bool), red, 0.85, 0.8, 18.0, seg_lab))
