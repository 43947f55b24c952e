"""Stage 1 end to end on tiny models: prompt_to_image, rerun skipping, and the CLI commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("diffusers")
pytest.importorskip("transformers")

import svgshade  # noqa: E402
from svgshade.cli import main  # noqa: E402
from svgshade.concept import pipeline as pl  # noqa: E402
from svgshade.concept.background import mask_flood  # noqa: E402
from svgshade.concept.finetune import FinetuneConfig  # noqa: E402
from svgshade.concept.tiny import build_tiny_clip, build_tiny_sd  # noqa: E402

EXEMPLAR = Path(svgshade.__file__).parent / "data" / "exemplar.svg"


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("models")
    sd = build_tiny_sd(root / "sd")
    clip = build_tiny_clip(root / "clip", image_size=32)
    concept = root / "concept"  # made by the CLI (checked in test_cli_finetune_and_sample)
    rc = main(["finetune", str(EXEMPLAR), "--sd-model", str(sd), "-o", str(concept), "--steps", "2",
               "--size", "64", "--device", "cpu"])
    return {"sd": sd, "clip": clip, "concept": concept, "rc": rc}


def _png(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _fail(*_a, **_k):
    raise AssertionError("this stage should have been skipped")


def test_prompt_to_image_end_to_end_and_rerun(models: dict[str, Path], tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    scene = svgshade.load_svg(EXEMPLAR)
    kw = dict(sd_model=models["sd"], clip_model=models["clip"], samples=2, steps=2, work=work, seed=4,
              device="cpu", finetune_config=FinetuneConfig(steps=3, image_size=64), progress=False)
    out = pl.prompt_to_image(scene, "reading a book", **kw)
    assert out.shape == (64, 64, 4) and out.dtype == np.float32
    assert 0.0 <= out.min() and out.max() <= 1.0
    # the training image is svgshade's own render of the exemplar on white
    ref = svgshade.render(scene, 64, 64, background="white").detach().numpy()[..., :3]
    assert np.abs(_png(work / "exemplar_train.png") / 255.0 - ref).max() <= 1 / 255 + 1e-6
    # chosen = argmax of the recorded CLIP scores; RGB = chosen sample; alpha = background mask
    scores = json.loads((work / "samples" / "scores.json").read_text())
    best = max(scores["scores"], key=scores["scores"].get)
    assert scores["order"][0] == best and scores["text"] == "reading a book"
    chosen = _png(work / "chosen.png")
    np.testing.assert_array_equal(chosen, _png(work / best))
    np.testing.assert_allclose(out[..., :3], chosen / 255.0, atol=1e-6)
    np.testing.assert_array_equal(out[..., 3] > 0.5, mask_flood(chosen))
    man = json.loads((work / "manifest.json").read_text())
    assert set(man["stages"]) == {"concept", "samples", "rank", "mask"}
    assert man["stages"]["samples"]["prompt"].startswith("<new1> reading a book, minimal flat 2d vector.")
    assert (work / "concept" / "pytorch_custom_diffusion_weights.bin").is_file()
    assert len(list((work / "samples").glob("sample_*.png"))) == 2

    # rerun with the same inputs: every stage is skipped, same result
    import svgshade.concept.sample as sample_mod

    monkeypatch.setattr(pl, "finetune", _fail)
    monkeypatch.setattr(sample_mod, "generate", _fail)
    np.testing.assert_array_equal(pl.prompt_to_image(scene, "reading a book", **kw), out)
    # a new prompt resamples but reuses the concept
    monkeypatch.undo()
    monkeypatch.setattr(pl, "finetune", _fail)
    pl.prompt_to_image(scene, "a cat", **kw)
    assert json.loads((work / "samples" / "scores.json").read_text())["text"] == "a cat"
    # a missing output makes its stage rerun (only that one)
    (work / "mask.png").unlink()
    monkeypatch.setattr(sample_mod, "generate", _fail)
    pl.prompt_to_image(scene, "a cat", **kw)
    assert (work / "mask.png").is_file()


def test_given_concept_skips_training(models: dict[str, Path], tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pl, "finetune", _fail)
    out = pl.prompt_to_image(EXEMPLAR, "a cat", sd_model=models["sd"], clip_model=None, samples=1,
                             steps=2, concept=models["concept"], work=tmp_path / "w", device="cpu",
                             progress=False)
    assert out.shape == (64, 64, 4)
    man = json.loads((tmp_path / "w" / "manifest.json").read_text())
    assert man["stages"]["concept"]["reused"] is True
    # fixed seeds: sample i is the same image whatever K is
    pl.prompt_to_image(EXEMPLAR, "a cat", sd_model=models["sd"], clip_model=None, samples=2, steps=2,
                       concept=models["concept"], work=tmp_path / "w2", device="cpu", progress=False)
    s0 = _png(tmp_path / "w" / "samples" / "sample_00.png")
    np.testing.assert_array_equal(s0, _png(tmp_path / "w2" / "samples" / "sample_00.png"))
    assert np.abs(s0.astype(int) - _png(tmp_path / "w2" / "samples" / "sample_01.png")).max() > 0


def test_cli_finetune_and_sample(models: dict[str, Path], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    concept = models["concept"]
    assert models["rc"] == 0 and (concept / "learned_embeds.safetensors").is_file()
    meta = json.loads((concept / "concept.json").read_text())
    assert meta["config"]["steps"] == 2 and meta["train_prompt"] == "A clipart of <new1>"
    out = tmp_path / "samples"
    rc = main(["sample", "--sd-model", str(models["sd"]), "--concept", str(concept), "--prompt", "a cat",
               "--clip-model", str(models["clip"]), "--samples", "2", "--steps", "2", "-o", str(out),
               "--scheduler", "ddim"])
    assert rc == 0
    scores = json.loads((out / "scores.json").read_text())
    best = max(scores["scores"], key=scores["scores"].get)
    np.testing.assert_array_equal(_png(out / "chosen.png"), _png(out / best))
    capsys.readouterr()
    rc = main(["sample", "--sd-model", str(tmp_path / "nope"), "--concept", str(concept), "--prompt", "x",
               "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "runwayml/stable-diffusion-v1-5" in err
    rc = main(["finetune", str(tmp_path / "missing.svg"), "--sd-model", str(models["sd"]),
               "-o", str(tmp_path / "c2")])
    assert rc == 2


def test_customize_prompt_end_to_end(models: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "out.svg"
    rc = main(["customize", str(EXEMPLAR), "--prompt", "a cat", "--sd-model", str(models["sd"]),
               "--concept", str(models["concept"]), "--clip-model", str(models["clip"]), "--samples", "2",
               "--steps", "2", "--iterations", "2", "--size", "32", "-o", str(out),
               "--work", str(tmp_path / "work"), "--quiet"])
    assert rc == 0
    scene = svgshade.load_svg(out)
    assert len(scene.paths) > 0
    concept_work = tmp_path / "work" / "concept"
    assert (concept_work / "chosen_rgba.png").is_file() and (concept_work / "manifest.json").is_file()


class _Stop(Exception):
    pass


def test_cpu_warning_gives_the_benchmark_estimate(models: dict[str, Path], tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """On the CPU with a full-size model the user is told the projected time before any work."""
    monkeypatch.setattr(pl, "_is_full_size", lambda _m: True)

    def stop(*_a, **_k):
        raise _Stop

    monkeypatch.setattr(pl, "finetune", stop)
    cfg = FinetuneConfig(steps=250, image_size=64)
    with pytest.warns(RuntimeWarning, match=r"no GPU.*about (\d+\.\d) h") as rec, pytest.raises(_Stop):
        pl.prompt_to_image(EXEMPLAR, "a cat", sd_model=models["sd"], samples=8, steps=50,
                           work=tmp_path / "w", device="cpu", finetune_config=cfg, progress=False)
    hours = 250 * pl.CPU_TRAIN_STEP_S + 8 * (50 * pl.CPU_SAMPLE_STEP_S + pl.CPU_VAE_DECODE_S)
    assert f"about {hours / 3600:.1f} h" in str(rec[0].message)
    monkeypatch.setattr(pl, "_is_full_size", lambda _m: False)  # tiny models: no warning
    with pytest.raises(_Stop):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            pl.prompt_to_image(EXEMPLAR, "a cat", sd_model=models["sd"], samples=1, steps=2,
                               work=tmp_path / "w2", device="cpu", finetune_config=cfg, progress=False)
