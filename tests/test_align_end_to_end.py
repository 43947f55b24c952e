"""align() end to end on a real pair, provenance, the report picture, and bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from _pairs import shared_pair
from _raster_scenes import rect_path
from skimage.draw import disk

import svgshade
from svgshade.align import align
from svgshade.align.segments import exemplar_segments
from svgshade.errors import InputError
from svgshade.geometry import mask_iou, path_mask, pixel_affine
from svgshade.scene import Canvas, Path, Scene, Stroke


def test_real_pair_reuses_the_shared_paths(shared_data, tmp_path) -> None:
    # grinning -> grinning with big eyes (twemoji): face, mouth and teeth are shared in place
    ex, tg, img = shared_pair(shared_data, "twemoji/1f600.svg", "twemoji/1f603.svg")
    out, rep = align(ex, img, backend="reference")
    w, h = rep.size
    a = pixel_affine(ex, w, h)
    reused = [p for p in out.paths if p.attrs["data-source"].startswith("exemplar:")]
    assert len(reused) >= 3
    ids = {p.id for p in ex.paths} | {f"p{i}" for i in range(len(ex.paths))}
    tmasks = [path_mask(p, w, h, a) for p in tg.paths]
    good = 0
    for p in reused:
        assert p.id in ids and p.attrs["data-source"] == f"exemplar:{p.id}"
        good += max(mask_iou(path_mask(p, w, h, a), t) for t in tmasks) >= 0.5
    assert good >= 3
    for p in out.paths:
        assert p.attrs["data-source"] == "traced" or p.attrs["data-source"].startswith("exemplar:")
    # the aligned scene looks like the target: far closer than a blank canvas
    target = exemplar_segments(tg, w, h, "polygon").image
    mine = exemplar_segments(out, w, h, "polygon").image
    assert ((mine - target) ** 2).mean() < 0.2 * ((1.0 - target) ** 2).mean()
    # the report: json-able and a picture
    d = rep.to_dict()
    assert len(d["matches"]) == len(rep.matches) and d["order"] == [p.id for p in out.paths]
    png = rep.save_picture(tmp_path / "match.png")
    from PIL import Image

    assert Image.open(png).size == (2 * w + 4, h)
    # provenance survives save_svg / load_svg
    svgshade.save_svg(out, tmp_path / "initial.svg")
    back = svgshade.load_svg(tmp_path / "initial.svg")
    assert [p.attrs.get("data-source") for p in back.paths] == [p.attrs["data-source"] for p in out.paths]


def _flat_scene(paths: list[Path]) -> Scene:
    return Scene(canvas=Canvas(100.0, 100.0, (0.0, 0.0, 100.0, 100.0)), paths=paths)


def _square(x0: float, y0: float, s: float, rgb: tuple, **kw) -> Path:
    return rect_path(x0, y0, s, s, rgb, **kw)


def _two_squares_image(shift: int = 0) -> np.ndarray:
    img = np.full((200, 200, 3), 255, np.uint8)
    img[40 + shift:100 + shift, 40:100] = (220, 40, 40)
    img[120:170, 110 + shift:160 + shift] = (40, 40, 220)
    return img


def test_moved_squares_follow_the_image() -> None:
    ex = _flat_scene([_square(20, 20, 30, (0.86, 0.16, 0.16)), _square(55, 60, 25, (0.16, 0.16, 0.86))])
    out, rep = align(ex, _two_squares_image(shift=10), backend="polygon", size=200)
    assert [p.id for p in out.paths] == ["p0", "p1"] and not rep.traced
    xy0 = out.paths[0].points.numpy()
    assert np.allclose(xy0.min(0), [20, 25], atol=1.0)  # moved down 10 px = 5 units
    xy1 = out.paths[1].points.numpy()
    assert np.allclose(xy1.min(0), [60, 60], atol=1.0)


def test_exemplar_with_zero_paths_traces_everything() -> None:
    out, rep = align(_flat_scene([]), _two_squares_image(), backend="polygon")
    assert len(out.paths) == 2 and all(p.attrs["data-source"] == "traced" for p in out.paths)
    assert rep.warnings


def test_stroke_only_exemplar_gives_a_sensible_result() -> None:
    stroke = Stroke(color=torch.tensor([0.86, 0.16, 0.16, 1.0]), width=torch.tensor(4.0))
    ex = _flat_scene([_square(20, 20, 30, None, stroke=stroke)])
    out, rep = align(ex, _two_squares_image(), backend="polygon")
    assert len(out.paths) >= 1
    assert all(p.attrs["data-source"] in ("traced", "exemplar:p0") for p in out.paths)


def test_bad_input_is_a_clear_error() -> None:
    ex = _flat_scene([_square(20, 20, 30, (0.86, 0.16, 0.16))])
    with pytest.raises(InputError):
        align(ex, np.full((64, 64, 3), 255, np.uint8), backend="polygon")  # no foreground
    with pytest.raises(InputError):
        align(ex, np.full((64, 64, 3), 90, np.uint8), backend="polygon")  # one flat colour
    with pytest.raises(InputError):
        align("exemplar.svg", _two_squares_image())  # type: ignore[arg-type]
    with pytest.raises(InputError):
        align(ex, _two_squares_image(), backend="polygon", colors="rainbow")
    with pytest.raises(InputError):
        align(ex, _two_squares_image(), backend="vulkan")
    with pytest.raises(InputError):
        align(ex, _two_squares_image(), nonsense=1)


def test_huge_image_is_handled() -> None:
    ex = _flat_scene([_square(20, 20, 30, (0.86, 0.16, 0.16))])
    img = np.full((2500, 2500, 3), 255, np.uint8)
    rr, cc = disk((1250, 1250), 600)
    img[rr, cc] = (220, 40, 40)
    out, rep = align(ex, img, backend="polygon")
    assert rep.size == (224, 224) and len(out.paths) >= 1


def test_polygon_segments_agree_with_the_reference_rasterizer(shared_data) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = svgshade.load_svg(shared_data / "twemoji/1f648.svg")
    ref = exemplar_segments(sc, 96, 96, "reference")
    poly = exemplar_segments(sc, 96, 96, "polygon")
    assert ref.backend == "reference"
    assert (ref.ids == poly.ids).mean() > 0.99
