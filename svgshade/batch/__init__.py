"""``svgshade batch``: many customizations from one manifest, on a local pool or a Ray cluster.

``manifest`` reads and checks the rows, ``job`` turns one row into one customize call (the only
place that knows the customize options), ``pool`` and ``ray_runner`` run the jobs on long-lived
workers, ``runner`` schedules, skips finished jobs and writes the summary, ``gallery`` the
index.html. The subcommand is :mod:`svgshade.cli.batch`.
"""

from __future__ import annotations

from .manifest import Row, RowError, read_manifest
from .runner import BatchResult, run_batch

__all__ = ["BatchResult", "Row", "RowError", "read_manifest", "run_batch"]
