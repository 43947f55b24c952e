"""``customize`` and ``svgshade customize``: outputs, report, bad input (exit 2, nothing written)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import svgshade
from svgshade.cli import main as cli
from svgshade.config import CustomizeConfig
from svgshade.errors import InputError
from svgshade.optimize.repair import RepairConfig
from svgshade.pipeline import customize
from svgshade.svg import load_svg

DATA = Path(svgshade.__file__).parent / "data"


pytestmark = pytest.mark.usefixtures("one_thread")


def _target_png(tmp_path: Path, size: int = 64) -> tuple[Path, np.ndarray]:
    scene = load_svg(DATA / "target.svg")
    with torch.no_grad():
        rgba = svgshade.render(scene, size, size, backend="reference").numpy()
    path = tmp_path / "target.png"
    Image.fromarray((np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8), "RGBA").save(path)
    return path, rgba


def _mse_to(scene, target: np.ndarray) -> float:
    with torch.no_grad():
        img = svgshade.render(scene, target.shape[1], target.shape[0], background="white",
                              backend="reference").numpy()[..., :3]
    a = target[..., 3:]
    tgt = target[..., :3] * a + (1 - a)
    return float(np.mean((img - tgt) ** 2))


def test_customize_writes_work_folder_and_improves_fit(tmp_path: Path) -> None:
    _, target = _target_png(tmp_path)
    exemplar = load_svg(DATA / "exemplar.svg")
    init = exemplar.clone()
    for i, p in enumerate(init.paths):
        p.id = f"shape{i}"
        p.attrs["data-source"] = f"exemplar:shape{i}"
        p.attrs["class"] = "keep-me"
    work = tmp_path / "work"
    config = CustomizeConfig(work=work, iterations=20, size=64, backend="reference", progress=False,
                             checkpoint_every=10, repair=RepairConfig(enabled=False))
    res = customize(exemplar, target, config, initial=init)
    names = {p.name for p in work.iterdir()}
    assert {"result.svg", "initial.svg", "contact.png", "report.json", "checkpoint.pt"} <= names
    back = load_svg(work / "result.svg")
    assert len(back.paths) == len(exemplar.paths)
    # ids, provenance and other attributes survive into the output SVG.
    assert [p.id for p in back.paths] == [f"shape{i}" for i in range(4)]
    assert all(p.attrs.get("data-source") == f"exemplar:{p.id}" and p.attrs.get("class") == "keep-me"
               for p in back.paths)
    # The optimized SVG fits the target better than the initialization, read back from disk.
    assert _mse_to(back, target) < 0.9 * _mse_to(load_svg(work / "initial.svg"), target)
    report = json.loads((work / "report.json").read_text())
    assert report["paths"] == {"exemplar": 4, "initial": 4, "result": 4}
    assert set(report["timings"]) >= {"align", "optimize", "metrics", "total"}
    assert report["timings"]["optimize"]["iterations_run"] == 20
    if "sim_cus" in report["metrics"]:
        assert report["metrics"]["sim_cus"] == pytest.approx(1 - _mse_to(res.scene, target), abs=2e-3)
    sheet = np.asarray(Image.open(work / "contact.png"))
    assert sheet.shape == (64 + 18, 4 * 64, 3)
    # Running again in the same folder resumes from the final checkpoint: nothing left to do,
    # same result.
    again = customize(exemplar, target, config, initial=init)
    assert again.report["resumed_from"] == 20
    for a, b in zip(res.scene.paths, again.scene.paths, strict=True):
        assert torch.equal(a.points, b.points)
    # Another target in the same folder is a new run, not a resume of the old one.
    other = customize(exemplar, target[::-1].copy(), config, initial=init)
    assert other.report["resumed_from"] is None


def test_work_folder_with_other_files_is_refused(tmp_path: Path) -> None:
    _, target = _target_png(tmp_path)
    work = tmp_path / "busy"
    work.mkdir()
    (work / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="other files"):
        customize(load_svg(DATA / "exemplar.svg"), target,
                  CustomizeConfig(work=work, iterations=1, size=32, backend="reference", progress=False))
    assert (work / "notes.txt").read_text() == "mine" and len(list(work.iterdir())) == 1


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("case", [
    "missing-exemplar", "missing-target", "unreadable-target", "exemplar-not-svg", "output-is-exemplar",
    "output-is-target", "work-has-files", "clip-without-model", "dino-without-model", "unknown-option",
    "bad-option-value", "size-out-of-range", "prompt-without-model", "empty-prompt",
])
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path: Path, case: str, capsys) -> None:
    target, _ = _target_png(tmp_path, 32)
    exemplar = tmp_path / "ex.svg"
    exemplar.write_bytes((DATA / "exemplar.svg").read_bytes())
    (tmp_path / "work").mkdir()
    (tmp_path / "work" / "keep.txt").write_text("keep")
    out = tmp_path / "out.svg"
    args = [str(exemplar), "--target", str(target), "-o", str(out), "--iterations", "1", "--size", "32",
            "--backend", "reference", "--quiet"]
    if case == "missing-exemplar":
        args[0] = str(tmp_path / "nope.svg")
    elif case == "missing-target":
        args[2] = str(tmp_path / "nope.png")
    elif case == "unreadable-target":
        (tmp_path / "bad.png").write_text("not an image")
        args[2] = str(tmp_path / "bad.png")
    elif case == "exemplar-not-svg":
        args[0] = str(tmp_path / "ex.png")
        (tmp_path / "ex.png").write_bytes(target.read_bytes())
    elif case == "output-is-exemplar":
        args[4] = str(exemplar)
    elif case == "output-is-target":
        args[4] = str(tmp_path / "." / "target.png")
    elif case == "work-has-files":
        args += ["--work", str(tmp_path / "work")]
    elif case == "clip-without-model":
        args += ["--loss", "clip"]
    elif case == "dino-without-model":
        args += ["--features", "dino"]
    elif case == "unknown-option":
        args += ["-O", "optimize.lr_pionts=2"]
    elif case == "bad-option-value":
        args += ["--option", "align.min_fit=high"]
    elif case == "size-out-of-range":
        args[args.index("--size") + 1] = "8"
    elif case in ("prompt-without-model", "empty-prompt"):
        args[1:3] = ["--prompt", "reading a book" if case == "prompt-without-model" else "  "]
        if case == "empty-prompt":
            args += ["--sd-model", str(tmp_path)]
    before = _snapshot(tmp_path)
    assert cli(["customize", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("svgshade: error: "), err
    assert _snapshot(tmp_path) == before  # nothing written, nothing overwritten


def test_cli_needs_exactly_one_of_target_and_prompt(tmp_path: Path) -> None:
    for extra in ([], ["--target", "a.png", "--prompt", "a hat"]):
        with pytest.raises(SystemExit) as exc:
            cli(["customize", str(DATA / "exemplar.svg"), "-o", str(tmp_path / "o.svg"), *extra])
        assert exc.value.code == 2


def test_cli_end_to_end_with_alignment(tmp_path: Path, capsys) -> None:
    target, _ = _target_png(tmp_path, 64)
    out = tmp_path / "out.svg"
    rc = cli(["customize", str(DATA / "exemplar.svg"), "--target", str(target), "-o", str(out),
              "--iterations", "6", "--size", "64", "--backend", "reference", "--quiet"])
    assert rc == 0
    work = tmp_path / "out_work"
    assert out.read_bytes() == (work / "result.svg").read_bytes()
    report = json.loads((work / "report.json").read_text())
    assert report["paths"]["result"] == len(load_svg(out).paths) == report["paths"]["initial"]
    assert "matches" in report["alignment"] and report["alignment"]["size"] == [64, 64]
    assert report["timings"]["align"] > 0 and report["timings"]["optimize"]["iterations_run"] == 6
    assert f"wrote {out}" in capsys.readouterr().out


def test_cli_prompt_mode_calls_the_concept_stage(tmp_path: Path, monkeypatch) -> None:
    import svgshade.concept.pipeline as concept

    _, rgba = _target_png(tmp_path, 48)
    calls: list[dict] = []

    def fake_prompt_to_image(exemplar, prompt, **kw):  # noqa: ANN001, ANN003, ANN202
        calls.append({"prompt": prompt, "paths": len(exemplar.paths), **kw})
        return rgba

    monkeypatch.setattr(concept, "prompt_to_image", fake_prompt_to_image)
    out = tmp_path / "p.svg"
    rc = cli(["customize", str(DATA / "exemplar.svg"), "--prompt", "with a halo", "--sd-model", str(tmp_path),
              "--samples", "3", "--steps", "7", "-o", str(out), "--iterations", "2", "--size", "48",
              "--backend", "reference", "--quiet"])
    assert rc == 0 and len(calls) == 1
    c = calls[0]
    got = (c["prompt"], c["paths"], c["samples"], c["steps"], c["sd_model"])
    assert got == ("with a halo", 4, 3, 7, tmp_path)
    work = tmp_path / "p_work"
    saved = np.asarray(Image.open(work / "target.png")).astype(np.float32) / 255
    assert np.abs(saved - rgba).max() < 1 / 255 + 1e-6  # the generated image is kept
    assert json.loads((work / "report.json").read_text())["prompt"] == "with a halo"


@pytest.mark.slow
def test_killed_cli_run_resumes_to_the_uninterrupted_result(tmp_path: Path) -> None:
    """SIGKILL a real `svgshade customize` after its first checkpoint, rerun it, compare."""
    import os
    import signal
    import subprocess
    import sys
    import time

    target, _ = _target_png(tmp_path, 32)

    def cmd(out: Path) -> list[str]:
        return [sys.executable, "-m", "svgshade", "customize", str(DATA / "exemplar.svg"), "--target",
                str(target), "-o", str(out), "--iterations", "30", "--size", "32", "--checkpoint-every", "3",
                "--backend", "reference", "--quiet"]

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    assert subprocess.run(cmd(tmp_path / "a.svg"), env=env, capture_output=True).returncode == 0
    proc = subprocess.Popen(cmd(tmp_path / "b.svg"), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ckpt = tmp_path / "b_work" / "checkpoint.pt"
    deadline = time.time() + 120
    while not ckpt.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ckpt.exists() and not (tmp_path / "b.svg").exists(), "the run ended before it could be killed"
    killed_at = torch.load(ckpt, weights_only=False)["iteration"]
    assert 0 < killed_at < 30
    assert subprocess.run(cmd(tmp_path / "b.svg"), env=env, capture_output=True).returncode == 0
    report = json.loads((tmp_path / "b_work" / "report.json").read_text())
    assert report["resumed_from"] >= killed_at
    a, b = load_svg(tmp_path / "a.svg"), load_svg(tmp_path / "b.svg")
    for p, q in zip(a.paths, b.paths, strict=True):
        assert (p.points - q.points).abs().max() <= 1e-6
        assert torch.equal(p.fill, q.fill)


def test_cli_option_reaches_the_optimizer(tmp_path: Path) -> None:
    target, _ = _target_png(tmp_path, 32)
    out = tmp_path / "frozen.svg"
    rc = cli(["customize", str(DATA / "exemplar.svg"), "--target", str(target), "-o", str(out),
              "--iterations", "3", "--size", "32", "--backend", "reference", "--quiet",
              "-O", "optimize.optimize_points=false", "--option", "optimize.optimize_colors=0"])
    assert rc == 0
    work = tmp_path / "frozen_work"
    report = json.loads((work / "report.json").read_text())
    assert report["config"]["optimize_points"] is False and report["config"]["optimize_colors"] is False
    # nothing may move: the result is the aligned initial Scene
    for p, q in zip(load_svg(out).paths, load_svg(work / "initial.svg").paths, strict=True):
        assert torch.equal(p.points, q.points) and torch.equal(p.fill, q.fill)
