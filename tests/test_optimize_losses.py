"""Image losses: the pyramid against OpenCV's pyrDown, the CLIP loss's augmentations and terms."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from svgshade.errors import InputError
from svgshade.images import image_to_tensor
from svgshade.optimize.losses import (
    ClipConvLoss,
    PyramidLoss,
    build_image_loss,
    gaussian_pyramid,
    parse_loss_spec,
    pyr_down,
    pyr_down_matrix,
    random_crop_grid,
    random_perspective_grid,
)


def _nchw(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(a).permute(2, 0, 1).unsqueeze(0)


def test_pyramid_matches_opencv_pyrdown() -> None:
    rng = np.random.default_rng(0)
    img = rng.random((64, 48, 3)).astype(np.float32)
    ours = gaussian_pyramid(_nchw(img), 4)
    ref = [img]
    for _ in range(3):
        ref.append(cv2.pyrDown(ref[-1]))  # BORDER_REFLECT_101, [1 4 6 4 1]/16
    assert len(ours) == 4
    for a, b in zip(ours, ref, strict=True):
        np.testing.assert_allclose(a[0].permute(1, 2, 0).numpy(), b, atol=1e-5)


def test_pyramid_loss_value_against_independent_sum() -> None:
    rng = np.random.default_rng(1)
    x = rng.random((32, 32, 3)).astype(np.float32)
    y = rng.random((32, 32, 3)).astype(np.float32)
    want, px, py = 0.0, x, y
    for level in range(4):
        want += (1.0 / (level + 1)) * float(np.mean((px - py) ** 2))
        px, py = cv2.pyrDown(px), cv2.pyrDown(py)
    got = PyramidLoss()(_nchw(x), _nchw(y)).item()
    assert got == pytest.approx(300 * want, rel=1e-4)
    assert PyramidLoss()(_nchw(x), _nchw(x)).item() == 0.0


@pytest.mark.parametrize("h, w", [(224, 224), (37, 50), (3, 2), (2, 9), (1, 5)])
def test_matrix_pyramid_equals_the_convolutions(h: int, w: int) -> None:
    """The loss runs each pyrDown as D_h · x · D_wᵀ on the residual x − y: the same levels as the
    strided convolutions (themselves checked against OpenCV above), the same loss and gradient
    to float32 rounding, at odd sizes and at sides of 1 and 2 (replicated borders) too."""
    g = torch.Generator().manual_seed(h * 100 + w)
    x = torch.rand(1, 3, h, w, generator=g, requires_grad=True)
    y = torch.rand(1, 3, h, w, generator=g)
    if min(h, w) > 2:
        down = pyr_down_matrix(h).float() @ x.detach() @ pyr_down_matrix(w).float().t()
        torch.testing.assert_close(down, pyr_down(x.detach()), atol=1e-6, rtol=0)
    old = 0.0
    for k, (a, b) in enumerate(zip(gaussian_pyramid(x, 4), gaussian_pyramid(y, 4), strict=True)):
        old = old + (1.0 / (k + 1)) * torch.nn.functional.mse_loss(a, b)
    old = 300 * old
    new = PyramidLoss()(x, y)
    assert float(new) == pytest.approx(float(old), rel=1e-6)
    g_old, = torch.autograd.grad(old, x)
    g_new, = torch.autograd.grad(new, x)
    torch.testing.assert_close(g_new, g_old, rtol=1e-5, atol=1e-6 * float(g_old.abs().max()))


def test_matrix_pyramid_gradient_by_finite_differences() -> None:
    g = torch.Generator().manual_seed(3)
    x = torch.rand(1, 3, 19, 14, generator=g, dtype=torch.float64, requires_grad=True)
    y = torch.rand(1, 3, 19, 14, generator=g, dtype=torch.float64)
    loss = PyramidLoss()
    grad, = torch.autograd.grad(loss(x, y), x)
    h = 1e-6
    for idx in ((0, 0, 0, 0), (0, 1, 9, 7), (0, 2, 18, 13), (0, 0, 1, 12)):
        xp, xm = x.detach().clone(), x.detach().clone()
        xp[idx] += h
        xm[idx] -= h
        fd = (float(loss(xp, y)) - float(loss(xm, y))) / (2 * h)
        assert fd == pytest.approx(float(grad[idx]), rel=1e-6, abs=1e-9)


def test_identity_augmentations_reproduce_the_image() -> None:
    g = torch.Generator().manual_seed(0)
    img = torch.rand(1, 3, 20, 20, generator=g)
    grid = random_perspective_grid(20, 20, 0.0, g)
    out = torch.nn.functional.grid_sample(img, grid, align_corners=False)
    torch.testing.assert_close(out, img, atol=1e-5, rtol=0)
    crop = torch.nn.functional.grid_sample(img, random_crop_grid(20, 20, 20, 1.0, g), align_corners=False)
    torch.testing.assert_close(crop, img, atol=1e-5, rtol=0)
    # A real distortion moves corners inwards: the warped image has zero-filled corners.
    grid = random_perspective_grid(40, 40, 0.5, g)
    warped = torch.nn.functional.grid_sample(torch.ones(1, 3, 40, 40), grid, align_corners=False)
    assert warped.min() == 0.0 and warped[..., 20, 20].min() == 1.0


class TinyClip(torch.nn.Module):
    """Stand-in for the ResNet CLIP: two conv stages and a pooled embedding."""

    def __init__(self) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.l2 = torch.nn.Conv2d(3, 4, 3, stride=4)
        self.l3 = torch.nn.Conv2d(4, 8, 3, stride=4)
        self.fc = torch.nn.Linear(8, 6)

    def conv_features(self, x: torch.Tensor) -> list[torch.Tensor]:
        a = torch.relu(self.l2(x))
        return [a, torch.relu(self.l3(a))]

    def encode_image(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv_features(x)[1].mean(dim=(2, 3)))


def test_clip_loss_terms_and_shared_augmentations() -> None:
    model = TinyClip()
    x = torch.rand(1, 3, 32, 32)
    loss = ClipConvLoss(model, augmentations=4, generator=torch.Generator().manual_seed(1))
    # Render and target share every augmentation draw, so equal images give exactly 0.
    assert loss(x, x.clone()).item() == pytest.approx(0.0, abs=1e-7)
    # Without augmentations the value is the plain formula.
    plain = ClipConvLoss(model, augmentations=0, fc_weight=0.1, normalize=True)
    y = torch.rand(1, 3, 32, 32)
    norm = plain._normalize
    up = lambda t: torch.nn.functional.interpolate(t, size=(224, 224), mode="bilinear")  # noqa: E731
    fx, fy = model.conv_features(norm(up(x))), model.conv_features(norm(up(y)))
    want = sum(torch.square(a - b).mean() for a, b in zip(fx, fy, strict=True))
    ex, ey = model.encode_image(norm(up(x))), model.encode_image(norm(up(y)))
    want = want + 0.1 * (1 - torch.nn.functional.cosine_similarity(ex, ey)).mean()
    assert plain(x, y).item() == pytest.approx(want.item(), rel=1e-5)
    # Gradients reach the render.
    xr = x.clone().requires_grad_(True)
    loss(xr, y).backward()
    assert xr.grad is not None and xr.grad.abs().sum() > 0


def test_combined_loss_weights_and_spec() -> None:
    assert parse_loss_spec("pyramid") == {"pyramid": 1.0}
    assert parse_loss_spec("pyramid:1,clip:0.5") == {"pyramid": 1.0, "clip": 0.5}
    assert parse_loss_spec("pyramid+clip") == {"pyramid": 1.0, "clip": 1.0}
    with pytest.raises(InputError):
        parse_loss_spec("l1")
    with pytest.raises(InputError):
        build_image_loss("clip")  # no model
    x, y = torch.rand(1, 3, 32, 32), torch.rand(1, 3, 32, 32)
    both = build_image_loss({"pyramid": 2.0, "clip": 0.5}, clip=TinyClip())
    v = both(x, y)
    assert v.item() == pytest.approx(2.0 * both.last["pyramid"] + 0.5 * both.last["clip"], rel=1e-6)
    assert both.last["pyramid"] == pytest.approx(PyramidLoss()(x, y).item(), rel=1e-6)


def test_image_to_tensor_composites_over_background() -> None:
    rgba = np.zeros((2, 2, 4), np.float32)
    rgba[0, 0] = (1, 0, 0, 1)
    rgba[0, 1] = (0, 0, 1, 0.5)
    t = image_to_tensor(rgba)[0].permute(1, 2, 0).numpy()
    np.testing.assert_allclose(t[0, 0], (1, 0, 0))
    np.testing.assert_allclose(t[0, 1], (0.5, 0.5, 1.0))
    np.testing.assert_allclose(t[1, 1], (1, 1, 1))
    premul = rgba.copy()
    premul[..., :3] *= premul[..., 3:]
    pm = image_to_tensor(premul, premultiplied=True)[0].permute(1, 2, 0).numpy()
    np.testing.assert_allclose(pm, t)
    with pytest.raises(InputError):
        image_to_tensor(np.zeros((3, 3)))
