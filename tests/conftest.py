"""Shared test fixtures: the real data under ../shared/data, skipped cleanly where it is absent."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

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


@pytest.fixture
def one_thread():
    """Tiny tensors: one intra-op thread is ~10x faster than two on a busy 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
