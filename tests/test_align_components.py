"""Components of a customized image: background removal, quantization, specks, bad input."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest
from _resvg import resvg_over_white
from skimage.draw import disk

from svgshade.align.components import find_components, prepare_image
from svgshade.errors import InputError

REPO = Path(__file__).resolve().parents[1]


@functools.cache
def _eval_alignment():  # noqa: ANN202 - a module
    spec = importlib.util.spec_from_file_location("eval_alignment", REPO / "tools" / "eval_alignment.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _degrade(img: np.ndarray, seed: int) -> np.ndarray:
    """The evaluation's own degradation (tools/eval_alignment.py): what it measures is what is tested."""
    return _eval_alignment().degrade(img, seed)


@pytest.mark.parametrize("name,regions", [("twemoji/1f642.svg", 4), ("twemoji/1f648.svg", 13),
                                          ("openmoji/1F642.svg", 5)])
def test_rendered_emoji_regions_survive_noise_and_jpeg(shared_data, name: str, regions: int) -> None:
    pytest.importorskip("resvg_py")
    img = resvg_over_white(str(shared_data / name))
    assert find_components(img).n == regions
    for seed in (0, 1):
        c = find_components(_degrade(img, seed))
        big = int((c.area >= 30).sum())  # soft-edge slivers of a few px may remain at the frame
        assert big == regions


def _ring_image() -> np.ndarray:
    img = np.full((300, 300, 3), 255, np.uint8)
    rr, cc = disk((150, 150), 100)
    img[rr, cc] = (20, 20, 20)
    rr, cc = disk((150, 150), 80)
    img[rr, cc] = (255, 255, 255)  # white inside the figure
    rr, cc = disk((150, 150), 20)
    img[rr, cc] = (200, 30, 30)
    return img


def test_white_inside_the_figure_is_kept() -> None:
    c = find_components(_ring_image(), 224, 224)
    assert c.n == 3
    centre = c.labels[112, 112]
    inner_white = c.labels[112, 112 + 40]
    assert centre >= 0 and inner_white >= 0 and centre != inner_white
    assert c.lab[inner_white][0] > 95  # the white region, not background
    assert c.labels[2, 2] == -1


def test_alpha_channel_defines_the_foreground() -> None:
    rgba = np.zeros((200, 200, 4), np.uint8)
    rr, cc = disk((100, 100), 60)
    rgba[rr, cc] = (255, 255, 255, 255)  # a white disk on a transparent background
    c = find_components(rgba, 200, 200)
    assert c.n == 1
    assert abs(int(c.fg.sum()) - len(rr)) < 0.01 * len(rr)


def test_bad_images() -> None:
    with pytest.raises(InputError):
        find_components(np.full((64, 64, 3), 255, np.uint8))  # background only
    with pytest.raises(InputError):
        find_components(np.zeros((64, 64, 4), np.uint8))  # fully transparent
    with pytest.raises(InputError):
        find_components(np.zeros((64, 64, 5), np.uint8))
    with pytest.raises(InputError):
        find_components(np.full((8, 8, 3), np.nan, np.float32))
    with pytest.raises(InputError):
        find_components("not an image")  # type: ignore[arg-type]


def test_huge_image_is_resized_to_the_working_size() -> None:
    big = cv2.resize(_ring_image(), (3000, 3000), interpolation=cv2.INTER_NEAREST)
    rgb, alpha = prepare_image(big, 224, 224)
    assert rgb.shape == (224, 224, 3) and alpha is None
    assert find_components(big, 224, 224).n == 3
