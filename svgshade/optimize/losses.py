"""Image losses between a render and the customized image, behind one interface.

Images are torch tensors ``[N, 3, H, W]`` (RGB in [0, 1], background already composited).

- ``pyramid`` (default, needs no weights): the released code's loss, ``300 × Σ_l w_l · MSE`` over
  a Gaussian pyramid of the full image and 3 halvings with ``w = (1, 1/2, 1/3, 1/4)``.
- ``clip``: CLIPasso's conv loss, L2 between the ``layer2`` and ``layer3`` activations of a CLIP
  ResNet for the render and the target, under the same random augmentations for both, plus
  ``0.1 × (1 − cos)`` of the final embeddings.

:class:`CombinedLoss` sums any of them with weights. Every loss is a callable ``loss(x, y) -> scalar``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F

from ..errors import InputError

ImageLoss = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
_LevelMats = tuple[torch.Tensor, torch.Tensor]  # (D_h, D_wᵀ) of one pyramid level

# 5-tap binomial kernel (the usual Gaussian-pyramid "REDUCE" kernel, sigma ~ 1).
_BINOMIAL = torch.tensor([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


def gaussian_blur(x: torch.Tensor) -> torch.Tensor:
    """Separable 5×5 binomial blur with reflect padding, per channel.

    Written as five shifted adds per axis: on CPU this is several times faster than a grouped
    ``conv2d`` at these sizes, forward and backward.
    """
    h, w = x.shape[-2:]
    pad_w = "reflect" if w > 2 else "replicate"
    pad_h = "reflect" if h > 2 else "replicate"
    k = _BINOMIAL.tolist()
    p = F.pad(x, (2, 2, 0, 0), mode=pad_w)
    r = k[0] * p[..., :, 0:w]
    for i in range(1, 5):
        r = r + k[i] * p[..., :, i:i + w]
    p = F.pad(r, (0, 0, 2, 2), mode=pad_h)
    out = k[0] * p[..., 0:h, :]
    for i in range(1, 5):
        out = out + k[i] * p[..., i:i + h, :]
    return out


def pyr_down(x: torch.Tensor) -> torch.Tensor:
    """Blur then keep every other pixel (OpenCV's pyrDown), computing only the kept outputs.

    Strided single-channel convolutions: about 2x faster on CPU than blurring everything and
    slicing, forward and backward.
    """
    n, c, h, w = x.shape
    k = _BINOMIAL.to(x)
    z = x.reshape(n * c, 1, h, w)
    z = F.conv2d(F.pad(z, (2, 2, 0, 0), mode="reflect" if w > 2 else "replicate"), k.view(1, 1, 1, 5),
                 stride=(1, 2))
    z = F.conv2d(F.pad(z, (0, 0, 2, 2), mode="reflect" if h > 2 else "replicate"), k.view(1, 1, 5, 1),
                 stride=(2, 1))
    return z.reshape(n, c, z.shape[-2], z.shape[-1])


def gaussian_pyramid(x: torch.Tensor, levels: int = 4) -> list[torch.Tensor]:
    """``levels`` images: the input, then blur-and-halve repeatedly (pyrDown)."""
    out = [x]
    for _ in range(levels - 1):
        if min(out[-1].shape[-2:]) < 2:
            break
        out.append(pyr_down(out[-1]))
    return out


def pyr_down_matrix(n: int) -> torch.Tensor:
    """[ceil(n/2), n] float64: :func:`pyr_down` along one axis of length ``n`` as a matrix (the
    binomial taps folded by the reflect-101 border, or by replication when ``n`` <= 2)."""
    taps = _BINOMIAL.tolist()
    m = torch.zeros(((n + 1) // 2, n), dtype=torch.float64)
    for o in range(m.shape[0]):
        for t, k in enumerate(taps):
            j = 2 * o + t - 2
            if n > 2:
                j = -j if j < 0 else (2 * (n - 1) - j if j >= n else j)
            else:
                j = min(max(j, 0), n - 1)
            m[o, j] += k
    return m


class PyramidLoss:
    """``scale × Σ_l weights[l] · MSE(pyr_l(x), pyr_l(y))``: the released code's image loss.

    Why a pyramid: the coarse levels give gradients to control points far from their target
    edge (a plain MSE only sees the pixels an edge crosses).

    Computed as ``Σ_l w_l · mean(pyr_l(x − y)²)`` (the pyramid is linear) with each pyrDown as two
    small matrix products, ``D_h · r · D_wᵀ`` (:func:`pyr_down_matrix`): on CPU the strided
    convolutions' backward was most of the loss's cost (tools/bench_customize.py: 8.1 → 3.0 ms per
    forward and backward at 224²). The values agree with :func:`gaussian_pyramid`'s to float
    rounding (tests), not to the bit.
    """

    def __init__(self, levels: int = 4, weights: Sequence[float] | None = None, scale: float = 300.0):
        self.levels = levels
        self.weights = list(weights) if weights is not None else [1.0 / (i + 1) for i in range(levels)]
        if len(self.weights) != levels:
            raise InputError(f"pyramid loss needs {levels} weights, got {len(self.weights)}")
        self.scale = scale
        self._mats: dict[tuple[int, int, torch.dtype, torch.device], list[_LevelMats]] = {}

    def _matrices(self, x: torch.Tensor) -> list[_LevelMats]:
        """(D_h, D_wᵀ) of each level below the first, for images of ``x``'s size (cached)."""
        h, w = x.shape[-2:]
        key = (h, w, x.dtype, x.device)
        mats = self._mats.get(key)
        if mats is None:
            mats = []
            for _ in range(self.levels - 1):
                if min(h, w) < 2:  # as gaussian_pyramid: no level below a 1-pixel side
                    break
                mats.append((pyr_down_matrix(h).to(x), pyr_down_matrix(w).t().contiguous().to(x)))
                h, w = (h + 1) // 2, (w + 1) // 2
            self._mats[key] = mats
        return mats

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        r = x - y
        total = self.weights[0] * (r * r).mean()
        for wt, (dh, dwt) in zip(self.weights[1:], self._matrices(x), strict=False):
            r = dh @ r @ dwt
            total = total + wt * (r * r).mean()
        return self.scale * total


def _perspective_coeffs(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """Homography (8 coefficients) mapping the 4 points ``dst`` to ``src`` (for inverse warping)."""
    rows = []
    rhs = []
    for (x, y), (u, v) in zip(dst.tolist(), src.tolist(), strict=False):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y])
        rhs += [u, v]
    a = torch.tensor(rows, dtype=torch.float64)
    b = torch.tensor(rhs, dtype=torch.float64)
    return torch.linalg.solve(a, b)


def random_perspective_grid(
    h: int, w: int, distortion: float, generator: torch.Generator
) -> torch.Tensor:
    """A sampling grid ``[1, H, W, 2]`` for torchvision-style RandomPerspective (corners moved
    inwards by up to ``distortion × half the size``)."""
    hw, hh = w // 2, h // 2
    dw, dh = int(distortion * hw), int(distortion * hh)

    def r(lo: int, hi: int) -> int:
        return int(torch.randint(lo, hi + 1, (1,), generator=generator))

    src = torch.tensor([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=torch.float64)
    dst = torch.tensor(
        [[r(0, dw), r(0, dh)], [w - 1 - r(0, dw), r(0, dh)],
         [w - 1 - r(0, dw), h - 1 - r(0, dh)], [r(0, dw), h - 1 - r(0, dh)]],
        dtype=torch.float64,
    )
    c = _perspective_coeffs(src, dst)
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64),
                            indexing="ij")
    den = c[6] * xs + c[7] * ys + 1.0
    u = (c[0] * xs + c[1] * ys + c[2]) / den
    v = (c[3] * xs + c[4] * ys + c[5]) / den
    gx = (u + 0.5) / w * 2 - 1
    gy = (v + 0.5) / h * 2 - 1
    return torch.stack([gx, gy], dim=-1).unsqueeze(0).float()


def random_crop_grid(h: int, w: int, out: int, scale: float, generator: torch.Generator) -> torch.Tensor:
    """A grid for RandomResizedCrop(out, scale=(s, s), ratio=(1, 1)): a square of area ``s·H·W``."""
    side = math.sqrt(scale * h * w)
    cw, ch = min(side, w), min(side, h)
    x0 = float(torch.rand((), generator=generator)) * (w - cw)
    y0 = float(torch.rand((), generator=generator)) * (h - ch)
    t = (torch.arange(out, dtype=torch.float32) + 0.5) / out
    xs = (x0 + t * cw) / w * 2 - 1
    ys = (y0 + t * ch) / h * 2 - 1
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([gx, gy], dim=-1).unsqueeze(0)


class ClipConvLoss:
    """CLIPasso's loss on a CLIP ResNet: layer2/layer3 L2 plus ``fc_weight × (1 − cos)``.

    ``model`` exposes ``conv_features(images) -> [layer2, layer3]`` and ``encode_image(images)``
    on [0, 1] RGB 224² inputs (``svgshade.models.clip.ClipModel`` normalizes them itself; pass
    ``normalize=True`` for a raw tower that expects CLIP-normalized pixels). The augmentations
    (random perspective, distortion 0.5, then a random resized crop at scale 0.8 back to 224²)
    are drawn from ``generator`` so that a checkpoint can restore them exactly; render and target
    share each draw.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        *,
        augmentations: int = 4,
        layer_weights: Sequence[float] = (1.0, 1.0),
        fc_weight: float = 0.1,
        input_size: int = 224,
        generator: torch.Generator | None = None,
        normalize: bool = False,
    ):
        self.model = model
        self.normalize = normalize
        self.augmentations = augmentations
        self.layer_weights = list(layer_weights)
        self.fc_weight = fc_weight
        self.input_size = input_size
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        module = model if isinstance(model, torch.nn.Module) else getattr(model, "model", None)
        if isinstance(module, torch.nn.Module):
            for p in module.parameters():
                p.requires_grad_(False)

    def _normalize(self, x: torch.Tensor) -> torch.Tensor:
        if not self.normalize:
            return x
        mean = torch.tensor(CLIP_MEAN, dtype=x.dtype).view(1, 3, 1, 1)
        std = torch.tensor(CLIP_STD, dtype=x.dtype).view(1, 3, 1, 1)
        return (x - mean) / std

    def _augmented(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.input_size
        xs = [F.interpolate(x, size=(s, s), mode="bilinear", align_corners=False)]
        ys = [F.interpolate(y, size=(s, s), mode="bilinear", align_corners=False)]
        h, w = x.shape[-2:]
        for _ in range(self.augmentations):
            g1 = random_perspective_grid(h, w, 0.5, self.generator)
            g2 = random_crop_grid(h, w, s, 0.8, self.generator)
            # Perspective with fill 0 (as CLIPasso), then the crop of the warped image.
            pair = torch.cat([x, y])
            warped = F.grid_sample(pair, g1.expand(2 * x.shape[0], -1, -1, -1), align_corners=False,
                                   padding_mode="zeros")
            crop = F.grid_sample(warped, g2.expand(2 * x.shape[0], -1, -1, -1), align_corners=False)
            xs.append(crop[: x.shape[0]])
            ys.append(crop[x.shape[0]:])
        return self._normalize(torch.cat(xs)), self._normalize(torch.cat(ys))

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        ax, ay = self._augmented(x, y)
        fx = self.model.conv_features(ax)
        with torch.no_grad():
            fy = self.model.conv_features(ay)
        total = x.new_zeros(())
        for w, a, b in zip(self.layer_weights, fx, fy, strict=False):
            total = total + w * torch.square(a - b).mean()
        if self.fc_weight:
            ex = self.model.encode_image(ax)
            with torch.no_grad():
                ey = self.model.encode_image(ay)
            total = total + self.fc_weight * (1 - F.cosine_similarity(ex, ey, dim=-1)).mean()
        return total


class CombinedLoss:
    """``Σ weight_k · loss_k(x, y)``; remembers the last value of each term for reports."""

    def __init__(self, terms: dict[str, tuple[float, ImageLoss]]):
        if not terms:
            raise InputError("at least one image loss is needed")
        self.terms = terms
        self.last: dict[str, float] = {}

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        total = x.new_zeros(())
        for name, (w, fn) in self.terms.items():
            if w == 0:
                continue
            v = fn(x, y)
            self.last[name] = float(v.detach())
            total = total + w * v
        return total

    def generators(self) -> list[torch.Generator]:
        """The random generators of the terms, for checkpoints."""
        return [fn.generator for _, fn in self.terms.values() if hasattr(fn, "generator")]


def parse_loss_spec(spec: str | dict[str, float]) -> dict[str, float]:
    """``"pyramid"``, ``"clip"``, ``"pyramid+clip"``, ``"pyramid:1,clip:0.5"`` or a dict → weights."""
    if isinstance(spec, dict):
        out = {k: float(v) for k, v in spec.items()}
    else:
        out = {}
        for part in spec.replace("+", ",").split(","):
            part = part.strip()
            if not part:
                continue
            name, _, w = part.partition(":")
            try:
                out[name.strip()] = float(w) if w else 1.0
            except ValueError as exc:
                raise InputError(f"bad loss weight in {spec!r}") from exc
    unknown = set(out) - {"pyramid", "clip"}
    if unknown or not out:
        raise InputError(f"unknown image loss {sorted(unknown) or spec!r}: choose pyramid, clip or both")
    return out


def build_image_loss(
    spec: str | dict[str, float] = "pyramid",
    *,
    clip: torch.nn.Module | None = None,
    seed: int = 0,
) -> CombinedLoss:
    """The image loss for a spec; ``clip`` is the loaded CLIP model (needed by the clip term)."""
    weights = parse_loss_spec(spec)
    terms: dict[str, tuple[float, ImageLoss]] = {}
    if "pyramid" in weights:
        terms["pyramid"] = (weights["pyramid"], PyramidLoss())
    if "clip" in weights:
        if clip is None:
            raise InputError("the clip loss needs a CLIP model: pass --clip-model PATH")
        terms["clip"] = (weights["clip"], ClipConvLoss(clip, generator=torch.Generator().manual_seed(seed)))
    return CombinedLoss(terms)
