"""Prompt mode in a batch: one concept fine-tuned per exemplar, reused by all of its prompts
(tiny random-config Stable Diffusion built in code; no weights are downloaded)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

pytest.importorskip("diffusers")
pytest.importorskip("transformers")

import svgshade  # noqa: E402
from svgshade.batch import run_batch  # noqa: E402
from svgshade.concept.tiny import build_tiny_sd  # noqa: E402

DATA = Path(svgshade.__file__).parent / "data"


def test_one_concept_per_exemplar_reused_by_its_prompts(tmp_path: Path, glr, one_thread) -> None:
    sd = build_tiny_sd(tmp_path / "sd")
    (tmp_path / "a.svg").write_bytes((DATA / "exemplar.svg").read_bytes())
    (tmp_path / "b.svg").write_bytes((DATA / "target.svg").read_bytes())
    common = "sd-model,samples,steps,finetune-steps,finetune-size,device,iterations,size"
    opts = f"{sd},1,2,2,64,cpu,1,32"
    m = tmp_path / "jobs.csv"
    m.write_text(f"id,exemplar,prompt,{common}\n"
                 f"a-hat,a.svg,wearing a hat,{opts}\n"
                 f"b-hat,b.svg,wearing a hat,{opts}\n"
                 f"a-book,a.svg,reading a book,{opts}\n")
    out = tmp_path / "out"
    res = run_batch(m, out, workers=0, progress=False)
    assert res.ok, [r["reason"] for r in res.records]
    concepts = {i: json.loads((out / i / "report.json").read_text())["batch"]["concept"]
                for i in ("a-hat", "b-hat", "a-book")}
    assert concepts["a-hat"]["folder"] == concepts["a-book"]["folder"] != concepts["b-hat"]["folder"]
    assert [concepts[i]["reused"] for i in ("a-hat", "b-hat", "a-book")] == [False, False, True]
    assert sorted(p.name for p in (out / "_concepts").iterdir() if p.is_dir()) == sorted(
        {Path(c["folder"]).name for c in concepts.values()})
    for i, c in concepts.items():  # each job's stage 1 used the cached concept instead of fine-tuning
        man = json.loads((out / i / "concept" / "manifest.json").read_text())
        assert man["stages"]["concept"]["reused"] is True
        assert man["stages"]["concept"]["concept_dir"] == str(Path(c["folder"]).resolve())
        assert not (out / i / "concept" / "concept").exists()
        assert (out / i / "target.png").is_file() and (out / i / "result.svg").is_file()
    assert json.loads((out / "a-book" / "report.json").read_text())["prompt"] == "reading a book"
    with open(out / "summary.csv", newline="") as f:
        s = {r["id"]: r for r in csv.DictReader(f)}
    assert s["a-book"]["mode"] == "prompt" and s["a-book"]["target"] == str(out / "a-book" / "target.png")
    # a new prompt for a known exemplar, in a later run, reuses the concept too
    m.write_text(m.read_text() + f"a-cup,a.svg,holding a cup,{opts}\n")
    run_batch(m, out, workers=0, progress=False)
    c = json.loads((out / "a-cup" / "report.json").read_text())["batch"]["concept"]
    assert c == {"folder": concepts["a-hat"]["folder"], "reused": True}
