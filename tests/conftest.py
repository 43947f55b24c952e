"""Shared test fixtures: the real data under ../shared/data, skipped cleanly where it is absent."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA


@pytest.fixture(scope="module")
def glr():
    """The shader rasterizer; skips where no OpenGL 4.3 context can be made (no EGL / Mesa)."""
    from svgshade.raster import gl

    try:
        gl.context()
    except Exception as exc:  # pragma: no cover - machines without EGL
        pytest.skip(f"no OpenGL 4.3 context: {exc}")
    return gl.GLRasterizer()
