"""Components of a customized image: background removal, quantization, specks, bad input."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from skimage.draw import disk

from svgshade.align.components import find_components, prepare_image
from svgshade.errors import InputError


def _render(fn: str, size: int = 512) -> np.ndarray:
    resvg_py = pytest.importorskip("resvg_py")
    from PIL import Image

    b = resvg_py.svg_to_bytes(svg_path=fn, width=size, height=size, background="#ffffff")
    return np.asarray(Image.open(io.BytesIO(bytes(b))).convert("RGB"))


def _degrade(img: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0)
    x = x * rng.uniform(0.93, 1.07, 3) + rng.uniform(-8, 8, 3)
    x = np.clip(x + rng.normal(0, 4, x.shape), 0, 255).astype(np.uint8)
    _, enc = cv2.imencode(".jpg", np.ascontiguousarray(x[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 70])
    return cv2.imdecode(enc, cv2.IMREAD_COLOR)[..., ::-1]


@pytest.mark.parametrize("name,regions", [("twemoji/1f642.svg", 4), ("twemoji/1f648.svg", 13),
                                          ("openmoji/1F642.svg", 5)])
def test_rendered_emoji_regions_survive_noise_and_jpeg(shared_data, name: str, regions: int) -> None:
    img = _render(str(shared_data / name))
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
