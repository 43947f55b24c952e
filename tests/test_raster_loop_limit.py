"""llvmpipe's loop cap: every loop nest of a shader invocation stops after 65535 back-edges in
total, silently (Mesa gallivm's loop limiter). These tests pin what the rasterizer does about it:
backdrop.comp keeps each nest to one tile (it used to walk a whole tile row and dropped the rest
of the row on large files), and a frame too dense for the fine / backward loops is refused with
a RenderError instead of being drawn wrong.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _raster_scenes import fill_path, poly_points, scene

import svgshade
from svgshade.errors import LoopBudgetError, RenderError
from svgshade.raster import gl
from svgshade.raster.forward import render_array

try:
    gl.context()
    HAVE_GL = True
except RenderError:
    HAVE_GL = False

pytestmark = pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context over EGL")


def _slivers(n: int, x_range: tuple[float, float], y_range: tuple[float, float],
             seed: int = 0) -> torch.Tensor:
    """n thin triangles spanning ``y_range`` at random x: three lines each cross every tile row."""
    rng = np.random.default_rng(seed)
    pts = []
    for x in rng.uniform(*x_range, n):
        pts.append(poly_points([(x, y_range[0]), (x + 0.4, y_range[0]), (x + 0.2, y_range[1])],
                               dtype=torch.float32))
    return torch.cat(pts)


def test_the_cap_is_what_the_rasterizer_assumes() -> None:
    """The driver fact the design rests on: one nest of 100 x 1000 iterations stops short."""
    if not gl.is_llvmpipe():
        pytest.skip("only llvmpipe has the loop cap")
    from svgshade.raster.contract import LLVMPIPE_LOOP_LIMIT

    ctx = gl.context()
    prog = ctx.compute_shader("""#version 430
layout(local_size_x = 1) in;
layout(std430, binding = 0) buffer O { int o[]; };
uniform int n_outer; uniform int n_inner;
void main() {
    int cnt = 0;
    for (int a = 0; a < n_outer; ++a) { for (int b = 0; b < n_inner; ++b) { cnt += 1; } }
    o[0] = cnt;
}""")
    buf = ctx.buffer(reserve=4)
    buf.bind_to_storage_buffer(0)
    counts = {}
    for outer, inner in ((10, 1000), (100, 1000), (1, 70000)):
        prog["n_outer"], prog["n_inner"] = outer, inner
        prog.run(1)
        ctx.memory_barrier()
        counts[outer, inner] = int(np.frombuffer(buf.read(), np.int32)[0])
    buf.release()
    prog.release()
    assert counts[10, 1000] == 10000  # under the cap: exact
    assert counts[1, 70000] == LLVMPIPE_LOOP_LIMIT  # one loop: stops at the cap
    assert LLVMPIPE_LOOP_LIMIT - 200 < counts[100, 1000] < LLVMPIPE_LOOP_LIMIT  # nested: one shared count


def test_long_tile_rows_get_every_backdrop() -> None:
    # 3000 slivers across a 256 px row of 16 tiles: ~560 references per tile, a row nest of
    # ~90,000 back-edges in the old one-invocation-per-row walk (its later tiles came out
    # unsorted and with zero backdrops: horizontal streaks).
    pts = _slivers(3000, (2, 250), (1, 31))
    path = fill_path(pts, (0.1, 0.2, 0.7, 1.0), segments=[3] * 3000, closed=[True] * 3000)
    sc = scene([path], 256, 32)
    got = render_array(sc, 256, 32, backend="shader")
    ref = render_array(sc, 256, 32, backend="reference")
    assert ref[..., 3].max() > 0.99  # the slivers overlap into solid runs
    np.testing.assert_allclose(got, ref, atol=2e-4)


def test_a_tile_too_dense_for_llvmpipe_falls_back_to_the_twin() -> None:
    if not gl.is_llvmpipe():
        pytest.skip("only llvmpipe has the loop cap")
    # 1500 triangles inside one 16 x 16 tile: 4500 references, over 65535 / 17.
    pts = _slivers(1500, (1, 14), (1, 15))
    path = fill_path(pts.double(), (0.9, 0.1, 0.1, 1.0), segments=[3] * 1500, closed=[True] * 1500)
    sc = scene([path], 16, 16)
    glr = gl.GLRasterizer()
    from svgshade.raster.forward import _pack_for_forward

    pk = _pack_for_forward(sc, 16, 16)
    with pytest.raises(LoopBudgetError, match="too dense for llvmpipe's loop limit"):
        glr.forward(pk["cubics"], pk["seg_flags"], pk["seg_item"], pk["items"], pk["item_color"],
                    pk["item_width"], pk["paints"], 16, 16)
    ref = render_array(sc, 16, 16, backend="reference")
    with pytest.warns(RuntimeWarning, match="drawn by the numpy twin"):
        got = render_array(sc, 16, 16, backend="shader")
    np.testing.assert_allclose(got, ref, atol=1e-5)
    # ... and the differentiable render: forward and gradients are the twin's
    grads = {}
    for be in ("shader", "reference"):
        p = sc.paths[0]
        p.points = p.points.detach().clone().requires_grad_(True)
        img = svgshade.render(sc, 16, 16, backend=be)
        (img[..., 3] * torch.linspace(0, 1, 16)).sum().backward()
        grads[be] = p.points.grad.clone()
    assert grads["reference"].abs().max() > 0
    # the fallback runs the twin in the shader path's float32, the reference run in float64
    torch.testing.assert_close(grads["shader"], grads["reference"], rtol=1e-3, atol=1e-4)
