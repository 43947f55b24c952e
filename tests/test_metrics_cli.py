"""`svgshade metrics`: the printed numbers equal compute_metrics; bad input exits 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import svgshade
from svgshade.cli import main
from svgshade.images import load_image as _load_image
from svgshade.metrics import compute_metrics
from svgshade.models.clip import load_clip, openai_state_dict, random_openai_clip, write_clip_tokenizer

DATA = Path(svgshade.__file__).parent / "data"
EX, RES = DATA / "exemplar.svg", DATA / "target.svg"


@pytest.fixture(scope="module")
def target_png(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The target SVG rendered at 40², half-transparent top rows, as an RGBA PNG."""
    scene = svgshade.load_svg(RES)
    with torch.no_grad():
        rgb = svgshade.render(scene, 40, 40, background="white", backend="reference")[..., :3].numpy()
    rgba = np.concatenate([rgb, np.ones((40, 40, 1))], axis=2)
    rgba[:5, :, 3] = 0.5
    path = tmp_path_factory.mktemp("cli") / "target.png"
    Image.fromarray((rgba * 255 + 0.5).astype(np.uint8)).save(path)
    return path


def load_image(path: Path) -> np.ndarray:
    return _load_image(path, exact=True)  # the command's loader, as it calls it


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(["metrics", *map(str, args)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_json_equals_compute_metrics(capsys, target_png: Path) -> None:
    rc, out, _ = _run(capsys, EX, RES, "--target", target_png, "--json", "--backend", "reference")
    assert rc == 0
    got = json.loads(out)
    ref = compute_metrics(svgshade.load_svg(EX), svgshade.load_svg(RES), load_image(target_png),
                          backend="reference")
    assert set(got) == set(ref)
    for k, v in ref.items():
        assert got[k] == pytest.approx(v, abs=1e-12) if v is not None else got[k] is None, k
    # The alpha rows are composited over white: the PNG is not the plain render.
    assert load_image(target_png).shape == (40, 40, 4)
    assert got["sim_cus"] < 1.0


def test_table_reports_absent_clip_metrics(capsys, target_png: Path) -> None:
    rc, out, _ = _run(capsys, EX, RES, "--target", target_png, "--backend", "reference", "--prompt", "a hat")
    assert rc == 0
    lines = dict(line.split(None, 1) for line in out.strip().splitlines())
    assert lines["Sim_exp"] == "n/a (no --clip-model)" and lines["Sim_CLIP"] == "n/a (no --clip-model)"
    assert lines["paths"] == str(len(svgshade.load_svg(RES).paths))
    ref = compute_metrics(svgshade.load_svg(EX), svgshade.load_svg(RES), load_image(target_png),
                          backend="reference")
    assert float(lines["Sim_s"]) == pytest.approx(ref["sim_s"], abs=5e-5)


def test_with_a_clip_checkpoint(capsys, tmp_path: Path, target_png: Path) -> None:
    ckpt = tmp_path / "RN-tiny.pt"
    torch.save(openai_state_dict(random_openai_clip(seed=11)), ckpt)
    rc, out, err = _run(capsys, EX, RES, "--target", target_png, "--backend", "reference",
                        "--prompt", "a cat", "--clip-model", ckpt, "--size", "64")
    assert rc == 2 and "vocab.json and merges.txt" in err  # text needs a tokenizer
    write_clip_tokenizer(tmp_path / "tokenizer")
    rc, out, _ = _run(capsys, EX, RES, "--target", target_png, "--backend", "reference", "--prompt", "a cat",
                      "--clip-model", ckpt, "--size", "64", "--json")
    assert rc == 0
    got = json.loads(out)
    ref = compute_metrics(svgshade.load_svg(EX), svgshade.load_svg(RES), load_image(target_png),
                          prompt="a cat", clip=load_clip(ckpt), size=64, backend="reference")
    assert got["sim_exp"] == pytest.approx(ref["sim_exp"], abs=1e-6)
    assert got["sim_clip"] == pytest.approx(ref["sim_clip"], abs=1e-6)
    rc, out, _ = _run(capsys, EX, RES, "--target", target_png, "--backend", "reference", "--clip-model", ckpt,
                      "--size", "64")
    assert rc == 0 and "n/a (no --prompt)" in out


def test_bad_input_exits_2(capsys, tmp_path: Path, target_png: Path) -> None:
    not_png = tmp_path / "fake.png"
    not_png.write_text("hello")
    not_svg = tmp_path / "fake.svg"
    not_svg.write_text("not xml <")
    cases = [
        ((tmp_path / "missing.svg", RES, "--target", target_png), "exemplar SVG not found"),
        ((EX, tmp_path / "missing.svg", "--target", target_png), "result SVG not found"),
        ((EX, RES, "--target", tmp_path / "missing.png"), "target image"),
        ((EX, RES, "--target", not_png), "cannot read target image"),
        ((EX, not_svg, "--target", target_png), "malformed"),
        ((EX, RES, "--target", target_png, "--clip-model", tmp_path / "nowhere"), "CLIP model not found"),
        ((EX, RES, "--target", target_png, "--size", "4"), "--size"),
    ]
    for args, message in cases:
        rc, out, err = _run(capsys, *args, "--backend", "reference")
        assert rc == 2, args
        assert message in err and len(err.strip().splitlines()) == 1 and out == "", (args, err)
