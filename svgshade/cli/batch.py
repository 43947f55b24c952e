"""``svgshade batch MANIFEST -o OUTDIR``: many customizations, on a local pool or a Ray cluster.

Exit codes: 0 every job done, 1 some rows were bad or some jobs failed (summary.csv says which
and why), 2 the command itself could not run (no manifest, OUTDIR holds other files, no Ray).
The work is :func:`svgshade.batch.run_batch`; this module is its arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError
from ._common import MissingPackageError

NEEDS: tuple[str, ...] = ()  # --ray needs the ray extra, checked when it is asked for


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "batch", help="run many customizations from a manifest (CSV or JSON Lines)",
        description="Each manifest row is one `svgshade customize` job: columns id, exemplar, target or "
                    "prompt, and any customize long option without dashes (or a stage field such as "
                    "align.min_fit). Results go to OUTDIR/<id>/; OUTDIR/summary.csv and OUTDIR/index.html "
                    "list them. Finished jobs are skipped on a rerun; stopped ones resume from their "
                    "checkpoint. See docs/batch.md.")
    p.add_argument("manifest", type=Path, help="CSV or JSON Lines file, one job a row")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output folder")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (local) or actors (Ray); 0: run in this process (default 1)")
    p.add_argument("--ray", metavar="ADDRESS",
                   help='run on a Ray cluster (host:port, or auto); needs pip install "svgshade[ray]"')
    p.add_argument("--retries", type=int, default=1,
                   help="times a job whose worker died is run again (default 1)")
    p.add_argument("--threads", type=int, help="torch threads per worker (default: cores / workers)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    if args.workers < 0:
        raise InputError("--workers must be >= 0")
    if args.retries < 0:
        raise InputError("--retries must be >= 0")
    if args.threads is not None and args.threads < 1:
        raise InputError("--threads must be >= 1")
    from ..batch.ray_runner import RAY_MISSING

    if args.ray is not None:
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise MissingPackageError(RAY_MISSING) from exc
    from ..batch import run_batch

    res = run_batch(args.manifest, args.output, workers=args.workers, ray_address=args.ray,
                    retries=args.retries, progress=not args.quiet, threads=args.threads,
                    log=lambda line: print(f"svgshade batch: {line}", file=sys.stderr, flush=True))
    n = len(res.records)
    print(f"{res.count('ok')} done, {res.count('skipped')} skipped (finished earlier), "
          f"{res.count('failed')} failed, {res.count('invalid')} bad rows, of {n}; "
          f"see {res.outdir / 'summary.csv'} and {res.outdir / 'index.html'}")
    return 0 if res.ok else 1
