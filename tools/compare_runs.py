#!/usr/bin/env python
"""Are two evaluation runs the same, pair by pair? (A refactor must not change results.)

    python tools/compare_runs.py A.json B.json [--ignore seconds,time]

Reads ``tools/eval.py``'s ``per_pair.json`` (a list of rows keyed by pair and method) or
``tools/eval_alignment.py``'s ``--json`` output / an incremental ``{index: rows}`` dump, and
compares every pair present in both, all fields but the ignored (timing) ones, exactly. Prints
how many pairs were compared, how many differ, and the first differences; exits 1 if any differ.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def _rows(path: Path) -> dict[str, list[dict[str, Any]]]:
    """pair key -> its rows (in file order)."""
    data = json.loads(path.read_text())
    rows: list[dict[str, Any]] = []
    if isinstance(data, dict):
        for v in data.values():
            rows.extend(v if isinstance(v, list) else [v])
    else:
        rows = list(data)
    out: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        key = str(r.get("pair") or f"{r.get('exemplar_file')}->{r.get('target_file')}")
        out.setdefault(key, []).append(r)
    return out


def _strip(obj: Any, ignore: set[str]) -> Any:
    if isinstance(obj, dict):
        return {k: _strip(v, ignore) for k, v in obj.items() if k not in ignore}
    if isinstance(obj, list):
        return [_strip(v, ignore) for v in obj]
    return obj


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--ignore", default="seconds,time", help="comma-separated fields left out")
    args = ap.parse_args(argv)
    ignore = {s for s in args.ignore.split(",") if s}
    a, b = _rows(args.a), _rows(args.b)
    common = [k for k in a if k in b]
    diff = [k for k in common if _strip(a[k], ignore) != _strip(b[k], ignore)]
    print(f"{len(common)} pairs in both ({len(a)} in {args.a}, {len(b)} in {args.b}); "
          f"{sum(len(a[k]) for k in common)} rows compared; {len(diff)} differ")
    for k in diff[:5]:
        print(f"  {k}:\n    {_strip(a[k], ignore)}\n    {_strip(b[k], ignore)}")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
