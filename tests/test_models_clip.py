"""CLIP loading and the ClipModel interface, on tiny random models built in code.

Each test compares against an independent computation: transformers' own CLIPModel for HF
directories, the in-memory original model for reloaded OpenAI/open_clip checkpoints, finite
differences for gradients.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from svgshade.errors import InputError, ModelNotFoundError
from svgshade.models.clip import (
    CLIP_MEAN,
    CLIP_STD,
    ClipModel,
    OpenAIClipConfig,
    config_from_state_dict,
    load_clip,
    openai_state_dict,
    random_openai_clip,
    tiny_openai_config,
    write_clip_tokenizer,
)

TEXTS = ["a cat reading a book", "a dog", "clipart of a cat!"]


def _normalize(x: torch.Tensor) -> torch.Tensor:
    mean = torch.tensor(CLIP_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(CLIP_STD).view(1, 3, 1, 1)
    return (x - mean) / std


@pytest.fixture(scope="module")
def hf_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from transformers import CLIPConfig, CLIPModel, CLIPTokenizer

    d = tmp_path_factory.mktemp("hf_clip")
    write_clip_tokenizer(d)
    tok = CLIPTokenizer.from_pretrained(str(d), local_files_only=True)
    torch.manual_seed(0)
    cfg = CLIPConfig(
        text_config=dict(vocab_size=len(tok), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                         num_attention_heads=2, max_position_embeddings=24, bos_token_id=tok.bos_token_id,
                         eos_token_id=tok.eos_token_id, pad_token_id=tok.pad_token_id),
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                           image_size=32, patch_size=8),
        projection_dim=16,
    )
    CLIPModel(cfg).eval().save_pretrained(str(d))
    tok.save_pretrained(str(d))
    return d


@pytest.fixture(scope="module")
def hf_reference(hf_dir: Path):
    from transformers import CLIPModel, CLIPTokenizer

    return (CLIPModel.from_pretrained(str(hf_dir), local_files_only=True).eval(),
            CLIPTokenizer.from_pretrained(str(hf_dir), local_files_only=True))


def _pooled(out) -> torch.Tensor:
    return out if isinstance(out, torch.Tensor) else out.pooler_output


def test_hf_similarities_match_transformers(hf_dir: Path, hf_reference) -> None:
    ref, tok = hf_reference
    clip = load_clip(hf_dir)
    assert clip.kind == "hf" and clip.input_size == 32 and not clip.is_resnet
    torch.manual_seed(1)
    images = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        img = F.normalize(_pooled(ref.get_image_features(pixel_values=_normalize(images))), dim=-1)
        enc = tok(TEXTS, padding=True, return_tensors="pt")
        txt = F.normalize(_pooled(ref.get_text_features(**enc)), dim=-1)
    torch.testing.assert_close(clip.image_text_similarity(images, TEXTS), img @ txt.T, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(clip.image_image_similarity(images, images[:1]), img @ img[:1].T,
                               atol=1e-5, rtol=1e-5)
    sims = clip.image_image_similarity(images, images)
    torch.testing.assert_close(torch.diagonal(sims), torch.ones(2), atol=1e-5, rtol=0)


def test_hf_resize_and_crop(hf_dir: Path, hf_reference) -> None:
    """A wider image is centre-cropped; a constant image keeps its colour through the resize."""
    ref, _ = hf_reference
    clip = load_clip(hf_dir)
    torch.manual_seed(2)
    centre = torch.rand(1, 3, 32, 32)
    wide = torch.cat([torch.zeros(1, 3, 32, 16), centre, torch.ones(1, 3, 32, 16)], dim=3)
    torch.testing.assert_close(clip.encode_image(wide), clip.encode_image(centre), atol=1e-6, rtol=0)
    colour = torch.tensor([0.9, 0.2, 0.4]).view(1, 3, 1, 1)
    with torch.no_grad():
        flat = _normalize(colour.expand(1, 3, 32, 32))
        direct = F.normalize(_pooled(ref.get_image_features(pixel_values=flat)), dim=-1)
    torch.testing.assert_close(clip.encode_image(colour.expand(1, 3, 96, 96)), direct, atol=1e-5, rtol=0)


def test_hf_image_gradient_matches_finite_differences(hf_dir: Path) -> None:
    clip = load_clip(hf_dir)
    torch.manual_seed(3)
    a = torch.rand(1, 3, 32, 32, dtype=torch.float32, requires_grad=True)
    b = torch.rand(1, 3, 32, 32)
    loss = clip.image_image_similarity(a, b).sum()
    (grad,) = torch.autograd.grad(loss, a)
    direction = torch.randn_like(a)
    eps = 1e-2
    with torch.no_grad():
        fd = (clip.image_image_similarity(a + eps * direction, b) - clip.image_image_similarity(
            a - eps * direction, b)).sum() / (2 * eps)
    assert abs(float((grad * direction).sum()) - float(fd)) < 2e-2 * max(1e-3, abs(float(fd)))


def _save_variants(model, cfg_json: dict | None, root: Path) -> dict[str, Path]:
    """The same weights in every format load_clip reads."""
    sd = openai_state_dict(model)
    out: dict[str, Path] = {}
    (root / "pt").mkdir()
    torch.save(sd, root / "pt" / "RN.pt")
    out["pt"] = root / "pt" / "RN.pt"
    (root / "ckpt").mkdir()
    wrapped = {"state_dict": {f"module.{k}": v for k, v in sd.items()}, "epoch": 3}
    torch.save(wrapped, root / "ckpt" / "e3.bin")
    out["ckpt"] = root / "ckpt" / "e3.bin"
    from safetensors.torch import save_file

    (root / "st").mkdir()
    save_file({k: v.contiguous() for k, v in sd.items()}, str(root / "st" / "rn.safetensors"))
    out["safetensors"] = root / "st" / "rn.safetensors"
    oc = root / "open_clip"
    oc.mkdir()
    torch.save(sd, oc / "open_clip_pytorch_model.bin")
    if cfg_json is not None:
        (oc / "open_clip_config.json").write_text(json.dumps(cfg_json))
    out["open_clip_dir"] = oc
    return out


def _text_ids(tok, texts: list[str], length: int) -> torch.Tensor:
    return torch.tensor(tok(texts, padding="max_length", truncation=True, max_length=length)["input_ids"])


@pytest.mark.parametrize("resnet", [True, False], ids=["resnet", "vit"])
def test_openai_checkpoint_roundtrip(tmp_path: Path, resnet: bool) -> None:
    from transformers import CLIPTokenizer

    cfg = tiny_openai_config(resnet)
    model = random_openai_clip(cfg, seed=4)
    assert config_from_state_dict(openai_state_dict(model)) == cfg
    paths = _save_variants(model, None, tmp_path)
    for p in paths.values():
        write_clip_tokenizer((p if p.is_dir() else p.parent) / "tokenizer")
    tok = CLIPTokenizer.from_pretrained(str(tmp_path / "pt" / "tokenizer"), local_files_only=True)
    torch.manual_seed(5)
    images = torch.rand(2, 3, 64, 64)
    ids = _text_ids(tok, TEXTS, cfg.context_length)
    with torch.no_grad():
        img_ref = F.normalize(model.encode_image(_normalize(images)), dim=-1)
        txt_ref = F.normalize(model.encode_text(ids, (ids == tok.eos_token_id).int().argmax(1)), dim=-1)
        feats_ref = model.visual.features(_normalize(images)) if resnet else None
    for name, p in paths.items():
        clip = load_clip(p)
        assert clip.kind == "openai" and clip.is_resnet == resnet, name
        assert clip.model.cfg == cfg, name
        torch.testing.assert_close(clip.encode_image(images), img_ref, atol=1e-6, rtol=0, msg=name)
        torch.testing.assert_close(clip.encode_text(TEXTS), txt_ref, atol=1e-6, rtol=0, msg=name)
        torch.testing.assert_close(clip.image_text_similarity(images, TEXTS), img_ref @ txt_ref.T, atol=1e-6,
                                   rtol=0, msg=name)
        if resnet:
            c2, c3 = clip.conv_features(images)
            assert c2.shape == (2, 4 * 8 * 2, 8, 8) and c3.shape == (2, 4 * 8 * 4, 4, 4)
            torch.testing.assert_close(c2, feats_ref[2], atol=1e-6, rtol=0)
            torch.testing.assert_close(c3, feats_ref[3], atol=1e-6, rtol=0)
        else:
            with pytest.raises(InputError, match="ResNet"):
                clip.conv_features(images)


def test_torchscript_checkpoint(tmp_path: Path) -> None:
    """An OpenAI-style TorchScript archive (.pt) loads through its state dict."""
    model = random_openai_clip(tiny_openai_config(True), seed=6)
    images = torch.rand(1, 3, 64, 64)
    ids = torch.zeros(1, model.cfg.context_length, dtype=torch.long)
    ids[0, :3] = torch.tensor([531, 320, 532])
    traced = torch.jit.trace(model, (_normalize(images), ids))
    traced.save(str(tmp_path / "RN-tiny.pt"))
    clip = load_clip(tmp_path / "RN-tiny.pt")
    with torch.no_grad():
        ref = F.normalize(model.encode_image(_normalize(images)), dim=-1)
    torch.testing.assert_close(clip.encode_image(images), ref, atol=1e-6, rtol=0)
    assert not clip.has_text
    with pytest.raises(ModelNotFoundError, match="vocab.json and merges.txt"):
        clip.encode_text(["a cat"])


def test_openai_bpe_merges_file(tmp_path: Path) -> None:
    """OpenAI's bpe_simple_vocab_16e6.txt.gz beside the checkpoint tokenizes like vocab.json + merges.txt."""
    import gzip

    ref_dir = write_clip_tokenizer(tmp_path / "ref")
    merges = (ref_dir / "merges.txt").read_text()
    (tmp_path / "ckpt").mkdir()
    with gzip.open(tmp_path / "ckpt" / "bpe_simple_vocab_16e6.txt.gz", "wt", encoding="utf-8") as fh:
        fh.write(merges)
    model = random_openai_clip(seed=12)
    torch.save(openai_state_dict(model), tmp_path / "ckpt" / "RN.pt")
    torch.save(openai_state_dict(model), ref_dir / "RN.pt")
    via_gz, via_files = load_clip(tmp_path / "ckpt" / "RN.pt"), load_clip(ref_dir / "RN.pt")
    assert via_gz.has_text
    ids_gz = via_gz.tokenizer(TEXTS)["input_ids"]
    assert ids_gz == via_files.tokenizer(TEXTS)["input_ids"]
    assert any(len(row) < len(t) + 2 for row, t in zip(ids_gz, TEXTS, strict=True))  # merges applied
    torch.testing.assert_close(via_gz.encode_text(TEXTS), via_files.encode_text(TEXTS), atol=0, rtol=0)


def test_open_clip_config_sets_heads(tmp_path: Path) -> None:
    """Heads are invisible in shapes: open_clip_config.json decides, else 64 channels per head."""
    cfg = OpenAIClipConfig(**{**tiny_openai_config(True).__dict__, "transformer_heads": 4})
    model = random_openai_clip(cfg, seed=7)
    with torch.no_grad():  # sharp attention, so that the head split matters
        for block in model.transformer.resblocks:
            block.attn.in_proj_weight.mul_(8.0)
    oc_cfg = {"model_cfg": {"embed_dim": 32, "quick_gelu": True,
                            "vision_cfg": {"image_size": 64, "layers": [1, 1, 1, 1], "width": 8},
                            "text_cfg": {"context_length": 16, "vocab_size": 600, "width": 64, "heads": 4,
                                         "layers": 2}},
              "preprocess_cfg": {"mean": list(CLIP_MEAN), "std": list(CLIP_STD)}}
    paths = _save_variants(model, oc_cfg, tmp_path)
    write_clip_tokenizer(paths["open_clip_dir"])
    with_cfg = load_clip(paths["open_clip_dir"])
    assert with_cfg.model.cfg == cfg
    write_clip_tokenizer(paths["pt"].parent)
    without = load_clip(paths["pt"])
    assert without.model.cfg.transformer_heads == 1
    from transformers import CLIPTokenizer

    tok = CLIPTokenizer.from_pretrained(str(paths["open_clip_dir"]), local_files_only=True)
    ids = _text_ids(tok, TEXTS, 16)
    with torch.no_grad():
        ref = F.normalize(model.encode_text(ids, (ids == tok.eos_token_id).int().argmax(1)), dim=-1)
    torch.testing.assert_close(with_cfg.encode_text(TEXTS), ref, atol=1e-6, rtol=0)
    assert (without.encode_text(TEXTS) - ref).abs().max() > 1e-3


def test_conv_features_gradient_matches_finite_differences() -> None:
    model = random_openai_clip(tiny_openai_config(True), seed=8).double()
    clip = ClipModel("openai", model, input_size=64)
    clip.preprocess = lambda x: _normalize(x.double()).double()  # type: ignore[method-assign]
    torch.manual_seed(9)
    x = torch.rand(1, 3, 64, 64, dtype=torch.float64, requires_grad=True)
    target = [f.detach() * 0.5 for f in clip.conv_features(torch.rand(1, 3, 64, 64, dtype=torch.float64))]

    def loss(img: torch.Tensor) -> torch.Tensor:
        return sum(((f - t) ** 2).sum() for f, t in zip(clip.conv_features(img), target, strict=True))

    (grad,) = torch.autograd.grad(loss(x), x)
    d = torch.randn_like(x)
    eps = 1e-6
    with torch.no_grad():
        fd = (loss(x + eps * d) - loss(x - eps * d)) / (2 * eps)
    assert abs(float((grad * d).sum()) - float(fd)) < 1e-5 * abs(float(fd))


def test_missing_paths_raise_model_not_found(tmp_path: Path) -> None:
    with pytest.raises(ModelNotFoundError, match="config.json.*open_clip_config.json"):
        load_clip(tmp_path / "nowhere")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("x")
    with pytest.raises(ModelNotFoundError, match=r"no CLIP weights recognized .*found: notes.txt"):
        load_clip(empty)
    hf = tmp_path / "hf"
    hf.mkdir()
    (hf / "config.json").write_text(json.dumps({"model_type": "clip"}))
    with pytest.raises(ModelNotFoundError, match="weights: expected model.safetensors or pytorch_model.bin"):
        load_clip(hf)
    with pytest.raises(ModelNotFoundError, match="not a CLIP checkpoint"):
        load_clip(empty / "notes.txt")
    with pytest.raises(ModelNotFoundError, match="CLIP model not found"):
        load_clip("nobody/no-such-clip-model")


def test_bad_checkpoints_raise_input_error(tmp_path: Path) -> None:
    bad = tmp_path / "garbage.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="cannot read the CLIP checkpoint"):
        load_clip(bad)
    torch.save({"foo.weight": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(InputError, match="not an OpenAI/open_clip CLIP state dict"):
        load_clip(tmp_path / "other.pt")
    torch.save({"text_model.embeddings.token_embedding.weight": torch.zeros(2, 2)}, tmp_path / "hf.bin")
    with pytest.raises(InputError, match="Hugging Face CLIP weights: pass the directory"):
        load_clip(tmp_path / "hf.bin")
    clip = ClipModel("openai", random_openai_clip(), input_size=64)
    with pytest.raises(InputError, match=r"\[B, 3, H, W\]"):
        clip.encode_image(torch.rand(3, 64, 64))
