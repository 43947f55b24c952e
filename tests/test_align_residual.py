"""The residual phase of align(): a kept component's pieces that its kept paths leave unexplained
are matched to the paths left without a match (a clock hand that turned and now touches the hand
that stayed, both one dark component), and pieces nobody takes leave the first match as it was."""

from __future__ import annotations

import cv2
import numpy as np
from _pairs import shared_pair
from _raster_scenes import rect_path

from svgshade.align import align
from svgshade.align.residual import leftover_pieces
from svgshade.geometry import mask_iou, path_mask, pixel_affine
from svgshade.scene import Canvas, Scene

FACE, HAND = (0.95, 0.8, 0.3, 1.0), (0.2, 0.2, 0.25, 1.0)


def _clock(minute: tuple[float, float, float, float]) -> Scene:
    """A face, an hour hand up from the centre (50, 50) and a minute hand as (x0, y0, w, h)."""
    paths = [rect_path(10, 10, 80, 80, FACE), rect_path(46, 18, 8, 34, HAND), rect_path(*minute, HAND)]
    for i, p in enumerate(paths):
        p.id = ("face", "hour", "minute")[i]
    return Scene(canvas=Canvas(100.0, 100.0, (0.0, 0.0, 100.0, 100.0)), paths=paths)


def _image(scene: Scene, size: int = 200) -> np.ndarray:
    img = np.full((size, size, 3), 255, np.uint8)
    k = size / 100.0
    for p in scene.paths:
        x0, y0 = (p.points.min(0).values * k).round().int().tolist()
        x1, y1 = (p.points.max(0).values * k).round().int().tolist()
        img[y0:y1, x0:x1] = (np.asarray(p.fill[:3]) * 255).round()
    return img


def _sources(out: Scene) -> list[str | None]:
    return [p.attrs.get("data-source") for p in out.paths]


def _minute_iou(out: Scene, rep, target: Scene) -> float:
    """IoU of the reused minute hand with the turned one (0 when it is not reused)."""
    w, h = rep.size
    mine = [p for p in out.paths if p.attrs.get("data-source") == "exemplar:minute"]
    if not mine:
        return 0.0
    return mask_iou(path_mask(mine[0], w, h, pixel_affine(out, w, h)),
                    path_mask(target.paths[2], w, h, pixel_affine(target, w, h)))


def test_a_turned_hand_touching_the_kept_one_is_matched_to_its_piece() -> None:
    ex = _clock((48, 46, 34, 8))  # pointing right, from the centre
    tg = _clock((46, 48, 8, 34))  # turned to point down: with the hour hand, one dark bar
    img = _image(tg)
    out, rep = align(ex, img, backend="reference")
    by = {m.path_index: m for m in rep.matches}
    assert by[1].method.startswith("in-place")
    assert 2 in by and not np.allclose(by[2].transform, np.eye(3))
    # the piece lacks the centre, where the hands overlap: the move fits what shows
    assert _minute_iou(out, rep, tg) >= 0.7
    # the report names the piece and the kept component it was cut from
    assert list(rep.pieces.values()) == by[1].components and by[2].components == list(rep.pieces)
    # without the phase the dark bar is the hour hand's alone, and the minute hand is lost
    out0, rep0 = align(ex, img, backend="reference", residual_split=False)
    assert 2 not in {m.path_index for m in rep0.matches}
    assert _minute_iou(out0, rep0, tg) < 0.5


def test_unclaimed_pieces_leave_the_first_match_unchanged() -> None:
    """A piece nobody takes stays in its component for the match: with no path left waiting (the
    hands did not move) the phase changes nothing, and the output equals the output without it.
    The bar is still a part no path explains, so the leftover rule traces it after registration
    (one new path on it, the hands' matches as they were); with that rule off too, nothing."""
    ex = _clock((48, 46, 34, 8))
    img = _image(_clock((48, 46, 34, 8)))
    img[100:180, 96:108] = (51, 51, 64)  # a new dark bar down from the centre, touching both hands
    for share in (0.0, None):
        kw = {} if share is None else {"leftover_share": share}
        out, rep = align(ex, img, backend="reference", **kw)
        out0, rep0 = align(ex, img, backend="reference", residual_split=False, **kw)
        assert [m.method for m in rep.matches] == [m.method for m in rep0.matches]
        assert rep.n_components == rep0.n_components
        assert rep.pieces == rep0.pieces
        assert _sources(out) == _sources(out0)
    assert rep.pieces == {rep.n_components - 1: rep.matches[1].components[0]}
    traced = [p for p in out.paths if p.attrs.get("data-source") == "traced"]
    assert len(traced) == 1
    w, h = rep.size
    bar = np.zeros((h, w), bool)
    bar[int(h * 0.56) + 1:int(h * 0.9) - 1, int(w * 0.48) + 2:int(w * 0.54) - 1] = True  # under the hands
    mine = path_mask(traced[0], w, h, pixel_affine(out, w, h))
    assert mine[bar].mean() > 0.95 and mine.sum() < 12 * 80 * (w / 200) ** 2  # the bar, not more


def test_leftover_pieces_drop_slivers_and_keep_parts() -> None:
    comp = np.zeros((60, 60), bool)
    comp[10:50, 10:20] = True  # the kept part
    comp[10:12, 20:50] = True  # a 2 px sliver along it
    comp[30:40, 20:45] = True  # a 10 px wide part that moved in
    kept = np.zeros_like(comp)
    kept[10:50, 10:20] = True
    pieces = leftover_pieces(comp, kept, reach=1, width=3, min_px=20)
    assert len(pieces) == 1
    want = np.zeros_like(comp)
    want[30:40, 21:45] = True
    assert mask_iou(pieces[0], want) > 0.9
    assert leftover_pieces(comp, comp, reach=1, width=3, min_px=20) == []


def test_the_turned_minute_hand_of_a_real_clock(shared_data) -> None:
    """twemoji's one o'clock -> two o'clock: the minute hand's image meets the hour hand kept in
    place; the phase reuses it on its counterpart (pairs_matches.tsv lists it, rigid)."""
    ex, tg, img = shared_pair(shared_data, "twemoji/1f550.svg", "twemoji/1f551.svg")

    def best_iou(residual: bool) -> float:
        out, rep = align(ex, img, backend="reference", residual_split=residual)
        w, h = rep.size
        a_out, a_tg = pixel_affine(out, w, h), pixel_affine(tg, w, h)
        mine = [p for p in out.paths if p.attrs.get("data-source") == f"exemplar:{ex.paths[3].id or 'p3'}"]
        if not mine:
            return 0.0
        return max(mask_iou(path_mask(mine[0], w, h, a_out), path_mask(t, w, h, a_tg)) for t in tg.paths)

    assert best_iou(True) >= 0.5
    assert best_iou(False) < 0.5


def test_a_head_the_kept_hands_leave_is_traced(shared_data) -> None:
    """twemoji's see-no-evil -> hear-no-evil monkey: the image's head and arms are one brown
    component; the arms kept in place claim it and cover more than half, so without the leftover
    rule the top of the head gets no path (the white canvas shows there). With it, the piece they
    leave is traced, and the aligned render comes much closer to the image."""
    from svgshade.pipeline import render_rgb

    ex, _tg, img = shared_pair(shared_data, "twemoji/1f648.svg", "twemoji/1f649.svg")

    def error(share: float) -> tuple[float, dict[int, int]]:
        out, rep = align(ex, img, backend="reference", leftover_share=share)
        w, _h = rep.size
        mine = render_rgb(out, w, backend="reference")
        ref = cv2.resize(img, mine.shape[1::-1], interpolation=cv2.INTER_AREA).astype(np.float32) / 255
        return float(((mine - ref) ** 2).mean()), rep.pieces

    on, pieces = error(0.005)
    off, none = error(0.0)
    assert pieces and not none
    assert on < 0.5 * off
