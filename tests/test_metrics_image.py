"""Image-level metrics: Sim_cus against a direct numpy MSE, Sim_exp / Sim_CLIP against the tiny CLIP."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import svgshade
from svgshade.errors import InputError
from svgshade.metrics import clip_render, compute_metrics, customized_similarity, image_to_rgb
from svgshade.models.clip import CLIP_MEAN, CLIP_STD, ClipModel, random_openai_clip, write_clip_tokenizer
from svgshade.scene import Canvas, Path, Scene

DATA = FsPath(svgshade.__file__).parent / "data"
BACKEND = "reference"


def full_cover(color: tuple[float, float, float, float], view_box=(0.0, 0.0, 10.0, 10.0)) -> Scene:
    """One rectangle exactly on the viewBox: rendered at the viewBox's aspect, every pixel is ``color``.

    (Not larger than the canvas: the reference backend drops fills whose edges all lie outside it.)
    """
    x, y, w, h = view_box
    x0, y0, x1, y1 = x, y, x + w, y + h
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    pts = []
    for i in range(4):
        a, b = np.array(corners[i]), np.array(corners[(i + 1) % 4])
        pts += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
    path = Path(points=torch.tensor(np.array(pts), dtype=torch.float32), segments=[4], closed=[True],
                fill=torch.tensor(color))
    return Scene(Canvas(w, h, view_box), [path])


def test_sim_cus_equals_direct_mse_uint8_rgb() -> None:
    rng = np.random.default_rng(0)
    target = rng.integers(0, 256, (24, 40, 3), dtype=np.uint8)
    colour = np.array([0.25, 0.5, 0.75])
    got = customized_similarity(full_cover((*colour, 1.0), (0, 0, 40, 24)), target, BACKEND)
    assert got == pytest.approx(1 - np.mean((colour - target / 255.0) ** 2), abs=1e-6)


def test_sim_cus_alpha_is_composited_over_white() -> None:
    rng = np.random.default_rng(1)
    target = rng.random((32, 32, 4))
    # A half-transparent fill over the white background: 0.5·c + 0.5.
    colour = np.array([0.0, 1.0, 0.2])
    got = customized_similarity(full_cover((*colour, 0.5)), target, BACKEND)
    rendered = 0.5 * colour + 0.5
    tgt = target[..., :3] * target[..., 3:] + (1 - target[..., 3:])
    assert got == pytest.approx(1 - np.mean((rendered - tgt) ** 2), abs=1e-6)


def test_sim_cus_of_a_real_render_matches_numpy() -> None:
    target_scene = svgshade.load_svg(DATA / "target.svg")
    result = svgshade.load_svg(DATA / "exemplar.svg")
    with torch.no_grad():
        tgt = svgshade.render(target_scene, 48, 48, background="white", backend=BACKEND)[..., :3].numpy()
        res = svgshade.render(result, 48, 48, background="white", backend=BACKEND)[..., :3].numpy()
    tgt8 = (np.clip(tgt, 0, 1) * 255 + 0.5).astype(np.uint8)
    expect = 1 - np.mean((res.astype(np.float64) - tgt8 / 255.0) ** 2)
    assert customized_similarity(result, tgt8, BACKEND) == pytest.approx(expect, abs=1e-6)
    assert expect < 0.99  # the exemplar is not the target
    same = customized_similarity(target_scene, tgt.astype(np.float64), BACKEND)
    assert same == pytest.approx(1.0, abs=1e-9)


def test_image_to_rgb_rejects_bad_images() -> None:
    with pytest.raises(InputError, match="shape"):
        image_to_rgb(np.zeros((4, 4, 2)))
    with pytest.raises(InputError, match="dtype|uint8"):
        image_to_rgb(np.zeros((4, 4, 3), dtype=np.int64))
    with pytest.raises(InputError, match="non-finite"):
        image_to_rgb(np.full((4, 4, 3), np.nan))
    gray = image_to_rgb(np.full((2, 3), 128, dtype=np.uint8))
    assert gray.shape == (2, 3, 3) and np.allclose(gray, 128 / 255)


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory: pytest.TempPathFactory) -> ClipModel:
    from transformers import CLIPTokenizer

    d = write_clip_tokenizer(tmp_path_factory.mktemp("tok"))
    tok = CLIPTokenizer.from_pretrained(str(d), local_files_only=True)
    return ClipModel("openai", random_openai_clip(seed=3), input_size=64, tokenizer=tok, context_length=16)


def _direct_embedding(clip: ClipModel, image: torch.Tensor) -> torch.Tensor:
    mean = torch.tensor(CLIP_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(CLIP_STD).view(1, 3, 1, 1)
    with torch.no_grad():
        return F.normalize(clip.model.encode_image((image - mean) / std), dim=-1)


def test_clip_metrics_match_direct_computation(tiny_clip: ClipModel) -> None:
    ex = svgshade.load_svg(DATA / "exemplar.svg")
    res = svgshade.load_svg(DATA / "target.svg")
    target = np.full((32, 32, 3), 255, np.uint8)
    m = compute_metrics(ex, res, target, prompt="a cat reading a book", clip=tiny_clip, size=64,
                        backend=BACKEND)
    with torch.no_grad():
        img_e = svgshade.render(ex, 64, 64, background="white", backend=BACKEND)[..., :3]
        img_r = svgshade.render(res, 64, 64, background="white", backend=BACKEND)[..., :3]
    e = _direct_embedding(tiny_clip, img_e.permute(2, 0, 1)[None].float())
    r = _direct_embedding(tiny_clip, img_r.permute(2, 0, 1)[None].float())
    assert m["sim_exp"] == pytest.approx(float((e * r).sum()), abs=1e-5)
    from svgshade.models.clip import OpenAICLIP

    model: OpenAICLIP = tiny_clip.model  # type: ignore[assignment]
    ids = torch.tensor(tiny_clip.tokenizer(["a cat reading a book"], padding="max_length", max_length=16)
                       ["input_ids"])
    with torch.no_grad():
        eot = (ids == tiny_clip.tokenizer.eos_token_id).int().argmax(1)
        t = F.normalize(model.encode_text(ids, eot), dim=-1)
    assert m["sim_clip"] == pytest.approx(float((r * t).sum()), abs=1e-5)
    assert m["sim_s"] == pytest.approx(compute_metrics(ex, res, target, backend=BACKEND)["sim_s"])
    assert m["paths"] == len(res.paths)


def test_clip_metrics_are_absent_not_zero(tiny_clip: ClipModel) -> None:
    ex = svgshade.load_svg(DATA / "exemplar.svg")
    target = np.full((16, 16, 3), 255, np.uint8)
    m = compute_metrics(ex, ex, target, backend=BACKEND)
    assert m["sim_exp"] is None and m["sim_clip"] is None
    assert m["sim_s"] == 1.0
    m2 = compute_metrics(ex, ex, target, clip=tiny_clip, size=64, backend=BACKEND)
    assert m2["sim_exp"] == pytest.approx(1.0, abs=1e-5) and m2["sim_clip"] is None


def test_clip_render_letterboxes_non_square() -> None:
    wide = full_cover((1.0, 0.0, 0.0, 1.0), view_box=(0, 0, 20, 10))
    img = clip_render(wide, 32, BACKEND)[0].permute(1, 2, 0).numpy()
    assert img.shape == (32, 32, 3)
    assert np.allclose(img[8:24, :], [1, 0, 0], atol=1e-6)  # the 32 × 16 drawing, centred
    assert np.allclose(img[:8], 1.0) and np.allclose(img[24:], 1.0)  # white bars


def test_compute_metrics_on_real_pairs(shared_data) -> None:
    """The ground-truth target scored against its own render: Sim_cus = 1; exemplar as result: lower."""
    import csv

    with open(shared_data / "pairs.tsv", newline="") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))[:3]
    assert rows
    for row in rows:
        ex = svgshade.load_svg(shared_data / row["exemplar_file"])
        gt = svgshade.load_svg(shared_data / row["target_file"])
        with torch.no_grad():
            target = svgshade.render(gt, 64, 64, background="white", backend=BACKEND)[..., :3].numpy()
        m_gt = compute_metrics(ex, gt, target, backend=BACKEND)
        m_ex = compute_metrics(ex, ex, target, backend=BACKEND)
        assert m_gt["sim_cus"] == pytest.approx(1.0, abs=1e-9)
        assert m_ex["sim_cus"] < m_gt["sim_cus"] and m_ex["sim_s"] == 1.0
        assert m_gt["sim_s"] < 1.0 and 0 < m_gt["smoothness"] <= 1
