"""Where would the residual repair fire? The probe and the analysis alone, on every pair.

    python tools/repair_census.py [--split built|held|all] [--pairs REGEX] [--json OUT]

For each pair of ``pairs.tsv`` (the degraded target that ``tools/eval.py`` makes, the same seed),
this runs the default alignment and ``repair_run`` exactly as ``customize`` does (the probe
optimizes ``repair.at`` of the iterations), and prints how many paths the repair adds and why.
Where it adds nothing, ``customize`` with the repair ends bit-identical to a run without it
(``tests/test_optimize_repair.py``), so only the pairs listed here need a full evaluation with
and without the repair (``tools/eval.py --pairs ... [--repair]``): deciding the default costs a
probe per pair instead of two full runs.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import re
import sys
import time
from pathlib import Path as FsPath

REPO = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from svgshade.config import CustomizeConfig  # noqa: E402
from svgshade.evaluation.degrade import degrade, render_target  # noqa: E402
from svgshade.evaluation.tables import load_match_paths, load_pair  # noqa: E402
from svgshade.fileio import atomic_write_bytes  # noqa: E402
from svgshade.optimize.repair import repair_run  # noqa: E402
from svgshade.pipeline import run_alignment  # noqa: E402


def _tool(name: str):  # noqa: ANN202 - a module of tools/
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=FsPath, default=REPO.parent / "shared" / "data")
    ap.add_argument("--split", choices=("all", "built", "held"), default="all")
    ap.add_argument("--pairs", help="regex on 'exemplar -> target'")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--backend", default="shader")
    ap.add_argument("--json", type=FsPath, help="per-pair results (written after every pair)")
    args = ap.parse_args(argv)
    if not (args.data / "pairs.tsv").is_file():
        print(f"repair_census: no pairs.tsv under {args.data}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    with open(args.data / "pairs.tsv", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for i, r in enumerate(rows):  # the same degradation seed as tools/eval.py
        r["_seed"] = str(i)
    rows = _tool("split").select(rows, args.split)
    if args.pairs:
        rows = [r for r in rows if re.search(args.pairs, f'{r["exemplar_file"]} -> {r["target_file"]}')]
    mp = load_match_paths(args.data)
    config = CustomizeConfig.from_options(dict(iterations=args.iterations, size=args.size,
                                               backend=args.backend, quiet=True, metrics=False,
                                               checkpoint_every=0, repair=True))
    out: list[dict] = []
    fired = 0
    for n, row in enumerate(rows, 1):
        name = f'{row["exemplar_file"]} -> {row["target_file"]}'
        t0 = time.perf_counter()
        exemplar, _target, _cp, _ = load_pair(row, args.data, mp, {})
        image = degrade(render_target(args.data / row["target_file"]), int(row["_seed"]))
        target = image.astype(np.float32) / 255.0
        init, _ = run_alignment(exemplar, target)
        cfg = _optimize_config(config)
        _scene, added, _ = repair_run(init, target, cfg, options=config.repair)
        dt = time.perf_counter() - t0
        fired += bool(added)
        out.append({"pair": name, "added": len(added), "seconds": round(dt, 1),
                    "paths": [{k: e[k] for k in ("path_id", "fill", "area_px", "why")} for e in added]})
        print(f"[{n}/{len(rows)}] {name}: {len(added)} added ({dt:.0f} s)"
              + "".join(f"\n    {e['path_id']} {e['fill']} {e['area_px']} px: {e['why']}" for e in added),
              flush=True)
        if args.json:
            atomic_write_bytes(args.json, json.dumps(out, indent=1).encode())
    print(f"repair adds paths on {fired} of {len(rows)} pairs (split {args.split})")
    return 0


def _optimize_config(config: CustomizeConfig):  # noqa: ANN202 - OptimizeConfig
    """The OptimizeConfig ``customize`` builds (its loss weights, no checkpoints)."""
    from svgshade.pipeline import _loss_and_clip

    weights, _clip = _loss_and_clip(config, None, {})
    return config.optimize_config(weights, checkpoints=False)


if __name__ == "__main__":
    sys.exit(main())
