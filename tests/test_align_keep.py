"""The in-place evidence of align(): per-pixel colour agreement, colour spill, and the paths it
keeps where they stand (unmatched ones, faint overlays) or drops (reshaped parts)."""

from __future__ import annotations

import numpy as np
from _lab import lab_canvas
from _raster_scenes import rect_path

from svgshade.align import align
from svgshade.align.evidence import colour_agreement, colour_spill
from svgshade.scene import Canvas, Path, Scene


def _scene(paths: list[Path]) -> Scene:
    return Scene(canvas=Canvas(100.0, 100.0, (0.0, 0.0, 100.0, 100.0)), paths=paths)


def _square(x0: float, y0: float, s: float, rgba: tuple) -> Path:
    return rect_path(x0, y0, s, s, rgba)


def test_agreement_follows_a_known_translation() -> None:
    red = (0.9, 0.1, 0.1)
    seg = lab_canvas([(10, 20, 10, 30, red)])
    img = lab_canvas([(15, 25, 17, 37, red)])  # moved by (+7, +5)
    vis = np.zeros((64, 64), bool)
    vis[10:20, 10:30] = True
    m = np.eye(3)
    m[:2, 2] = (7, 5)
    assert colour_agreement(vis, seg, img, m, 20.0) == 1.0
    # in place only the overlap of the two boxes agrees (with 1 px of slack): 6 of 10 rows, 14 of 20 cols
    inplace = colour_agreement(vis, seg, img, np.eye(3), 20.0, reach=0)
    assert abs(inplace - (5 * 13) / 200) < 1e-9
    # moved off the frame: every pixel disagrees
    m[:2, 2] = (100, 0)
    assert colour_agreement(vis, seg, img, m, 20.0) == 0.0


def test_agreement_reach_tolerates_a_one_pixel_offset_of_a_thin_line() -> None:
    black = (0.0, 0.0, 0.0)
    seg = lab_canvas([(30, 31, 5, 60, black)])
    img = lab_canvas([(31, 32, 5, 60, black)])
    vis = np.zeros((64, 64), bool)
    vis[30, 5:60] = True
    assert colour_agreement(vis, seg, img, np.eye(3), 20.0, reach=0) == 0.0
    assert colour_agreement(vis, seg, img, np.eye(3), 20.0, reach=1) == 1.0


def test_spill_measures_a_grown_part_and_not_an_unchanged_one() -> None:
    red = (0.9, 0.1, 0.1)
    seg = lab_canvas([(20, 30, 20, 30, red)])
    vis = np.zeros((64, 64), bool)
    vis[20:30, 20:30] = True
    same = colour_spill(vis, seg, lab_canvas([(20, 30, 20, 30, red)]), np.eye(3), 20.0)
    grown = colour_spill(vis, seg, lab_canvas([(16, 34, 16, 34, red)]), np.eye(3), 20.0)
    assert same == 0.0
    assert grown == 1.0  # the whole 2 px band around it is red in the image only
    # the band inside the path's own (hidden) shape does not count
    full = np.zeros((64, 64), bool)
    full[16:34, 16:34] = True
    assert colour_spill(vis, seg, lab_canvas([(16, 34, 16, 34, red)]), np.eye(3), 20.0, full) == 0.0


def _image(boxes: list[tuple[int, int, int, int, tuple]], size: int = 100) -> np.ndarray:
    img = np.full((size, size, 3), 255, np.uint8)
    for y0, y1, x0, x1, rgb in boxes:
        img[y0:y1, x0:x1] = rgb
    return img


def test_an_unmatched_path_still_in_place_is_kept() -> None:
    ex = _scene([_square(20, 20, 30, (0.86, 0.16, 0.16, 1.0)), _square(60, 60, 20, (0.16, 0.16, 0.86, 1.0))])
    img = _image([(20, 50, 20, 50, (220, 40, 40)), (60, 80, 60, 80, (40, 40, 220))])
    # no in-place pass and a threshold no dual-softmax entry can reach: nothing matches by descriptor
    kw = dict(backend="polygon", size=100, in_place=False, threshold=1.01)
    out, rep = align(ex, img, **kw)
    assert [p.attrs["data-source"] for p in out.paths] == ["exemplar:p0", "exemplar:p1"]
    assert all(m.method == "kept" for m in rep.matches)
    assert np.allclose(out.paths[0].points.numpy(), ex.paths[0].points.numpy())
    off, _ = align(ex, img, keep_agree=1.01, **kw)  # the keep rule off: both are traced instead
    assert all(p.attrs["data-source"] == "traced" for p in off.paths)


def test_a_faint_overlay_stays_only_where_its_render_still_agrees() -> None:
    shadow = _square(20, 20, 15, (0.0, 0.0, 0.0, 0.25))
    ex = _scene([_square(20, 20, 30, (0.86, 0.16, 0.16, 1.0)), shadow])
    dark = tuple(int(0.75 * c) for c in (220, 40, 40))
    out, rep = align(ex, _image([(20, 50, 20, 50, (220, 40, 40)), (20, 35, 20, 35, dark)]),
                     backend="polygon", size=100)
    assert "exemplar:p1" in [p.attrs["data-source"] for p in out.paths]
    assert {m.path_index: m.method for m in rep.matches}[1] == "kept-hidden"
    # the red square has gone to the far corner: the overlay would now lie on white
    out2, _ = align(ex, _image([(65, 95, 65, 95, (220, 40, 40))]), backend="polygon", size=100)
    assert "exemplar:p1" not in [p.attrs["data-source"] for p in out2.paths]


def test_a_reshaped_part_is_traced_not_reused() -> None:
    ex = _scene([_square(40, 40, 10, (0.86, 0.16, 0.16, 1.0))])
    img = _image([(30, 60, 30, 60, (220, 40, 40))])  # same place and colour, three times the size
    out, rep = align(ex, img, backend="polygon", size=100)
    assert [p.attrs["data-source"] for p in out.paths] == ["traced"]
    kept, _ = align(ex, img, backend="polygon", size=100, max_spill=1.0)
    assert "exemplar:p0" in [p.attrs["data-source"] for p in kept.paths]
