"""Custom Diffusion fine-tuning on a tiny SD built in code, through the same loader as real weights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("diffusers")
pytest.importorskip("transformers")

from svgshade.concept import finetune as ft  # noqa: E402
from svgshade.concept.models import load_sd_components, resolve_sd_model  # noqa: E402
from svgshade.concept.tiny import build_tiny_sd  # noqa: E402
from svgshade.errors import InputError, ModelNotFoundError  # noqa: E402


def _exemplar() -> np.ndarray:
    img = np.full((64, 64, 3), 255, np.uint8)
    img[12:52, 14:50] = (220, 40, 40)
    img[22:38, 26:40] = (30, 30, 200)
    return img


@pytest.fixture(scope="module")
def tiny_sd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tiny_sd(tmp_path_factory.mktemp("tinysd") / "sd")


@pytest.fixture(scope="module")
def trained(tiny_sd: Path, tmp_path_factory: pytest.TempPathFactory) -> ft.FinetuneResult:
    cfg = ft.FinetuneConfig(steps=25, lr=2e-2, image_size=64, progress=False, seed=3)
    return ft.finetune(_exemplar(), tiny_sd, tmp_path_factory.mktemp("concept") / "c", cfg, device="cpu")


def test_only_attn2_kv_and_token_change(tiny_sd: Path, trained: ft.FinetuneResult) -> None:
    base = load_sd_components(tiny_sd)
    unet = trained.models["unet"]
    base_sd = base["unet"].state_dict()
    new_sd = unet.state_dict()
    proc_keys = [k for k in new_sd if ".processor." in k]
    assert proc_keys and all(".attn2.processor.to_" in k for k in proc_keys)
    for k, v in base_sd.items():  # every original UNet weight is bit-identical
        assert torch.equal(new_sd[k], v), k
    assert set(new_sd) - set(base_sd) == set(proc_keys)
    changed = 0
    for k in proc_keys:  # the trainable copies moved away from the frozen to_k / to_v
        orig = base_sd[k.replace("processor.to_k_custom_diffusion", "to_k")
                       .replace("processor.to_v_custom_diffusion", "to_v")]
        changed += int(not torch.equal(new_sd[k], orig))
    assert changed == len(proc_keys)
    vae_b, vae_n = base["vae"].state_dict(), trained.models["vae"].state_dict()
    assert vae_b.keys() == vae_n.keys() and all(torch.equal(vae_b[k], vae_n[k]) for k in vae_b)
    te_b, te_n = base["text_encoder"].state_dict(), trained.models["text_encoder"].state_dict()
    emb_key = [k for k in te_b if k.endswith("token_embedding.weight")][0]
    for k, v in te_b.items():
        if k != emb_key:
            assert torch.equal(te_n[k], v), k
    n_old = te_b[emb_key].shape[0]
    assert te_n[emb_key].shape[0] == n_old + 1 and trained.token_id == n_old
    assert torch.equal(te_n[emb_key][:n_old], te_b[emb_key])  # only the V* row differs
    init_id = base["tokenizer"].convert_tokens_to_ids("ktn</w>")
    assert not torch.equal(te_n[emb_key][n_old], te_b[emb_key][init_id])


def _denoise_loss(comps: dict, hidden: torch.Tensor, image: np.ndarray) -> float:
    """Independent fixed-noise evaluation of the training objective (epsilon MSE)."""
    from diffusers import DDPMScheduler

    sched = DDPMScheduler.from_config(comps["scheduler"].config)
    g = torch.Generator().manual_seed(123)
    px = torch.from_numpy(image).permute(2, 0, 1)[None].float() / 127.5 - 1
    with torch.no_grad():
        lat = comps["vae"].encode(px).latent_dist.mean * comps["vae"].config.scaling_factor
        total = 0.0
        ts = [50, 200, 400, 600, 800, 950]
        for t in ts:
            noise = torch.randn(lat.shape, generator=g)
            tt = torch.tensor([t])
            pred = comps["unet"](sched.add_noise(lat, noise, tt), tt, hidden).sample
            total += float(torch.mean((pred - noise) ** 2))
    return total / len(ts)


def test_loss_falls(tiny_sd: Path, trained: ft.FinetuneResult) -> None:
    base = load_sd_components(tiny_sd)
    tok = base["tokenizer"]
    ft.add_token(tok, base["text_encoder"], "<new1>", "ktn")
    ids = tok("A clipart of <new1>", padding="max_length", max_length=77, return_tensors="pt").input_ids
    with torch.no_grad():
        h0 = base["text_encoder"](ids)[0]
        h1 = trained.models["text_encoder"](ids)[0]
    before = _denoise_loss(base, h0, _exemplar())
    after = _denoise_loss(trained.models, h1, _exemplar())
    assert after < 0.93 * before, (before, after)
    assert np.mean(trained.losses[-8:]) < np.mean(trained.losses[:8])


def _images(pipe, prompt: str, seed: int = 7) -> np.ndarray:
    pipe.set_progress_bar_config(disable=True)
    g = torch.Generator().manual_seed(seed)
    return pipe(prompt, num_inference_steps=3, guidance_scale=5.0, generator=g, output_type="np").images[0]


def test_delta_loads_into_plain_diffusers(tiny_sd: Path, trained: ft.FinetuneResult) -> None:
    from diffusers import StableDiffusionPipeline

    from svgshade.concept.sample import load_concept_pipeline

    concept = trained.concept_dir
    prompt = "<new1> cat"
    # 1. a plain diffusers pipeline, diffusers' own loaders only
    plain = StableDiffusionPipeline.from_pretrained(tiny_sd, safety_checker=None,
                                                    requires_safety_checker=False)
    base_img = _images(plain, "ktn cat")
    plain.unet.load_attn_procs(concept, weight_name=ft.ATTN_WEIGHTS, _pipeline=plain)
    plain.load_textual_inversion(concept)  # default file name learned_embeds.safetensors
    img_plain = _images(plain, prompt)
    # 2. svgshade's own loader
    ours, token = load_concept_pipeline(tiny_sd, concept, device="cpu")
    assert token == "<new1>"
    img_ours = _images(ours, prompt)
    # 3. the in-memory trained modules
    m = trained.models
    mem = StableDiffusionPipeline(vae=m["vae"], text_encoder=m["text_encoder"], tokenizer=m["tokenizer"],
                                  unet=m["unet"], scheduler=plain.scheduler, safety_checker=None,
                                  feature_extractor=None, requires_safety_checker=False)
    img_mem = _images(mem, prompt)
    np.testing.assert_array_equal(img_plain, img_ours)
    np.testing.assert_allclose(img_ours, img_mem, atol=2e-4)
    assert np.abs(img_ours - base_img).max() > 1e-2  # the delta really is applied


def test_reproducible_with_seed(tiny_sd: Path, tmp_path: Path) -> None:
    cfg = ft.FinetuneConfig(steps=1, lr=1e-3, image_size=64, progress=False, seed=11)
    a = ft.finetune(_exemplar(), tiny_sd, tmp_path / "a", cfg, device="cpu")
    b = ft.finetune(_exemplar(), tiny_sd, tmp_path / "b", cfg, device="cpu")
    assert a.losses == b.losses
    sa = torch.load(tmp_path / "a" / ft.ATTN_WEIGHTS, weights_only=True)
    sb = torch.load(tmp_path / "b" / ft.ATTN_WEIGHTS, weights_only=True)
    assert sa.keys() == sb.keys()
    for k in sa:
        if isinstance(sa[k], torch.Tensor):
            assert torch.equal(sa[k], sb[k]), k
    c = ft.finetune(_exemplar(), tiny_sd, tmp_path / "c", ft.FinetuneConfig(
        steps=1, lr=1e-3, image_size=64, progress=False, seed=12), device="cpu")
    assert c.losses != a.losses


def test_augment_known_transforms() -> None:
    img = np.zeros((16, 16, 3), np.uint8)
    img[:, :4] = 200
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(ft.augment(img, rng, 1.0, (1.0, 1.0)), img[:, ::-1])
    np.testing.assert_array_equal(ft.augment(img, rng, 0.0, (1.0, 1.0)), img)
    small = ft.augment(np.zeros((16, 16, 3), np.uint8), rng, 0.0, (0.5, 0.5))
    assert (small == 0).all(axis=2).sum() == 64 and (small == 255).all(axis=2).sum() == 256 - 64


def test_bad_inputs(tiny_sd: Path, tmp_path: Path) -> None:
    with pytest.raises(ModelNotFoundError, match="runwayml/stable-diffusion-v1-5"):
        resolve_sd_model(tmp_path / "missing")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "model_index.json").write_text("{}")
    with pytest.raises(ModelNotFoundError, match="unet/"):
        resolve_sd_model(broken)
    with pytest.raises(InputError):
        ft.FinetuneConfig(steps=0).validate()
    with pytest.raises(InputError):
        ft.render_exemplar(np.zeros((4, 4)), 8)
    with pytest.raises(ModelNotFoundError, match="not a saved svgshade concept"):
        ft.read_concept_meta(tmp_path)


def test_hf_cache_offline(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A repo id is looked up in the (empty) local cache only: one clear error, no network."""
    import huggingface_hub

    calls = []
    real = huggingface_hub.snapshot_download

    def spy(*a, **k):
        calls.append(k.get("local_files_only"))
        return real(*a, **{**k, "cache_dir": str(tmp_path)})

    monkeypatch.setattr(huggingface_hub, "snapshot_download", spy)
    with pytest.raises(ModelNotFoundError, match="Hugging Face cache"):
        resolve_sd_model(None)
    assert calls and all(c is True for c in calls)


def test_concept_of_another_model_is_refused(tiny_sd: Path, trained: ft.FinetuneResult,
                                             tmp_path: Path) -> None:
    """K/V of the wrong width would load silently in diffusers and fail mid-sampling: refuse early."""
    import shutil

    from svgshade.concept.sample import load_concept_pipeline

    bad = tmp_path / "bad"
    shutil.copytree(trained.concept_dir, bad)
    state = torch.load(bad / ft.ATTN_WEIGHTS, weights_only=True)
    state = {k: (v[:, :16].clone() if isinstance(v, torch.Tensor) else v) for k, v in state.items()}
    torch.save(state, bad / ft.ATTN_WEIGHTS)
    with pytest.raises(InputError, match="does not fit this Stable Diffusion model"):
        load_concept_pipeline(tiny_sd, bad, device="cpu")


def test_half_precision_plumbing(tiny_sd: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The GPU recipe's dtypes (frozen UNet/VAE in bf16, trainable K/V and text encoder in fp32),
    exercised on the CPU: finite losses, fp32 delta on disk."""
    monkeypatch.setattr(ft, "half_dtype", lambda _d: torch.bfloat16)
    r = ft.finetune(_exemplar(), tiny_sd, tmp_path / "c", ft.FinetuneConfig(
        steps=2, lr=1e-3, image_size=64, progress=False), device="cpu")
    assert all(np.isfinite(r.losses))
    unet = r.models["unet"]
    kv = [p for n, p in unet.named_parameters() if ".processor." in n]
    frozen = [p for n, p in unet.named_parameters() if ".processor." not in n]
    assert {p.dtype for p in kv} == {torch.float32} and {p.dtype for p in frozen} == {torch.bfloat16}
    assert r.models["text_encoder"].dtype == torch.float32
    state = torch.load(tmp_path / "c" / ft.ATTN_WEIGHTS, weights_only=True)
    assert {v.dtype for v in state.values() if isinstance(v, torch.Tensor)} == {torch.float32}
