"""tools/split.py: the honest split is a fixed third, by the names only, the same in every tool."""

from __future__ import annotations

import hashlib
import importlib.util
import random
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _split():  # noqa: ANN202 - a module
    spec = importlib.util.spec_from_file_location("split", REPO / "tools" / "split.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _rows(n: int) -> list[dict[str, str]]:
    return [{"exemplar_file": f"src/{i:04d}.svg", "target_file": f"dst/{i * 7 % 101:04d}.svg"}
            for i in range(n)]


def test_a_third_held_disjoint_and_order_free() -> None:
    sp = _split()
    rows = _rows(78)
    held, built = sp.select(rows, "held"), sp.select(rows, "built")
    assert len(held) == 26 and len(built) == 52
    names = {(r["exemplar_file"], r["target_file"]) for r in held}
    assert not names & {(r["exemplar_file"], r["target_file"]) for r in built}
    shuffled = rows[:]
    random.Random(1).shuffle(shuffled)
    assert {(r["exemplar_file"], r["target_file"]) for r in sp.select(shuffled, "held")} == names
    assert sp.select(rows, "all") == rows


def test_held_are_the_smallest_sha256_keys_per_table() -> None:
    sp = _split()
    rows = [dict(r, table="a") for r in _rows(30)] + [dict(r, table="b") for r in _rows(9)]
    held = sp.select(rows, "held")
    assert sum(r["table"] == "a" for r in held) == 10 and sum(r["table"] == "b" for r in held) == 3
    keys = sorted(hashlib.sha256(f'{r["exemplar_file"]}|{r["target_file"]}'.encode()).hexdigest()
                  for r in rows if r["table"] == "a")
    got = {sp.pair_key(r["exemplar_file"], r["target_file"]) for r in held if r["table"] == "a"}
    assert got == set(keys[:10])
    with pytest.raises(ValueError):
        sp.select(rows, "train")
