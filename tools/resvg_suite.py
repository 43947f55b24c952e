"""resvg's test suite with the project's pass criterion (issue 15).

Usage: python tools/resvg_suite.py DIR [CATEGORY...] [--out OUTDIR] [--json FILE]
       [--backend shader|reference] [--timeout S] [--only SUBSTRING] [--list]

DIR is a copy of resvg's suite laid out as ``DIR/tests/<category>/<feature>/<name>.svg`` with
resvg's reference ``<name>.png`` beside each file (``../shared/data/resvg-suite``). Each test is
loaded with ``load_svg(..., resources=DIR)`` (its hrefs reach ``DIR/resources`` and, for the
recursion tests, ``DIR/tests``; nothing outside DIR is read) and
rendered at the reference PNG's size; both images are composited over white and the test
passes when at most 0.1 % of its pixels differ by more than 32/255 in some channel. A refusal
(``SvgshadeError``) fails; any other exception, a dead worker or a test over ``--timeout``
seconds is a crash: printed loudly, counted, and the run goes on (a fresh worker process takes
the next test, so one hang never stops the run). Each failing test gets a side-by-side PNG in
OUTDIR: reference | svgshade | differing pixels in red. Pass counts are printed per category
and per feature (sub-folder); ``--json`` writes every test's result.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # this checkout's svgshade, also in the spawned worker
    sys.path.insert(0, str(REPO))

from svgshade.evaluation.resvg_suite import SuitePool  # noqa: E402


def collect(root: Path, categories: list[str]) -> list[tuple[str, str, Path]]:
    """(category, feature, svg) of every test with a reference PNG, sorted."""
    tests_dir = root / "tests" if (root / "tests").is_dir() else root
    out = []
    for svg in sorted(tests_dir.rglob("*.svg")):
        rel = svg.relative_to(tests_dir).parts
        if len(rel) < 3 or not svg.with_suffix(".png").is_file():
            continue
        if categories and rel[0] not in categories:
            continue
        out.append((rel[0], "/".join(rel[1:-1]), svg))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("categories", nargs="*")
    ap.add_argument("--out", type=Path, default=Path("resvg-suite-diffs"), help="diff PNGs of failing tests")
    ap.add_argument("--json", type=Path, help="write per-test results here")
    ap.add_argument("--backend", default="shader", choices=("shader", "reference"))
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per test before it is a crash")
    ap.add_argument("--only", default="", help="run only tests whose name contains this")
    ap.add_argument("--list", action="store_true", help="print every failing test with its reason")
    args = ap.parse_args(argv)
    if not args.dir.is_dir():
        print(f"error: {args.dir} is not a folder", file=sys.stderr)
        return 2
    tests = [t for t in collect(args.dir, args.categories) if args.only in f"{t[0]}/{t[1]}/{t[2].stem}"]
    if not tests:
        print(f"error: no tests (<category>/<feature>/<name>.svg + .png) under {args.dir}", file=sys.stderr)
        return 2
    pool = SuitePool(args.backend, args.out, args.dir.resolve())
    results: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    try:
        for i, (cat, feat, svg) in enumerate(tests):
            name = f"{cat}/{feat}/{svg.stem}"
            t1 = time.perf_counter()
            r = pool.run(svg, name, args.timeout)
            r.update(name=name, category=cat, feature=feat, seconds=round(time.perf_counter() - t1, 3))
            results.append(r)
            if r["status"] == "crash":
                print(f"CRASH {name}: {r['message']}", file=sys.stderr, flush=True)
                if r.get("traceback"):
                    print(r["traceback"], file=sys.stderr, flush=True)
            if (i + 1) % 50 == 0:
                done = sum(x["status"] == "pass" for x in results)
                print(f"  ... {i + 1}/{len(tests)} run, {done} pass", file=sys.stderr, flush=True)
    finally:
        pool.close()
    elapsed = time.perf_counter() - t0
    by_cat: dict[str, list[dict[str, Any]]] = defaultdict(list)
    by_feat: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        by_cat[r["category"]].append(r)
        by_feat[f"{r['category']}/{r['feature']}"].append(r)

    def line(key: str, rs: list[dict[str, Any]]) -> str:
        n = {s: sum(r["status"] == s for r in rs) for s in ("pass", "fail", "refused", "crash")}
        return (f"| {key} | {n['pass']} / {len(rs)} | {n['fail']} | {n['refused']} | {n['crash']} |")

    print("| feature | pass | fail | refused | crash |\n|---|---|---|---|---|")
    for key in sorted(by_feat):
        print(line(key, by_feat[key]))
    print("\n| category | pass | fail | refused | crash |\n|---|---|---|---|---|")
    for key in sorted(by_cat):
        print(line(key, by_cat[key]))
    print(line("**all**", results))
    n_pass = sum(r["status"] == "pass" for r in results)
    n_crash = sum(r["status"] == "crash" for r in results)
    print(f"\n{n_pass} of {len(results)} pass ({100.0 * n_pass / len(results):.1f} %), {n_crash} crash; "
          f"backend {args.backend}, {elapsed:.0f} s; diffs of failing tests in {args.out}/")
    if args.list:
        for r in results:
            if r["status"] != "pass":
                why = r.get("message") or f"{100 * r.get('bad_fraction', 0):.2f} % differ"
                warn = f"  [{'; '.join(r['warnings'])}]" if r["warnings"] else ""
                print(f"{r['status']:7s} {r['name']}: {why}{warn}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps({"dir": str(args.dir), "backend": args.backend, "pass": n_pass,
                                   "total": len(results), "crash": n_crash, "tests": results}, indent=1))
        tmp.replace(args.json)
    return 1 if n_crash else 0


if __name__ == "__main__":
    sys.exit(main())
