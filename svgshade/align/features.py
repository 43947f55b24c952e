"""Region descriptors behind one interface: image + label map -> one vector per region.

Matching compares exemplar paths (their visible regions on the exemplar render) with components
of the customized image by the cosine of these vectors. The hand-made descriptors embed each
feature with Gaussian radial basis functions on a fixed anchor grid, so that the cosine of two
embeddings is a smooth kernel of the feature distance (1 when equal, falling with distance), and
concatenate weighted, unit-norm groups: the cosine of the whole is the weighted mean of the
per-group kernels.

* ``weightfree`` (default): colour (mean Lab), position (centroid relative to the figure's bounding
  box), layout (the region's mask on a 28 x 28 grid, blurred: where it is in the frame and roughly
  its silhouette), relative area (log share of the figure), shape (elongation and orientation of
  the second moments, solidity) and neighbourhood (the colours of the regions in a ring around it,
  background included).
* ``color``: mean Lab only. ``shape``: shape and relative area only (no colour, no position).
* ``dino``: key facet of the last block of a DINO ViT (transformers), averaged over the region.
"""

from __future__ import annotations

import math
import types
from abc import ABC, abstractmethod
from pathlib import Path as FsPath

import cv2
import numpy as np

from ..errors import InputError, ModelNotFoundError
from ..lab import to_lab


def _grid(*axes: np.ndarray) -> np.ndarray:
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], 1)


_LAB_ANCHORS = _grid(np.linspace(0, 100, 9), np.linspace(-80, 80, 11), np.linspace(-80, 80, 11))
_POS_ANCHORS = _grid(np.linspace(-0.1, 1.1, 25), np.linspace(-0.1, 1.1, 25))
_AREA_ANCHORS = np.linspace(-10, 0, 41)[:, None]
_ORIENT_ANCHORS = _grid(np.linspace(-1, 1, 21), np.linspace(-1, 1, 21))
_SOLID_ANCHORS = np.linspace(0, 1, 21)[:, None]


def rbf(values: np.ndarray, anchors: np.ndarray, sigma: float) -> np.ndarray:
    """Unit-norm Gaussian RBF embedding [n, A] of values [n, k]; cosine ~ exp(-d^2 / (4 sigma^2))."""
    d2 = ((values[:, None, :] - anchors[None]) ** 2).sum(-1)
    e = np.exp(-d2 / (2 * sigma * sigma))
    return e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)


def region_stats(image: np.ndarray, labels: np.ndarray, n: int, fg: np.ndarray) -> dict[str, np.ndarray]:
    """Per-region geometry and colour: area, mean Lab, centroid, moments, solidity, neighbours."""
    h, w = labels.shape
    lab = to_lab(image)
    flat = labels.ravel()
    sel = flat >= 0
    li = flat[sel]
    area = np.bincount(li, minlength=n).astype(np.float64)[:n]
    safe = np.maximum(area, 1)
    yy, xx = np.mgrid[0:h, 0:w]
    xs, ys = xx.ravel()[sel] + 0.5, yy.ravel()[sel] + 0.5

    def mean(v: np.ndarray) -> np.ndarray:
        return np.bincount(li, weights=v, minlength=n)[:n] / safe

    col = np.stack([mean(lab.reshape(-1, 3)[sel, c]) for c in range(3)], 1)
    cx, cy = mean(xs), mean(ys)
    sxx = mean(xs * xs) - cx * cx
    syy = mean(ys * ys) - cy * cy
    sxy = mean(xs * ys) - cx * cy
    fy, fx = np.nonzero(fg) if fg.any() else np.nonzero(labels >= 0)
    if len(fx) == 0:
        fx, fy = np.array([0, w - 1]), np.array([0, h - 1])
    x0, x1, y0, y1 = fx.min(), fx.max() + 1.0, fy.min(), fy.max() + 1.0
    fg_area = max(float(fg.sum()), 1.0)
    solidity = np.ones(n)
    ring = np.zeros((n, n + 1))  # neighbour pixel counts, last column background
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
    for i in range(n):
        if area[i] <= 0:
            continue
        m = (labels == i).astype(np.uint8)
        ys_i, xs_i = np.nonzero(m)
        a0, a1 = max(ys_i.min() - 4, 0), min(ys_i.max() + 5, h)
        b0, b1 = max(xs_i.min() - 4, 0), min(xs_i.max() + 5, w)
        sub = m[a0:a1, b0:b1]
        cnts, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        hull = cv2.convexHull(np.vstack(cnts)) if cnts else None
        ha = cv2.contourArea(hull) if hull is not None else 0.0
        if hull is not None:  # pixel-centre hull is half a pixel small all round: add half the perimeter
            solidity[i] = min(1.0, area[i] / max(ha + 0.5 * cv2.arcLength(hull, True) + 1, 1.0))
        band = (cv2.dilate(sub, kernel) > 0) & (sub == 0)
        nb = labels[a0:a1, b0:b1][band]
        ring[i] = np.bincount(np.where(nb >= 0, nb, n), minlength=n + 1)[: n + 1]
    layout = np.zeros((n, 28 * 28))
    for i in range(n):
        if area[i] > 0:
            g = cv2.resize((labels == i).astype(np.float32), (28, 28), interpolation=cv2.INTER_AREA)
            layout[i] = cv2.GaussianBlur(g, (0, 0), 1.5).ravel()
    return dict(area=area, lab=col, cx=cx, cy=cy, sxx=sxx, syy=syy, sxy=sxy,
                bbox=np.array([x0, y0, x1, y1], float), fg_area=np.array(fg_area), solidity=solidity,
                ring=ring, layout=layout)


def _color_group(s: dict[str, np.ndarray]) -> np.ndarray:
    return rbf(s["lab"], _LAB_ANCHORS, 10.0)


def _position_group(s: dict[str, np.ndarray]) -> np.ndarray:
    x0, y0, x1, y1 = s["bbox"]
    u = (s["cx"] - x0) / max(x1 - x0, 1.0)
    v = (s["cy"] - y0) / max(y1 - y0, 1.0)
    return rbf(np.stack([u, v], 1), _POS_ANCHORS, 0.05)


def _area_group(s: dict[str, np.ndarray]) -> np.ndarray:
    rel = np.log(np.maximum(s["area"], 1.0) / float(s["fg_area"]))
    return rbf(np.clip(rel, -10, 0)[:, None], _AREA_ANCHORS, 0.3)


def _shape_group(s: dict[str, np.ndarray]) -> np.ndarray:
    tr = s["sxx"] + s["syy"] + 1e-9
    disc = np.sqrt(np.maximum((s["sxx"] - s["syy"]) ** 2 + 4 * s["sxy"] ** 2, 0))
    ecc = disc / tr  # 0 round, 1 a line; times (cos 2θ, sin 2θ) of the major axis
    c2 = np.where(disc > 1e-9, (s["sxx"] - s["syy"]) / np.maximum(disc, 1e-9), 1.0)
    s2 = np.where(disc > 1e-9, 2 * s["sxy"] / np.maximum(disc, 1e-9), 0.0)
    o = rbf(np.stack([ecc * c2, ecc * s2], 1), _ORIENT_ANCHORS, 0.1)
    so = rbf(s["solidity"][:, None], _SOLID_ANCHORS, 0.08)
    return np.concatenate([o, so], 1) / math.sqrt(2)


def _neighbour_group(s: dict[str, np.ndarray]) -> np.ndarray:
    n = s["area"].shape[0]
    emb = np.concatenate([_color_group(s), np.zeros((n, 1))], 1)
    emb = np.concatenate([emb, np.zeros((1, emb.shape[1]))], 0)
    emb[n, -1] = 1.0  # background as its own direction
    out = s["ring"] @ emb
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


def _layout_group(s: dict[str, np.ndarray]) -> np.ndarray:
    v = s["layout"]
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


GROUPS = {"layout": _layout_group, "color": _color_group, "position": _position_group, "area": _area_group,
          "shape": _shape_group, "neighbours": _neighbour_group}


class Features(ABC):
    """Region descriptor interface: one row per label 0..n-1 (zero rows for empty regions)."""

    name: str = "features"

    @abstractmethod
    def describe(self, image: np.ndarray, labels: np.ndarray, n: int, fg: np.ndarray) -> np.ndarray:
        """Descriptors [n, D] of the regions ``labels == i`` of an RGB float image [H, W, 3]."""


class HandcraftedFeatures(Features):
    """Weighted concatenation of RBF-embedded feature groups (see the module docstring)."""

    def __init__(self, weights: dict[str, float], name: str) -> None:
        bad = set(weights) - set(GROUPS)
        if bad:
            raise InputError(f"unknown descriptor groups {sorted(bad)}; known: {sorted(GROUPS)}")
        self.weights = dict(weights)
        self.name = name

    def describe(self, image: np.ndarray, labels: np.ndarray, n: int, fg: np.ndarray) -> np.ndarray:
        s = region_stats(image, labels, n, fg)
        parts = [w * GROUPS[g](s) for g, w in self.weights.items() if w > 0]
        out = np.concatenate(parts, 1)
        out[s["area"] <= 0] = 0.0
        return out


WEIGHTFREE = {"color": 1.0, "position": 0.7, "layout": 1.0, "area": 0.7, "shape": 0.7, "neighbours": 0.8}


def weightfree() -> HandcraftedFeatures:
    return HandcraftedFeatures(WEIGHTFREE, "weightfree")


def color_only() -> HandcraftedFeatures:
    return HandcraftedFeatures({"color": 1.0}, "color")


def shape_only() -> HandcraftedFeatures:
    return HandcraftedFeatures({"shape": 1.0, "area": 0.7}, "shape")


class DinoFeatures(Features):
    """Key facet of the last block of a DINO ViT, loaded with transformers from a local folder.

    ``stride`` below the patch size overlaps patches (the released code runs ViT-B/8 at stride 2:
    a 109 x 109 grid at 224 px): the patch-embedding convolution gets the new stride and the
    position embeddings are interpolated bicubically to the denser grid.
    """

    name = "dino"

    def __init__(self, model_dir: str | FsPath, *, stride: int | None = None, size: int = 224,
                 device: str = "cpu") -> None:
        self.model_dir = FsPath(model_dir)
        self.stride = stride
        self.size = size
        self.device = device
        self._model = None

    def load(self):  # noqa: ANN201 - returns a transformers model
        if self._model is not None:
            return self._model
        d = self.model_dir
        weights = [d / n for n in ("model.safetensors", "pytorch_model.bin")]
        if not (d / "config.json").is_file() or not any(w.is_file() for w in weights):
            raise ModelNotFoundError(
                f"DINO ViT not found in {d}: expected a transformers ViTModel folder with config.json "
                "and model.safetensors (e.g. facebook/dino-vitb8 saved with save_pretrained)")
        try:
            from transformers import ViTModel  # noqa: PLC0415
        except ImportError as exc:
            raise ModelNotFoundError("the dino descriptor needs the 'transformers' package") from exc
        model = ViTModel.from_pretrained(str(d), add_pooling_layer=False)
        model.eval().to(self.device)
        patch = model.config.patch_size
        if self.stride is not None:
            if not 1 <= self.stride <= patch:
                raise InputError(f"DINO stride must be in 1..{patch}, got {self.stride}")
            model.embeddings.patch_embeddings.projection.stride = (self.stride, self.stride)
            model.embeddings.interpolate_pos_encoding = types.MethodType(_interp_pos, model.embeddings)
        self._model = model
        return model

    def feature_map(self, image: np.ndarray) -> np.ndarray:
        """Key features [gh, gw, D] of the last block for an RGB float image."""
        import torch  # noqa: PLC0415

        model = self.load()
        img = cv2.resize(image.astype(np.float32), (self.size, self.size), interpolation=cv2.INTER_AREA)
        mean = np.array([0.485, 0.456, 0.406], np.float32)
        std = np.array([0.229, 0.224, 0.225], np.float32)
        x = torch.from_numpy(((img - mean) / std).transpose(2, 0, 1)[None]).to(self.device)
        layers = getattr(model, "layers", None)
        if layers is None:
            layers = model.encoder.layer
        att = layers[-1].attention
        key = getattr(att, "k_proj", None) or att.attention.key
        got: list = []
        hook = key.register_forward_hook(lambda _m, _i, out: got.append(out.detach()))
        try:
            with torch.no_grad():
                model(pixel_values=x, interpolate_pos_encoding=True)
        finally:
            hook.remove()
        k = got[-1][0, 1:].cpu().numpy()  # drop CLS
        conv = model.embeddings.patch_embeddings.projection
        s, p = conv.stride[0], conv.kernel_size[0]
        g = (self.size - p) // s + 1
        return k.reshape(g, g, -1)

    def describe(self, image: np.ndarray, labels: np.ndarray, n: int, fg: np.ndarray) -> np.ndarray:
        fmap = self.feature_map(image)
        g = fmap.shape[0]
        conv = self._model.embeddings.patch_embeddings.projection
        s, p = conv.stride[0], conv.kernel_size[0]
        lab = cv2.resize(labels.astype(np.float32), (self.size, self.size), interpolation=cv2.INTER_NEAREST)
        out = np.zeros((n, fmap.shape[2]))
        # weight of a region in a patch: its share of the patch's pixels
        for i in range(n):
            m = (lab == i).astype(np.float32)
            if not m.any():
                continue
            ii = cv2.integral(m)
            r0 = np.arange(g) * s
            share = (ii[r0[:, None] + p, r0[None] + p] - ii[r0[:, None], r0[None] + p]
                     - ii[r0[:, None] + p, r0[None]] + ii[r0[:, None], r0[None]]) / (p * p)
            wsum = share.sum()
            if wsum > 0:
                out[i] = (share[..., None] * fmap).sum((0, 1)) / wsum
        return out


def _interp_pos(self, embeddings, height: int, width: int):  # noqa: ANN001, ANN202 - torch types
    """Position embeddings resized to the strided patch grid (bicubic), CLS kept."""
    import torch  # noqa: PLC0415

    conv = self.patch_embeddings.projection
    s, p = conv.stride[0], conv.kernel_size[0]
    gh, gw = (height - p) // s + 1, (width - p) // s + 1
    pos = self.position_embeddings
    cls, grid = pos[:, :1], pos[:, 1:]
    g0 = int(round(math.sqrt(grid.shape[1])))
    dim = grid.shape[-1]
    grid = grid.reshape(1, g0, g0, dim).permute(0, 3, 1, 2)
    grid = torch.nn.functional.interpolate(grid, size=(gh, gw), mode="bicubic", align_corners=False)
    return torch.cat([cls, grid.permute(0, 2, 3, 1).reshape(1, gh * gw, dim)], 1)


def get_features(spec: str | Features, **kwargs: object) -> Features:
    """A descriptor from its name ('weightfree', 'color', 'shape', 'dino') or an instance."""
    if isinstance(spec, Features):
        return spec
    if spec == "weightfree":
        return weightfree()
    if spec == "color":
        return color_only()
    if spec == "shape":
        return shape_only()
    if spec == "dino":
        if "model_dir" not in kwargs:
            raise ModelNotFoundError("the dino descriptor needs model_dir: a local DINO ViT folder")
        return DinoFeatures(**kwargs)  # type: ignore[arg-type]
    raise InputError(f"unknown features {spec!r}; choose weightfree, color, shape or dino")
