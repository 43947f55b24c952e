#!/usr/bin/env python
"""The honest split (issue 18): a fixed third of the pairs set aside, never looked at while building.

Each pair's key is the sha256 of ``"exemplar_file|target_file"`` (the names as the TSV writes
them); in each table the third of the pairs (rounded) with the smallest keys is held aside. The
key depends only on the two names (not Python's salted ``hash()``, not the row order), so every
tool and every run agrees on the parts; a modulus of the hash would hold aside a third only on
average (35 of pairs.tsv's 78), ranking holds aside exactly a third (26).
``tools/eval.py`` and ``tools/eval_alignment.py`` take ``--split held|built|all`` (default all).

    python tools/split.py [--data DIR]     # prints each table's count per part (no results)
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path as FsPath
from typing import TypeVar

SPLITS = ("all", "built", "held")
HELD_SHARE = 1 / 3

Row = TypeVar("Row", bound=Mapping[str, str])


def pair_key(exemplar_file: str, target_file: str) -> str:
    return hashlib.sha256(f"{exemplar_file}|{target_file}".encode()).hexdigest()


def held_keys(rows: Iterable[Mapping[str, str]]) -> set[str]:
    """Keys of the held-aside pairs of one table: the round(n / 3) smallest keys."""
    keys = sorted({pair_key(r["exemplar_file"], r["target_file"]) for r in rows})
    return set(keys[: round(len(keys) * HELD_SHARE)])


def select(rows: Iterable[Row], split: str) -> list[Row]:
    """The rows of ``split`` (``all`` keeps every row), in their order. Pass whole tables (before
    any --pairs/--limit filter); rows carrying a ``table`` field are split per table."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    rows = list(rows)
    if split == "all":
        return rows
    by_table: dict[str, list[Row]] = {}
    for r in rows:
        by_table.setdefault(r.get("table", ""), []).append(r)
    held = {t: held_keys(rs) for t, rs in by_table.items()}
    want = split == "held"
    return [r for r in rows
            if (pair_key(r["exemplar_file"], r["target_file"]) in held[r.get("table", "")]) == want]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=FsPath, default=FsPath(__file__).resolve().parents[2] / "shared" / "data")
    args = ap.parse_args(argv)
    for name in ("pairs.tsv", "pairs_generated.tsv"):
        fn = args.data / name
        if not fn.is_file():
            print(f"split: no {name} in {args.data}", file=sys.stderr)
            continue
        with open(fn, newline="") as f:
            rows = list(csv.DictReader(f, delimiter="\t"))
        built, held = len(select(rows, 'built')), len(select(rows, 'held'))
        print(f"{name}: {len(rows)} pairs, built {built}, held {held}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
