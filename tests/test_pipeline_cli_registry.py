"""The command line package: every subcommand registered and in --help; one whose optional
packages are missing says what to install (exit 2, one line); `python -m svgshade` works."""

from __future__ import annotations

import subprocess
import sys

import pytest

from svgshade import cli
from svgshade.cli import finetune, main

NAMES = ("render", "customize", "metrics", "finetune", "sample", "batch")


def test_every_subcommand_is_in_help(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in NAMES)
    assert tuple(m.__name__.rsplit(".", 1)[1] for m in cli.COMMANDS) == NAMES


def test_missing_package_is_one_line_with_what_to_install(capsys, monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(finetune, "NEEDS", ("diffusers", "no_such_package_svgshade"))
    rc = main(["finetune", str(tmp_path / "ex.svg"), "-o", str(tmp_path / "c")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "svgshade finetune needs no_such_package_svgshade" in err[0] and "install" in err[0]
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(finetune, "NEEDS", ("transformers",))
    rc = main(["finetune", str(tmp_path / "ex.svg"), "-o", str(tmp_path / "c")])
    assert rc == 2 and "exemplar" in capsys.readouterr().err  # past the check: the exemplar is missing


def test_python_m_svgshade() -> None:
    proc = subprocess.run([sys.executable, "-m", "svgshade", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and all(name in proc.stdout for name in NAMES)
