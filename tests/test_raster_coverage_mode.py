"""Fine's mode 2 (the image plus the opaque-white coverage alpha in one pass) and the backward's
five-channel gradient, against what they replace: a second render of the same geometry with every
item opaque white and unpainted, and its backward. Shader against the numpy twin, and the twin
against the two-pass composition, so either side drifting fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from _stages import stage_case

from svgshade.errors import RenderError
from svgshade.raster import gl
from svgshade.raster.backward import backward as twin_backward
from svgshade.raster.fine import fine as twin_fine

try:
    gl.context()
    HAVE_GL = True
except RenderError:  # no EGL / OpenGL 4.3 here
    HAVE_GL = False


@pytest.fixture(scope="module")
def case() -> dict:
    """``_stages.stage_case`` (ramp strokes), the stage tests' scene: its image channels'
    gradient is test_raster_stages.py's, the fifth (coverage) channel's new; ``white`` the same
    items opaque white and unpainted."""
    c = stage_case("ramp")
    d, h, w = c["d"], c["h"], c["w"]
    g5 = np.random.default_rng(11).normal(size=(h, w, 1)).astype(np.float32)
    white = dict(d, items=d["items"].copy(), item_color=np.ones_like(d["item_color"]))
    white["items"][:, 1] = -1
    return dict(c, g=np.concatenate([c["g"], g5], -1), white=white)


def _args(c, d):
    t = c["t"]
    return (c["b"], t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
            c["w"], c["h"])


def _rel(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.linalg.norm(a - b) / (np.linalg.norm(b) + 1e-6))


def test_twin_mode2_is_the_image_and_the_white_pass(case):
    five = twin_fine(*_args(case, case["d"]), mode=2)
    assert five.shape == (case["h"], case["w"], 5)
    np.testing.assert_array_equal(five[..., :4], twin_fine(*_args(case, case["d"])))
    q = twin_fine(*_args(case, case["white"]))[..., 3]
    np.testing.assert_allclose(five[..., 4], q, atol=1e-6)
    a = five[..., 3]
    assert ((q - a) > 0.05).any() and (q > 0.999).any()  # translucent and opaque coverage both drawn


def test_twin_backward_five_channels_is_the_sum_of_both_passes(case):
    g = case["g"]
    five = twin_backward(*_args(case, case["d"]), g)
    img = twin_backward(*_args(case, case["d"]), g[..., :4])
    gq = np.zeros_like(g[..., :4])
    gq[..., 3] = g[..., 4]
    cov = twin_backward(*_args(case, case["white"]), gq)
    for k in ("grad_lines", "grad_width"):
        assert np.linalg.norm(cov[k]) > 1e-2, k
        np.testing.assert_allclose(five[k], img[k] + cov[k], rtol=1e-4, atol=1e-4 * np.abs(cov[k]).max())
    np.testing.assert_allclose(five["grad_color"], img["grad_color"], rtol=1e-5, atol=1e-6)


@pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context (EGL) here")
def test_shader_mode2_matches_twin_and_mode0(case):
    glr = gl.GLRasterizer()
    five = glr.fine(*_args(case, case["d"]), mode=2)
    ref = twin_fine(*_args(case, case["d"]), mode=2)
    np.testing.assert_allclose(five, ref, atol=1e-4)
    np.testing.assert_array_equal(five[..., :4], glr.fine(*_args(case, case["d"])))
    d = case["d"]
    img, frame = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                             d["item_width"], d["paints"], case["w"], case["h"], mode=2)
    np.testing.assert_allclose(img, five, atol=1e-4)  # its own (GL) tessellation: float noise


@pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context (EGL) here")
@pytest.mark.parametrize("atomics", ["1", "0"])
def test_shader_backward_five_channels_matches_twin(case, monkeypatch, atomics):
    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", atomics)
    glr = gl.GLRasterizer()
    g = case["g"]
    got = glr.backward(*_args(case, case["d"]), g)
    ref = twin_backward(*_args(case, case["d"]), g)
    four = twin_backward(*_args(case, case["d"]), g[..., :4])
    for k in ("grad_lines", "grad_color", "grad_width"):
        assert np.linalg.norm(ref[k]) > 1e-2, k
        assert _rel(got[k], ref[k]) < 1e-3, (k, _rel(got[k], ref[k]))
    assert _rel(ref["grad_lines"], four["grad_lines"]) > 1e-2  # the coverage channel mattered
    # and the shader's fused gradient is its own two passes' sum (image, then the white pass)
    gq = np.zeros_like(g[..., :4])
    gq[..., 3] = g[..., 4]
    img = glr.backward(*_args(case, case["d"]), g[..., :4])
    cov = glr.backward(*_args(case, case["white"]), gq)
    for k in ("grad_lines", "grad_width"):
        assert _rel(got[k], img[k] + cov[k]) < 1e-5, (k, _rel(got[k], img[k] + cov[k]))
    d = case["d"]
    _, frame = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                           d["item_width"], d["paints"], case["w"], case["h"], mode=2)
    fused = glr.backward_frame(frame, g)  # the fused path: the forward's buffers, no re-upload
    for k in ("grad_lines", "grad_color", "grad_width"):
        assert _rel(fused[k], ref[k]) < 1e-3, (k, _rel(fused[k], ref[k]))


def test_bad_grad_shape_is_refused(case):
    if not HAVE_GL:
        pytest.skip("no OpenGL 4.3 context (EGL) here")
    glr = gl.GLRasterizer()
    with pytest.raises(RenderError, match="grad_image"):
        glr.backward(*_args(case, case["d"]), case["g"][..., :3])


@pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context (EGL) here")
def test_opaque_items_fused_equals_two_passes(case):
    """With opaque items (z > 0 in both composites) the one-pass gradient is still the sum of the
    image's and the white pass's, on the shader and on the twin."""
    d = dict(case["d"], item_color=case["d"]["item_color"].copy())
    d["item_color"][::2, 3] = 1.0
    white = dict(case["white"])
    g = case["g"]
    gq = np.zeros_like(g[..., :4])
    gq[..., 3] = g[..., 4]
    glr = gl.GLRasterizer()
    for run in (glr.backward, twin_backward):
        five = run(*_args(case, d), g)
        img = run(*_args(case, d), g[..., :4])
        cov = run(*_args(case, white), gq)
        for k in ("grad_lines", "grad_width"):
            assert _rel(five[k], img[k] + cov[k]) < 1e-5, (run, k, _rel(five[k], img[k] + cov[k]))
        assert _rel(five["grad_color"], img["grad_color"]) < 1e-6


@pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context (EGL) here")
@pytest.mark.parametrize("mode", [0, 2])
def test_backward_pass1_from_fine_equals_its_own(case, monkeypatch, mode):
    """The fused forward's fine pass writes the backward's pass 1 (z_out); the backward that reads
    it gives the gradients of the one that recomputes it, with opaque items and a canvas that
    ends inside its last tiles (no paints: z_out is only written without them)."""
    from svgshade.raster import gl_backward

    # off the half-pixel grid (the snap shift would make the backward recompute pass 1)
    d = dict(case["d"], cubics=case["d"]["cubics"] + np.float32(0.37),
             item_color=case["d"]["item_color"].copy(), items=case["d"]["items"].copy())
    d["items"][:, 1] = -1
    d["item_color"][::3, 3] = 1.0
    g = case["g"] if mode == 2 else case["g"][..., :4]
    glr = gl.GLRasterizer()
    compiled = gl_backward._backward_program
    used: list[bool] = []

    def spy(*a, **k):
        used.append(bool(a[6] if len(a) > 6 else k.get("z_in", False)))
        return compiled(*a, **k)

    monkeypatch.setattr(gl_backward, "_backward_program", spy)
    out = {}
    for z in (True, False):
        monkeypatch.setattr(gl, "Z_FROM_FINE", z)
        img, frame = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                                 d["item_width"], d["paints"], case["w"], case["h"], mode=mode)
        assert frame.z_ready is z
        out[z] = (img, glr.backward_frame(frame, g))
    assert used == [True, False]
    np.testing.assert_array_equal(out[True][0], out[False][0])
    for k in ("grad_lines", "grad_color", "grad_width"):
        assert np.linalg.norm(out[False][1][k]) > 1e-2, k
        assert _rel(out[True][1][k], out[False][1][k]) < 1e-5, (k, _rel(out[True][1][k], out[False][1][k]))
    assert np.isfinite(out[True][1]["grad_lines"]).all()
