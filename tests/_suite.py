"""One test of resvg's suite held to the project's pass criterion (svgshade.evaluation.resvg_suite)."""

from __future__ import annotations

from pathlib import Path

import pytest

from svgshade.evaluation.resvg_suite import run_one

SUITE = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "resvg-suite").resolve()


def assert_suite_test_passes(name: str) -> None:
    """Skips where ../shared/data/resvg-suite (or this test in it) is absent."""
    svg = SUITE / "tests" / f"{name}.svg"
    if not svg.is_file():
        pytest.skip("../shared/data/resvg-suite is not present (or the test is not in it)")
    res = run_one(svg, "reference", None, name)
    assert res["status"] == "pass", res
