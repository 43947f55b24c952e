"""Descriptors: the RBF kernel property, weight-free matching of a moved figure, DINO loader."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from skimage.draw import disk, polygon

from svgshade.align.features import DinoFeatures, color_only, get_features, rbf, shape_only, weightfree
from svgshade.align.matching import match
from svgshade.errors import InputError, ModelNotFoundError


def test_rbf_cosine_is_a_gaussian_kernel_of_the_distance() -> None:
    anchors = np.stack(np.meshgrid(np.linspace(-3, 3, 61), np.linspace(-3, 3, 61)), -1).reshape(-1, 2)
    x = np.array([[0.0, 0.0], [0.3, 0.0], [0.5, 0.5], [1.0, -0.5]])
    e = rbf(x, anchors, 0.4)
    cos = e @ e.T
    d2 = ((x[:, None] - x[None]) ** 2).sum(-1)
    assert np.allclose(cos, np.exp(-d2 / (4 * 0.4**2)), atol=1e-3)


def _figure(dx: int = 0, dy: int = 0, scale: float = 1.0,
            skin: tuple = (250, 200, 80)) -> tuple[np.ndarray, np.ndarray]:
    """A face-like figure (head, two eyes, mouth, a hat) and its label map."""
    img = np.ones((224, 224, 3), np.float32)
    lab = np.full((224, 224), -1)

    def put(rr: np.ndarray, cc: np.ndarray, k: int, col: tuple) -> None:
        ok = (rr >= 0) & (rr < 224) & (cc >= 0) & (cc < 224)
        img[rr[ok], cc[ok]] = np.array(col) / 255.0
        lab[rr[ok], cc[ok]] = k

    c = lambda v: int(round(112 + (v - 112) * scale))  # noqa: E731
    put(*disk((c(120) + dy, c(112) + dx), 70 * scale), 0, skin)
    put(*disk((c(100) + dy, c(85) + dx), 10 * scale), 1, (60, 40, 10))
    put(*disk((c(100) + dy, c(139) + dx), 10 * scale), 2, (60, 40, 10))
    rr, cc = polygon(np.array([c(150), c(150), c(165), c(165)]) + dy,
                     np.array([c(80), c(144), c(144), c(80)]) + dx)
    put(rr, cc, 3, (150, 30, 30))
    rr, cc = polygon(np.array([c(20), c(55), c(55)]) + dy, np.array([c(112), c(70), c(154)]) + dx)
    put(rr, cc, 4, (30, 60, 200))
    return img, lab


@pytest.mark.parametrize("feat", [weightfree(), shape_only()])
def test_moved_and_scaled_figure_matches_part_to_part(feat) -> None:
    a, la = _figure()
    b, lb = _figure(dx=12, dy=-6, scale=0.85)
    da = feat.describe(a, la, 5, la >= 0)
    db = feat.describe(b, lb, 5, lb >= 0)
    m = match(da, db, temperature=0.02, threshold=0.0)
    if feat.name == "shape":  # two identical eyes: shape alone cannot tell left from right
        assert m.assignment[[0, 3, 4]].tolist() == [0, 3, 4]
        assert set(m.assignment[[1, 2]].tolist()) <= {1, 2}
    else:
        assert m.assignment.tolist() == [0, 1, 2, 3, 4]


def test_colour_only_follows_colour_and_weightfree_survives_a_recolour() -> None:
    a, la = _figure()
    b, lb = _figure(skin=(170, 110, 60))  # darker skin
    dc = color_only()
    assert dc.describe(a, la, 5, la >= 0)[0] @ dc.describe(b, lb, 5, lb >= 0)[0] < 0.5
    wf = weightfree()
    m = match(wf.describe(a, la, 5, la >= 0), wf.describe(b, lb, 5, lb >= 0), temperature=0.02)
    assert m.assignment[0] == 0


def test_unknown_descriptor() -> None:
    with pytest.raises(InputError):
        get_features("sift")
    with pytest.raises(ModelNotFoundError):
        get_features("dino")


def _tiny_vit(tmp_path):
    transformers = pytest.importorskip("transformers")
    torch.manual_seed(0)
    cfg = transformers.ViTConfig(hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
                                 intermediate_size=64, image_size=64, patch_size=8)
    model = transformers.ViTModel(cfg, add_pooling_layer=False)
    model.save_pretrained(tmp_path)
    return model


def _reference_keys(model, x: torch.Tensor) -> torch.Tensor:
    """Keys of the last block computed independently: k = W_k LN_before(hidden state entering it)."""
    with torch.no_grad():
        hs = model(pixel_values=x, output_hidden_states=True).hidden_states[-2]
        layers = getattr(model, "layers", None) or model.encoder.layer
        blk = layers[-1]
        att = blk.attention
        key = getattr(att, "k_proj", None) or att.attention.key
        return key(blk.layernorm_before(hs))[0, 1:]


def test_dino_key_facet_through_the_loader(tmp_path) -> None:
    model = _tiny_vit(tmp_path)
    feat = DinoFeatures(tmp_path, size=64)
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 1, (64, 64, 3)).astype(np.float32)
    fmap = feat.feature_map(img)
    assert fmap.shape == (8, 8, 32)
    mean = np.array([0.485, 0.456, 0.406], np.float32)
    std = np.array([0.229, 0.224, 0.225], np.float32)
    x = torch.from_numpy(((img - mean) / std).transpose(2, 0, 1)[None].copy())
    want = _reference_keys(model.eval(), x).numpy().reshape(8, 8, 32)
    assert np.allclose(fmap, want, atol=1e-5)
    # region descriptors are the share-weighted means of the patch features
    labels = np.full((64, 64), -1)
    labels[:16, :16] = 0  # exactly patches (0..1, 0..1)
    d = feat.describe(img, labels, 1, labels >= 0)
    assert np.allclose(d[0], fmap[:2, :2].reshape(-1, 32).mean(0), atol=1e-5)


def test_dino_stride_gives_a_denser_grid(tmp_path) -> None:
    _tiny_vit(tmp_path)
    img = np.random.default_rng(1).uniform(0, 1, (64, 64, 3)).astype(np.float32)
    plain = DinoFeatures(tmp_path, size=64).feature_map(img)
    same = DinoFeatures(tmp_path, size=64, stride=8).feature_map(img)
    assert np.allclose(plain, same, atol=1e-5)  # stride = patch: the interpolation is the identity
    dense = DinoFeatures(tmp_path, size=64, stride=4).feature_map(img)
    assert dense.shape == (15, 15, 32)
    assert np.isfinite(dense).all()
    with pytest.raises(InputError):
        DinoFeatures(tmp_path, size=64, stride=9).load()


def test_dino_missing_model_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(ModelNotFoundError, match="DINO ViT not found"):
        DinoFeatures(tmp_path / "nope").load()
