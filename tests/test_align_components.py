"""Components of a customized image: background removal, quantization, specks, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _resvg import resvg_over_white
from skimage.draw import disk

from svgshade.align.components import ComponentOptions, find_components, prepare_image
from svgshade.errors import InputError
from svgshade.evaluation.degrade import degrade
from svgshade.foreground import foreground
from svgshade.lab import to_lab


@pytest.mark.parametrize("name,regions", [("twemoji/1f642.svg", 4), ("twemoji/1f648.svg", 13),
                                          ("openmoji/1F642.svg", 5)])
def test_rendered_emoji_regions_survive_noise_and_jpeg(shared_data, name: str, regions: int) -> None:
    pytest.importorskip("resvg_py")
    img = resvg_over_white(str(shared_data / name))
    assert find_components(img).n == regions
    for seed in (0, 1):
        c = find_components(degrade(img, seed))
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


def _fg(img: np.ndarray, pale: bool, size: int = 224) -> np.ndarray:
    rgb, alpha = prepare_image(img, size, size)
    return foreground(rgb, alpha, to_lab(rgb), ComponentOptions(pale_parts=pale))


def test_pale_part_next_to_the_background_is_figure(shared_data) -> None:
    """fluent-emoji-flat's woman scientist wears a #f4f4f4 lab coat whose hem is on the white
    background: Delta E 4 from it, well inside the background tolerance, so the border flood
    runs straight into the coat."""
    pytest.importorskip("resvg_py")
    clean = resvg_over_white(str(shared_data / "fluent-emoji-flat/woman-scientist.svg"))
    rgb, _ = prepare_image(clean, 224, 224)
    coat = np.linalg.norm(to_lab(rgb) - to_lab(np.full(3, 0xF4 / 255, np.float32)), axis=-1) < 1.0
    white = np.linalg.norm(to_lab(rgb) - np.array([100.0, 0, 0]), axis=-1) < 1.0
    hem = cv2.dilate(coat.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & white
    assert coat.sum() > 2000 and hem.sum() > 100  # a large part, on the background
    coat = cv2.erode(coat.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=1).astype(bool)
    for img in (clean, degrade(clean, 0), degrade(clean, 1)):
        assert _fg(img, True)[coat].mean() > 0.97
        assert _fg(img, False)[coat].mean() < 0.05  # the single wide flood takes it


def _pale_scene() -> np.ndarray:
    img = np.full((512, 512, 3), 255, np.uint8)
    img[300:, 80:432] = 0xF4  # a pale coat cut by the bottom edge
    img[disk((180, 256), 100)] = (230, 160, 40)  # a head
    return img


def test_pale_parts_leave_rims_and_noise_to_the_background() -> None:
    for seed in range(3):  # blur, colour jitter, noise, JPEG: the evaluation's degradation
        fg = _fg(degrade(_pale_scene(), seed), True)
        assert fg[140:, 45:180].mean() > 0.97  # the coat, down to the border
        # no ring: nothing beyond a pixel of the drawn head and coat
        drawn = np.zeros((224, 224), bool)
        drawn[131:, 35:189] = True
        drawn[disk((79, 112), 44)] = True
        grown = cv2.dilate(drawn.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        assert not (fg & ~grown).any()
    # noise alone around a dark part: the second look adds nothing
    rng = np.random.default_rng(0)
    plain = np.clip(np.full((512, 512, 3), 250.0) + rng.normal(0, 4, (512, 512, 3)), 0, 255)
    plain[disk((256, 256), 120)] = (20, 20, 20)
    plain = degrade(plain.astype(np.uint8), 0)
    np.testing.assert_array_equal(_fg(plain, True), _fg(plain, False))


def test_pale_parts_are_steps_not_shading() -> None:
    """A shaded background (a vignette) is a slope from the border colour, not a part: the second
    look leaves it to the background rather than cutting the shading into parts."""
    yy, xx = np.mgrid[:512, :512]
    shade = 255 - 14 * (((yy - 256) ** 2 + (xx - 256) ** 2) / 256**2)
    img = np.repeat(shade[..., None], 3, 2)
    img[disk((256, 256), 80)] = (20, 20, 200)
    img = img.clip(0, 255).astype(np.uint8)
    for x in (img, degrade(img, 0)):
        np.testing.assert_array_equal(_fg(x, True), _fg(x, False))
