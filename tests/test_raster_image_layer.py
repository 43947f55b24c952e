"""Raster ``<image>`` layers (svgshade/raster/image_layer.py) against independent computations:
exact nearest blocks, PIL's bilinear resize, a Mitchell-Netravali kernel written out here in its
textbook piecewise form, OpenCV's warpAffine for rotations, exact edge areas, and resvg's
reference PNGs where ../shared/data/resvg-suite is present.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from svgshade.raster.image_layer import draw_image, premultiplied_texels
from svgshade.scene import ImageLayer

SUITE = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "resvg-suite").resolve()
IDENTITY_VIEW = (1.0, 0.0, 0.0)


def layer(pixels: np.ndarray, transform: tuple[float, ...], **kw: object) -> ImageLayer:
    return ImageLayer(np.asarray(pixels, np.uint8), tuple(float(t) for t in transform), **kw)  # type: ignore[arg-type]


def smooth_image(h: int, w: int, seed: int = 0) -> np.ndarray:
    """An opaque image of gentle gradients (so that resamplers with coarse position steps agree)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    out = np.empty((h, w, 4))
    for c in range(3):
        fx, fy, ph = rng.uniform(0.05, 0.2), rng.uniform(0.05, 0.2), rng.uniform(0, 6)
        out[..., c] = 127.5 + 100 * np.sin(fx * xx + fy * yy + ph)
    out[..., 3] = 255
    return np.round(out).astype(np.uint8)


def test_pixelated_checker_scaled_8x_is_exact_nearest_blocks() -> None:
    checker = np.array([[[255, 0, 0, 255], [0, 0, 255, 255]],
                        [[0, 255, 0, 255], [255, 255, 255, 128]]], np.uint8)
    for rendering in ("pixelated", "optimizeSpeed", "crisp-edges"):
        out = draw_image(layer(checker, (8, 0, 0, 8, 4, 8), rendering=rendering), 24, 32, IDENTITY_VIEW)
        want = np.zeros((32, 24, 4), np.float32)
        want[8:24, 4:20] = np.kron(premultiplied_texels(checker), np.ones((8, 8, 1)))
        np.testing.assert_array_equal(out, want)


def test_the_view_transform_scales_user_space() -> None:
    checker = np.array([[[255, 0, 0, 255], [0, 0, 255, 255]]], np.uint8)
    a = draw_image(layer(checker, (2, 0, 0, 2, 1, 1), rendering="pixelated"), 16, 12, (2.0, 2.0, 4.0))
    b = draw_image(layer(checker, (4, 0, 0, 4, 4, 6), rendering="pixelated"), 16, 12, IDENTITY_VIEW)
    np.testing.assert_array_equal(a, b)


def test_smooth_upscale_matches_pil_bilinear() -> None:
    from PIL import Image

    img = smooth_image(10, 13)
    s = 3
    out = draw_image(layer(img, (s, 0, 0, s, 0, 0), rendering="smooth"), 13 * s, 10 * s, IDENTITY_VIEW)
    # PIL's upscaling bilinear: centres at (i + 0.5)/s - 0.5, taps outside the image dropped and
    # renormalized, which for 2 taps is the edge texel repeated (as SpreadMode::Pad does)
    want = np.stack([np.asarray(Image.fromarray(img[..., c].astype(np.float32) / 255, "F")
                                .resize((13 * s, 10 * s), Image.Resampling.BILINEAR)) for c in range(4)], -1)
    np.testing.assert_allclose(out, want, atol=1e-6)


def mitchell(x: np.ndarray) -> np.ndarray:
    """The Mitchell-Netravali cubic with B = C = 1/3, piecewise as in the 1988 paper."""
    b = c = 1.0 / 3.0
    x = np.abs(x)
    k1 = ((12 - 9 * b - 6 * c) * x**3 + (-18 + 12 * b + 6 * c) * x**2 + (6 - 2 * b)) / 6
    k2 = ((-b - 6 * c) * x**3 + (6 * b + 30 * c) * x**2 + (-12 * b - 48 * c) * x + (8 * b + 24 * c)) / 6
    return np.where(x < 1, k1, np.where(x < 2, k2, 0.0))


def test_bicubic_is_mitchell_netravali_on_premultiplied_texels() -> None:
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (7, 9, 4)).astype(np.uint8)
    img[..., 3] = rng.choice([0, 90, 255], (7, 9))
    tex = premultiplied_texels(img).astype(np.float64)
    sx, sy, ox, oy = 2.7, 3.1, 1.3, 0.6
    w, h = 28, 25
    out = draw_image(layer(img, (sx, 0, 0, sy, ox, oy)), w, h, IDENTITY_VIEW)
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    u, v = (xx - ox) / sx, (yy - oy) / sy
    inside = (u >= 0.2) & (u <= 8.8) & (v >= 0.2) & (v <= 6.8)  # away from the anti-aliased edge
    want = np.zeros((h, w, 4))
    for j in range(-2, 9):
        for i in range(-2, 11):
            wgt = mitchell(u - (i + 0.5)) * mitchell(v - (j + 0.5))
            want += wgt[..., None] * tex[min(max(j, 0), 6), min(max(i, 0), 8)]
    want = np.maximum(want, 0)
    want[..., 3] = np.minimum(want[..., 3], 1)
    want[..., :3] = np.minimum(want[..., :3], want[..., 3:4])
    np.testing.assert_allclose(out[inside], want[inside], atol=2e-6)
    assert np.ptp(want[inside][:, 0]) > 0.5  # a test of texture, not of a flat colour


def test_premultiplied_filtering_keeps_transparent_colour_out() -> None:
    img = np.array([[[255, 0, 0, 0], [0, 0, 255, 255]]], np.uint8)  # invisible red beside blue
    for rendering in ("auto", "smooth"):
        out = draw_image(layer(img, (10, 0, 0, 10, 0, 0), rendering=rendering), 20, 10, IDENTITY_VIEW)
        assert out[..., 0].max() == 0.0
        assert out[5, 10, 2] == pytest.approx(out[5, 10, 3]) and 0.2 < out[5, 10, 3] < 0.8


def test_a_translation_samples_nearest() -> None:
    img = np.random.default_rng(1).integers(0, 256, (5, 6, 4)).astype(np.uint8)
    out = draw_image(layer(img, (1, 0, 0, 1, 2.5, 3.0)), 10, 10, IDENTITY_VIEW)
    # pixel (x, y) samples the texel under its centre: x + 0.5 - 2.5 = x - 2 → texel x - 2
    np.testing.assert_array_equal(out[3:8, 3:8], premultiplied_texels(img)[:, 1:6])
    np.testing.assert_allclose(out[3:8, 2], premultiplied_texels(img)[:, 0] * 0.5)  # half covered


def test_edge_coverage_is_the_covered_area() -> None:
    img = np.full((4, 4, 4), 255, np.uint8)
    # left edge at x = 2.25, right at 6.25, top at 1.75, bottom at 5.75 (multiples of 1/4: the
    # 4 x 4 sub-samples count the area exactly)
    out = draw_image(layer(img, (1, 0, 0, 1, 2.25, 1.75)), 9, 8, IDENTITY_VIEW)[..., 3]
    x = np.clip(np.minimum(np.arange(9) + 1, 6.25) - np.maximum(np.arange(9), 2.25), 0, 1)
    y = np.clip(np.minimum(np.arange(8) + 1, 5.75) - np.maximum(np.arange(8), 1.75), 0, 1)
    np.testing.assert_allclose(out, np.outer(y, x), atol=1e-7)


def test_opacity_scales_the_premultiplied_result() -> None:
    img = smooth_image(6, 6)
    full = draw_image(layer(img, (3.3, 0, 0, 2.9, 0.4, 0.7)), 24, 20, IDENTITY_VIEW)
    half = draw_image(layer(img, (3.3, 0, 0, 2.9, 0.4, 0.7), opacity=0.5), 24, 20, IDENTITY_VIEW)
    np.testing.assert_allclose(half, 0.5 * full, rtol=1e-6, atol=1e-7)
    none = draw_image(layer(img, (3.3, 0, 0, 2.9, 0.4, 0.7), opacity=0.0), 24, 20, IDENTITY_VIEW)
    assert not none.any()


def test_clip_rect_narrows_the_drawn_rectangle() -> None:
    img = smooth_image(8, 8)
    full = draw_image(layer(img, (4, 0, 0, 4, 0, 0)), 32, 32, IDENTITY_VIEW)
    clip = draw_image(layer(img, (4, 0, 0, 4, 0, 0), clip=(2.0, -1.0, 3.5, 20.0)), 32, 32, IDENTITY_VIEW)
    np.testing.assert_array_equal(clip[:, 8:22], full[:, 8:22])  # x in [2, 5.5) image px
    assert not clip[:, :8].any() and not clip[:, 22:].any()
    # clipped out entirely
    gone = draw_image(layer(img, (4, 0, 0, 4, 0, 0), clip=(9.0, 0.0, 1.0, 1.0)), 32, 32, IDENTITY_VIEW)
    assert not gone.any()


def _cv_affine(m: tuple[float, ...]) -> np.ndarray:
    """Our image → device map (pixel areas, centres at +0.5) as OpenCV's (centres at integers)."""
    a, b, c, d, e, f = m
    return np.array([[a, c, e + 0.5 * (a + c) - 0.5], [b, d, f + 0.5 * (b + d) - 0.5]])


@pytest.mark.parametrize("rendering,flag,tol,bad_max", [("smooth", "INTER_LINEAR", 2e-3, 0.0),
                                                          ("pixelated", "INTER_NEAREST", 1e-6, 0.01)])
def test_rotation_matches_opencv_warp_affine(rendering: str, flag: str, tol: float, bad_max: float) -> None:
    cv2 = pytest.importorskip("cv2")
    img = smooth_image(20, 24, seed=5)
    ang = math.radians(27.0)
    s = 1.7
    m = (s * math.cos(ang), s * math.sin(ang), -s * math.sin(ang), s * math.cos(ang), 22.3, 3.9)
    w, h = 64, 60
    out = draw_image(layer(img, m, rendering=rendering), w, h, IDENTITY_VIEW)
    tex = premultiplied_texels(img)
    want = cv2.warpAffine(tex, _cv_affine(m), (w, h), flags=getattr(cv2, flag),
                          borderMode=cv2.BORDER_REPLICATE)
    full = out[..., 3] == 1.0  # pixels wholly inside the rotated rectangle
    assert full.sum() > 1000
    bad = (np.abs(out[full] - want[full]) > tol).any(-1)
    assert bad.mean() <= bad_max, f"{bad.mean():.4f} of pixels differ"
    outside = out[..., 3] == 0.0
    assert outside.sum() > 500


@pytest.mark.parametrize("rendering", ["auto", "smooth", "pixelated"])
def test_flips_and_quarter_turns_move_pixels_exactly(rendering: str) -> None:
    img = np.random.default_rng(7).integers(0, 256, (6, 9, 4)).astype(np.uint8)
    w, h = 40, 40
    base = draw_image(layer(img, (3.5, 0, 0, 2.5, 3.25, 5.5), rendering=rendering), w, h, IDENTITY_VIEW)
    # x' = w - x: the mirror image of the canvas
    flip = draw_image(layer(img, (-3.5, 0, 0, 2.5, w - 3.25, 5.5), rendering=rendering), w, h, IDENTITY_VIEW)
    np.testing.assert_allclose(flip, base[:, ::-1], atol=2e-6)
    # (x, y) → (y, w - x) = a quarter turn of the canvas (the general, non-separable path)
    turn = draw_image(layer(img, (0, -3.5, 2.5, 0, 5.5, w - 3.25), rendering=rendering), w, h, IDENTITY_VIEW)
    np.testing.assert_allclose(turn, np.rot90(base), atol=2e-6)
    assert base[..., 3].sum() > 100


def test_general_path_equals_the_separable_one() -> None:
    from svgshade.raster import image_layer as il

    img = np.random.default_rng(8).integers(0, 256, (5, 7, 4)).astype(np.uint8)
    m = (2.3, 0.0, 0.0, 3.7, 1.6, 0.9)
    tex = premultiplied_texels(img)
    for kind in ("nearest", "bilinear", "bicubic"):
        a, b = np.zeros((24, 20, 4), np.float32), np.zeros((24, 20, 4), np.float32)
        il._draw_axis_aligned(a, tex, m, kind, (0.0, 0.0, 7.0, 5.0), (1, 19, 0, 20), 0.7)
        il._draw_general(b, tex, m, kind, (0.0, 0.0, 7.0, 5.0), (1, 19, 0, 20), 0.7)
        np.testing.assert_allclose(a, b, atol=2e-6)


def test_degenerate_transforms_draw_nothing() -> None:
    img = smooth_image(4, 4)
    nan = float("nan")
    for m in [(0, 0, 0, 0, 1, 1), (1, 2, 2, 4, 0, 0), (nan, 0, 0, 1, 0, 0), (1e30, 0, 0, 1e30, 0, 0)]:
        out = draw_image(layer(img, m), 8, 8, IDENTITY_VIEW)
        assert out.shape == (8, 8, 4) and np.isfinite(out).all()


def test_no_torch_import() -> None:
    import subprocess

    code = ("import sys, numpy as np; from svgshade.raster.image_layer import draw_image; "
            "from svgshade.scene import ImageLayer; "
            "im = ImageLayer(np.zeros((2, 2, 4), np.uint8), (1, 0, 0, 1, 0, 0)); "
            "draw_image(im, 4, 4, (1.0, 0.0, 0.0)); "
            "print('torch' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.stdout.strip() == "False"


# resvg's suite: these pass the project's criterion whole
WHOLE = [
    "structure/image/no-height",
    "structure/image/no-height-non-square",
    "structure/image/preserveAspectRatio=xMinYMin-meet",
    "structure/image/preserveAspectRatio=xMinYMin-slice",
    "structure/image/image-with-float-size-scaling",
    "structure/transform-origin/on-image",
]
# these differ only in their frame (a stroked rect 1 user unit inside the canvas: miter corners
# and exact stroke coverage belong to the stroker's tests); the criterion holds inside it
INSIDE_FRAME = [
    "structure/image/embedded-png",
    "structure/image/embedded-jpeg-luma",
    "structure/image/external-gif",
    "structure/image/external-webp",
    "structure/image/float-size",
    "structure/image/with-transform",
    "structure/image/raster-image-and-size-with-odd-numbers",
    "painting/image-rendering/high-quality",
    "masking/clip/simple-case",  # resvg ignores the deprecated `clip` property
]


def _suite_svg(name: str) -> Path:
    svg = SUITE / "tests" / f"{name}.svg"
    if not svg.is_file():
        pytest.skip("../shared/data/resvg-suite is not present (or the test is not in it)")
    return svg


@pytest.mark.parametrize("name", WHOLE)
def test_suite_image_tests_pass(name: str) -> None:
    from svgshade.evaluation.resvg_suite import run_one

    res = run_one(_suite_svg(name), "reference", None, name, SUITE)
    assert res["status"] == "pass", res


@pytest.mark.parametrize("name", INSIDE_FRAME)
def test_suite_image_tests_pass_inside_the_frame(name: str) -> None:
    from PIL import Image

    import svgshade
    from svgshade.evaluation.resvg_suite import MAX_BAD_FRACTION, compare

    svg = _suite_svg(name)
    ref = np.asarray(Image.open(svg.with_suffix(".png")).convert("RGBA"), np.float64) / 255
    h, w = ref.shape[:2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = svgshade.load_svg(svg, resources=SUITE)
    assert scene.images, "the raster image was not loaded"
    ours = svgshade.render(scene, w, h, backend="reference").double().numpy()
    band = int(math.ceil(2.5 * w / scene.canvas.view_box[2])) + 1  # the frame: 0.5..1.5 user units
    frac, _ = compare(ref[band:-band, band:-band], ours[band:-band, band:-band])
    assert frac <= MAX_BAD_FRACTION, f"{frac * 100:.3f} % of the pixels inside the frame differ"

