"""The batch manifest: rows checked by CustomizeConfig.from_options and customize's pre-checks
before anything runs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import svgshade
from svgshade.batch import job as jobmod
from svgshade.batch.manifest import read_manifest
from svgshade.cli import main
from svgshade.errors import InputError

EXEMPLAR = Path(svgshade.__file__).parent / "data" / "exemplar.svg"


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "ex.svg").write_bytes(EXEMPLAR.read_bytes())
    (tmp_path / "in" / "t.png").write_bytes(b"\x89PNG not really")  # existence is all rows check
    return tmp_path


def test_csv_rows_checked_with_line_numbers_and_reasons(folder: Path) -> None:
    m = folder / "jobs.csv"
    m.write_text(
        "id,exemplar,target,prompt,iterations,size,features,reclaim,Dino_Model\n"
        "ok1,in/ex.svg,in/t.png,,5,32,,yes,\n"                      # 2
        "ok2,in/ex.svg,,a hat,5,32,,,\n"                             # 3: prompt without sd-model
        "bad-int,in/ex.svg,in/t.png,,five,32,,,\n"                   # 4
        "bad-choice,in/ex.svg,in/t.png,,5,32,sift,,\n"              # 5
        "\n"
        "ok1,in/ex.svg,in/t.png,,5,32,,,\n"                          # 7: id used on line 2
        "both,in/ex.svg,in/t.png,a hat,5,32,,,\n"                   # 8
        "nosrc,in/ex.svg,,,5,32,,,\n"                                 # 9
        "\"quoted\nid\",in/ex.svg,in/t.png,,5,32,,,\n"               # 10-11: a cell over two lines
        "missing,in/nope.svg,in/t.png,,5,32,,,\n"                    # 12
        "small,in/ex.svg,in/t.png,,5,8,,,\n"                         # 13: size < 16 (customize's check)
        "switch,in/ex.svg,in/t.png,,5,32,,maybe,\n"                  # 14
        "dino,in/ex.svg,in/t.png,,5,32,dino,,\n"                     # 15: dino without dino-model
        "../up,in/ex.svg,in/t.png,,5,32,,,\n"                        # 16
        "short,in/ex.svg\n",                                          # 17
        encoding="utf-8")
    rows, errors = read_manifest(m)
    assert [r.id for r in rows] == ["ok1"]
    assert rows[0].options["exemplar"] == str((folder / "in" / "ex.svg").resolve())
    assert rows[0].options["target"] == str((folder / "in" / "t.png").resolve())
    got = {e.line: e.reason for e in errors}
    assert sorted(got) == [3, 4, 5, 7, 8, 9, 11, 12, 13, 14, 15, 16, 17]
    assert "sd-model" in got[3]
    assert got[4] == "option 'iterations' takes an integer, got 'five'"
    assert got[5] == "option 'features' takes weightfree or dino, got 'sift'"
    assert "already used on line 2" in got[7]
    assert "exactly one of target and prompt" in got[8] and "exactly one" in got[9]
    assert "not a usable folder name" in got[11] and "not a usable folder name" in got[16]
    assert "nope.svg does not exist" in got[12]
    assert "size must be between 16 and 4096" in got[13]
    assert got[14] == "option 'reclaim' takes true or false, got 'maybe'"
    assert "dino-model" in got[15]
    assert "2 cells for 9 columns" in got[17]
    # the row became customize's config: the switch set the reclaim stage, the batch owns the
    # work folder and the progress bars
    cfg = jobmod.parse_options(rows[0].options, folder / "out").config
    assert cfg.reclaim.enabled is True and cfg.iterations == 5 and cfg.size == 32
    assert cfg.work == folder / "out" and cfg.progress is False


def test_jsonl_same_rules_unknown_and_reserved_options(folder: Path) -> None:
    m = folder / "jobs.jsonl"
    lines = [
        {"id": "a", "exemplar": "in/ex.svg", "target": "in/t.png", "iterations": 5, "seed": 3},
        {"id": "b", "exemplar": "in/ex.svg", "target": "in/t.png", "iteratons": 5},
        {"id": "c", "exemplar": "in/ex.svg", "target": "in/t.png", "output": "x.svg"},
        {"id": "d", "exemplar": "in/ex.svg", "target": "in/t.png", "finetune_steps": 0},
        {"id": "e", "exemplar": "in/ex.svg", "target": "in/t.png", "optimize.lr_points": 2.5,
         "align.min_fit": 0.5, "lambda": "0.1,0.3"},
        {"id": "f", "exemplar": "in/ex.svg", "target": "in/t.png", "optimize.iterations": 3},
        {"id": "g", "exemplar": "in/ex.svg", "target": "in/t.png", "lambda": "0.1"},
    ]
    text = "\n".join(json.dumps(x) for x in lines) + "\n# a comment\n[1, 2]\n{broken\n"
    m.write_text(text, encoding="utf-8")
    rows, errors = read_manifest(m)
    assert [r.id for r in rows] == ["a", "e"]
    got = {e.line: e.reason for e in errors}
    assert got[2].startswith("unknown customize option 'iteratons': use ")
    assert "set by the batch itself" in got[3]
    assert "finetune-steps must be >= 1" in got[4]
    assert "takes iterations from the run's 'iterations' option" in got[6]
    assert got[7] == "option 'lambda' takes START,END, got '0.1'"
    assert got[9] == "not a JSON object" and "not a JSON object" in got[10]
    assert all("\n" not in r for r in got.values())
    # stage fields reach their stage; the key follows them
    e = jobmod.parse_options(rows[1].options).config
    assert e.optimize.lr_points == 2.5 and e.align.register.min_fit == 0.5
    assert (e.optimize.lambda_start, e.optimize.lambda_end) == (0.1, 0.3)
    assert rows[0].key != rows[1].key


def test_job_key_follows_content_and_options(folder: Path) -> None:
    base = {"exemplar": str(folder / "in" / "ex.svg"), "target": str(folder / "in" / "t.png"),
            "iterations": 5}
    k0 = jobmod.job_key(jobmod.parse_options(base, folder / "o"))
    assert jobmod.job_key(jobmod.parse_options(dict(base), folder / "other")) == k0  # not the folder
    assert jobmod.job_key(jobmod.parse_options({**base, "iterations": 6}, folder / "o")) != k0
    assert jobmod.job_key(jobmod.parse_options({**base, "reclaim.min_iou": 0.9}, folder / "o")) != k0
    (folder / "in" / "t.png").write_bytes(b"\x89PNG changed")
    assert jobmod.job_key(jobmod.parse_options(base, folder / "o")) != k0


def test_path_options_cover_every_path_field() -> None:
    """A path column resolves against the manifest's folder: every Path field of the config must
    be one (``work`` aside: the batch sets it)."""
    import dataclasses
    import typing

    from svgshade.config import ConceptConfig, CustomizeConfig

    def path_fields(cls: type) -> set[str]:
        hints = typing.get_type_hints(cls)
        return {f.name for f in dataclasses.fields(cls) if Path in typing.get_args(hints[f.name])}

    top = {n.replace("_", "-") for n in path_fields(CustomizeConfig)} - {"work"}
    stage = {"concept." + n.replace("_", "-") for n in path_fields(ConceptConfig)}
    assert top | stage <= set(jobmod.PATH_OPTIONS)
    flat = {n: "/x" for n in jobmod.PATH_OPTIONS if n not in ("exemplar", "target")}
    cfg = CustomizeConfig.from_options(flat)
    got = (cfg.dino_model, cfg.clip_model, cfg.concept.sd_model, cfg.concept.concept)
    assert got == (Path("/x"),) * 4


def test_cli_refuses_bad_invocations(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["batch", str(folder / "none.csv"), "-o", str(folder / "out")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (folder / "taken").mkdir()
    (folder / "taken" / "mine.txt").write_text("x")
    m = folder / "m.csv"
    m.write_text("id,exemplar,target\na,in/ex.svg,in/t.png\n")
    assert main(["batch", str(m), "-o", str(folder / "taken"), "--quiet"]) == 2
    assert "already holds other files" in capsys.readouterr().err
    assert (folder / "taken" / "mine.txt").read_text() == "x"
    with pytest.raises(InputError, match="no rows"):
        (folder / "empty.csv").write_text("id,exemplar,target\n")
        read_manifest(folder / "empty.csv")


def test_ray_flag_without_ray_says_what_to_install(folder: Path, monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets where it is not installed
    m = folder / "m.csv"
    m.write_text("id,exemplar,target\na,in/ex.svg,in/t.png\n")
    assert main(["batch", str(m), "-o", str(folder / "out"), "--ray", "auto"]) == 2
    err = capsys.readouterr().err
    assert 'pip install "svgshade[ray]"' in err and len(err.strip().splitlines()) == 1
    assert not (folder / "out").exists()  # nothing written


def test_failure_reasons_are_one_line() -> None:
    from svgshade.errors import SvgParseError

    assert jobmod.failure_reason(MemoryError()) == "out of memory"
    msg = "[enforce fail at alloc_cpu.cpp:117] DefaultCPUAllocator: can't allocate memory: you tried 9 GB"
    assert jobmod.failure_reason(RuntimeError(msg)) == f"out of memory: {msg}"
    assert jobmod.failure_reason(SvgParseError("exemplar x.svg is not an SVG file")) == \
        "exemplar x.svg is not an SVG file"
    assert jobmod.failure_reason(ValueError("first\nsecond")) == "ValueError: first"


def test_progress_bar_over_jobs_and_failed_rows_reported(folder: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from svgshade.batch import run_batch

    m = folder / "m.csv"  # t.png is not an image: both jobs fail fast, before any rendering
    m.write_text("id,exemplar,target\na,in/ex.svg,in/t.png\nb,in/ex.svg,in/t.png\nc,in/ex.svg,in/no.png\n")
    res = run_batch(m, folder / "out", workers=0, progress=True, gallery=False,
                    log=lambda line: print(line, file=sys.stderr))
    err = capsys.readouterr().err
    assert "bad row: line 4 (c)" in err and err.index("bad row") < err.index("batch:")
    assert "2/2" in err and "failed=2" in err and "job" in err  # tqdm: jobs done/total, rate, ETA
    assert "a (line 2) failed: cannot read target image" in err
    assert [r["status"] for r in res.records] == ["failed", "failed", "invalid"]
    assert (folder / "out" / "summary.csv").read_text().count("\n") == 4
