"""One test of resvg's suite held to the project's pass criterion (svgshade.evaluation.resvg_suite)."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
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


LAYER_FOLDERS = ("masking", "painting/mix-blend-mode", "painting/opacity", "structure/style", "structure/g")


def layered_suite_scenes() -> Iterator[tuple[Path, object]]:
    """(file, Scene) for each file of the suite's layer folders that loads with layers the blend
    stack takes (``layer_items.flatten``); skips where ../shared/data/resvg-suite is absent."""
    import svgshade
    from svgshade.raster.layer_items import flatten

    files = [f for d in LAYER_FOLDERS for f in sorted((SUITE / "tests" / d).rglob("*.svg"))]
    if not files:
        pytest.skip("../shared/data/resvg-suite is not present")
    for f in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                sc = svgshade.load_svg(f, resources=SUITE)
            except svgshade.errors.SvgshadeError:
                continue
        if sc.layers and flatten(sc) is not None:
            yield f, sc
