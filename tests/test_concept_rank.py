"""CLIP ranking of samples and the background mask of the chosen one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

from svgshade.concept import background as bg  # noqa: E402
from svgshade.concept.rank import rank_samples  # noqa: E402
from svgshade.concept.tiny import build_tiny_clip  # noqa: E402
from svgshade.errors import InputError, ModelNotFoundError  # noqa: E402

MEAN = torch.tensor([0.48145466, 0.4578275, 0.40821073]).view(1, 3, 1, 1)
STD = torch.tensor([0.26862954, 0.26130258, 0.27577711]).view(1, 3, 1, 1)


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tiny_clip(tmp_path_factory.mktemp("clip") / "clip", image_size=32)


def _samples(n: int = 6) -> list[np.ndarray]:
    rng = np.random.default_rng(5)
    return [rng.integers(0, 256, (32, 32, 3), dtype=np.uint8) for _ in range(n)]


def test_rank_is_argmax_of_independent_clip(tiny_clip: Path) -> None:
    from transformers import CLIPModel, CLIPTokenizer

    from svgshade.models.clip import load_clip

    images = _samples()
    prompt = "a cat reading"
    ranking = rank_samples(images, prompt, load_clip(tiny_clip))
    # independent: transformers CLIP directly, images already at the input size (no resize)
    model = CLIPModel.from_pretrained(tiny_clip).eval()
    tok = CLIPTokenizer.from_pretrained(tiny_clip)
    px = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255.0
    with torch.no_grad():
        out = model.get_image_features(pixel_values=(px - MEAN) / STD)
        fi = out if isinstance(out, torch.Tensor) else out.pooler_output
        ids = tok([prompt], padding=True, return_tensors="pt")
        out = model.get_text_features(**ids)
        ft = out if isinstance(out, torch.Tensor) else out.pooler_output
    sim = torch.nn.functional.normalize(fi, dim=-1) @ torch.nn.functional.normalize(ft, dim=-1).T
    expected = sim[:, 0].numpy()
    np.testing.assert_allclose(ranking.scores, expected, atol=1e-5)
    assert ranking.best == int(np.argmax(expected))
    assert ranking.order == list(np.argsort(-expected, kind="stable"))


class _Fixed:
    """A scorer with known similarities, to check order, ties and batching."""

    def __init__(self, values: list[float]) -> None:
        self.values, self.at, self.texts = values, 0, []

    def image_text_similarity(self, images, texts):
        self.texts.append(list(texts))
        n = images.shape[0]
        assert images.shape[1] == 3 and images.dtype == torch.float32 and float(images.max()) <= 1.0
        out = torch.tensor(self.values[self.at:self.at + n]).view(n, 1)
        self.at += n
        return out


def test_rank_order_ties_and_batches() -> None:
    vals = [0.1, 0.5, 0.3, 0.5, -0.2]
    scorer = _Fixed(vals)
    r = rank_samples(_samples(5), "  reading a book ", scorer, batch=2)
    assert r.order == [1, 3, 2, 0, 4] and r.scores == pytest.approx(vals)
    assert scorer.texts == [["reading a book"]] * 3  # the user prompt alone, no V*, no suffix
    with pytest.raises(InputError):
        rank_samples([], "x", scorer)


def _figure() -> tuple[np.ndarray, np.ndarray]:
    img = np.full((48, 48, 3), 250, np.uint8)
    img[8:40, 8:40] = (200, 30, 30)
    img[18:30, 18:30] = (250, 250, 250)  # a white hole inside the figure stays foreground
    truth = np.zeros((48, 48), bool)
    truth[8:40, 8:40] = True
    return img, truth


def test_flood_mask_and_rgba() -> None:
    img, truth = _figure()
    mask, method = bg.foreground_mask(img, "flood")
    assert method == "flood"
    np.testing.assert_array_equal(mask, truth)
    rgba = bg.to_rgba(img, mask)
    assert rgba.shape == (48, 48, 4) and rgba.dtype == np.float32
    np.testing.assert_allclose(rgba[..., :3], img / 255.0, atol=1e-6)
    np.testing.assert_array_equal(rgba[..., 3], truth.astype(np.float32))


def test_rembg_needs_local_model(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("U2NET_HOME", str(tmp_path))  # empty: no model on disk
    assert not bg.rembg_available()
    img, truth = _figure()
    mask, method = bg.foreground_mask(img, "auto")
    assert method == "flood" and (mask == truth).all()
    with pytest.raises(ModelNotFoundError, match="u2net.onnx"):
        bg.foreground_mask(img, "rembg")
    with pytest.raises(InputError):
        bg.foreground_mask(img, "magic")  # type: ignore[arg-type]
