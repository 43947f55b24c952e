"""Shader forward stages (``svgshade.raster.gl``) against the numpy twin, stage by stage.

Each stage of the GL backend gets the *twin's* output of the previous stage, so a mismatch points
at one shader. Tolerances: tessellation counts identical and line end points within 1e-5 per
pixel of coordinate magnitude (float32 resolution: one ulp at 128 px is 1.5e-5); binning
identical bboxes, offsets and (sorted) reference lists, backdrop within 1e-5; fine image within
1e-4; ID mode identical except where some item's coverage is within 1e-3 of 0.5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from _raster_scenes import circle_points, fill_path, poly_points, random_scene, scene

import svgshade
from svgshade.errors import RenderError
from svgshade.raster import binning, fine, gl, gl_core, pack, stroke_expand, tessellate
from svgshade.raster.fine import coverage
from svgshade.scene import Path as SPath
from svgshade.scene import Scene

try:
    gl.context()
    HAVE_GL = True
except RenderError:  # no EGL / OpenGL 4.3 here: the reference backend still works
    HAVE_GL = False

pytestmark = pytest.mark.skipif(not HAVE_GL, reason="no OpenGL 4.3 context over EGL")

EMOJI = ["1f408.svg", "1f3c3.svg", "1f401.svg"]


def inputs(sc: Scene, w: int, h: int) -> dict[str, np.ndarray]:
    """pack() as float32 / int32 numpy arrays."""
    out = {}
    # The stage tests keep testing the distance-ramp stroke items the stages still implement
    # (SVGSHADE_STROKES=ramp); exact strokes reach the stages as fill items
    # (tests/test_raster_stroke_expand.py).
    with stroke_expand.ramp_strokes():
        packed = pack(sc, w, h)
    for k, v in packed.items():
        v = v.detach().cpu()
        out[k] = v.numpy().astype(np.float32) if v.dtype.is_floating_point else v.numpy().astype(np.int32)
    return out


def bench_scene(seed: int, n: int, size: int) -> Scene:
    """The benchmark's scenes: closed paths of 4-8 cubics, control points anywhere on the canvas."""
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        k = int(rng.integers(4, 9))
        pts = torch.tensor(rng.uniform(0, size, (3 * k, 2)), dtype=torch.float32)
        col = [*rng.uniform(0, 1, 3), rng.uniform(0.5, 1)]
        paths.append(fill_path(pts, col, rule="evenodd" if i % 4 == 3 else "nonzero"))
    return scene(paths, size, size)


def f32_scene(sc: Scene) -> Scene:
    for p in sc.paths:
        p.points = p.points.float()
        p.fill = None if p.fill is None else p.fill.float()
        if p.stroke is not None:
            p.stroke.color = p.stroke.color.float()
            p.stroke.width = p.stroke.width.float()
    return sc


def strokes_scene() -> Scene:
    """Open and closed strokes with every cap, thin and wide, plus a zero-length segment."""
    paths = []
    caps = ["butt", "round", "square"]
    for i, cap in enumerate(caps):
        y = 12.0 + 18 * i
        pts = torch.tensor([[6, y], [20, y - 9], [34, y + 9], [50, y], [50, y], [50, y], [50, y]],
                           dtype=torch.float32)
        p = SPath(points=pts, segments=[2], closed=[False], fill=None)
        p.stroke = svgshade.Stroke(color=torch.tensor([0.2, 0.4 + 0.2 * i, 0.9, 0.8]),
                                   width=torch.tensor(1.0 + 3.5 * i), linecap=cap)
        paths.append(p)
    thin = fill_path(circle_points(44, 44, 14, dtype=torch.float32), [0.9, 0.3, 0.1, 0.7])
    thin.stroke = svgshade.Stroke(color=torch.tensor([0.0, 0.0, 0.0, 1.0]), width=torch.tensor(0.4))
    paths.append(thin)
    return scene(paths, 64, 64)


def scenes(shared: Path | None) -> list[tuple[str, Scene, int]]:
    out = [
        ("blobs", f32_scene(random_scene(3, 14, 96)), 96),
        ("bench16", bench_scene(5, 16, 80), 80),
        ("strokes", strokes_scene(), 64),
        ("evenodd-holes", scene([fill_path(torch.cat([circle_points(32, 32, 24, dtype=torch.float32),
                                                       circle_points(32, 32, 10, dtype=torch.float32)]),
                                           [0.1, 0.6, 0.3, 0.9], rule="evenodd", segments=[4, 4],
                                           closed=[True, True])], 64, 64), 64),
    ]
    if shared is not None:
        for name in EMOJI:
            f = shared / "twemoji" / name
            if f.is_file():
                out.append((name, svgshade.load_svg(f), 72))
    return out


@pytest.fixture(scope="module")
def all_scenes(request) -> list[tuple[str, Scene, int]]:
    try:
        shared = request.getfixturevalue("shared_data")
    except pytest.skip.Exception:
        shared = None
    return scenes(shared)


def twin_stages(d: dict[str, np.ndarray], w: int, h: int):
    t = tessellate(d["cubics"], d["seg_flags"], w, h)
    b = binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"], d["item_width"], w, h)
    return t, b


# ------------------------------------------------------------------------------------- stages

def test_tessellate_matches_twin(glr, all_scenes):
    assert len(all_scenes) >= 4
    for name, sc, w in all_scenes:
        d = inputs(sc, w, w)
        ref = tessellate(d["cubics"], d["seg_flags"], w, w)
        got = glr.tessellate(d["cubics"], d["seg_flags"], w, w)
        np.testing.assert_array_equal(got["seg_count"], ref["seg_count"], err_msg=name)
        np.testing.assert_array_equal(got["line_offset"], ref["line_offset"], err_msg=name)
        np.testing.assert_array_equal(got["line_seg"], ref["line_seg"], err_msg=name)
        np.testing.assert_array_equal(got["line_flags"], ref["line_flags"], err_msg=name)
        np.testing.assert_allclose(got["line_t"], ref["line_t"], atol=1e-6, err_msg=name)
        scale = np.maximum(1.0, np.abs(ref["lines"]))
        assert np.all(np.abs(got["lines"] - ref["lines"]) <= 1e-5 * scale), name


def test_binning_matches_twin(glr, all_scenes):
    for name, sc, w in all_scenes:
        d = inputs(sc, w, w)
        t, ref = twin_stages(d, w, w)
        got = glr.binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"],
                          d["item_width"], w, w)
        for k in ("item_bbox", "item_tile_offset", "tile_start"):
            np.testing.assert_array_equal(got[k], ref[k], err_msg=f"{name} {k}")
        # Reference sets per tile (the shader sorts each tile's list; compare sorted anyway).
        st = ref["tile_start"]
        for a, b in zip(st[:-1], st[1:], strict=True):
            np.testing.assert_array_equal(np.sort(got["tile_refs"][a:b]), np.sort(ref["tile_refs"][a:b]))
        np.testing.assert_allclose(got["tile_backdrop"], ref["tile_backdrop"], atol=1e-5, err_msg=name)
        assert np.abs(ref["tile_backdrop"]).max() > 0.5 or name == "strokes"  # backdrops were exercised


def test_fine_matches_twin(glr, all_scenes):
    for name, sc, w in all_scenes:
        d = inputs(sc, w, w)
        t, b = twin_stages(d, w, w)
        args = (b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"])
        ref = fine(*args, w, w)
        got = glr.fine(*args, w, w)
        assert got.shape == (w, w, 4) and got.dtype == np.float32
        assert ref[..., 3].max() > 0.5, name  # something was drawn
        np.testing.assert_allclose(got, ref, atol=1e-4, err_msg=name)


def _near_half(b, t, d, w: int, h: int) -> np.ndarray:
    """Pixels where some item's coverage is within 1e-3 of 0.5 (the ID threshold)."""
    cv = coverage(b, t["lines"], t["line_flags"], d["items"], d["item_width"])
    tm = cv.tm
    out = np.zeros((tm.tile_ty.max(initial=0) * 16 + 16, tm.tile_tx.max(initial=0) * 16 + 16), bool)
    near = np.abs(cv.cov.astype(np.float64) - 0.5) <= 1e-3
    for pt in np.nonzero(near.any(axis=1))[0]:
        blk = near[pt].reshape(16, 16)
        y0, x0 = tm.tile_ty[pt] * 16, tm.tile_tx[pt] * 16
        out[y0:y0 + 16, x0:x0 + 16] |= blk
    return out[:h, :w] if out.shape[0] >= h and out.shape[1] >= w else np.pad(
        out, ((0, max(0, h - out.shape[0])), (0, max(0, w - out.shape[1]))))[:h, :w]


def test_fine_ids_match_twin(glr, all_scenes):
    for name, sc, w in all_scenes:
        d = inputs(sc, w, w)
        t, b = twin_stages(d, w, w)
        args = (b, t["lines"], t["line_flags"], d["items"], np.ones_like(d["item_color"]), d["item_width"],
                d["paints"])
        ref = fine(*args, w, w, mode=1)
        got = glr.fine(*args, w, w, mode=1)
        assert got.shape == (w, w) and got.dtype == np.int32
        assert (ref >= 0).sum() > 50, name
        differ = got != ref
        assert not np.any(differ & ~_near_half(b, t, d, w, w)), name


def test_gradient_paints_match_twin(glr):
    """Linear and radial gradients with pad / reflect / repeat, SVG 2's focal radius ``fr`` and a
    stop repeated at offset 0 (the pad region before it takes the first), against the twin."""
    paths = []
    specs = [("linear", (8, 8, 40, 30), "pad"), ("radial", (44, 20, 14, 40, 16), "reflect"),
             ("linear", (10, 50, 20, 60), "repeat"), ("radial", (20, 44, 10, 20, 44), "pad"),
             ("radial", (46, 46, 14, 43, 48, 5), "pad"), ("linear", (12, 20, 30, 24), "pad")]
    boxes = [(4, 4, 36, 36), (28, 4, 60, 36), (4, 28, 36, 60), (28, 28, 60, 60), (30, 30, 62, 62),
             (2, 14, 40, 30)]
    for i, ((kind, coords, spread), (x0, y0, x1, y1)) in enumerate(zip(specs, boxes, strict=True)):
        stops = [svgshade.GradientStop(0.0, (1.0, 0.0, 0.0, 1.0)),
                 svgshade.GradientStop(0.4, (0.0, 1.0, 0.2, 0.6)),
                 svgshade.GradientStop(1.0, (0.1, 0.2, 1.0, 1.0))]
        if i >= 4:
            stops.insert(1, svgshade.GradientStop(0.0, (0.9, 0.9, 0.1, 1.0)))
        g = svgshade.Gradient(kind, coords, stops, spread=spread, transform=(1.0, 0.1, -0.1, 1.0, 2.0, 1.0))
        p = fill_path(poly_points([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=torch.float32),
                      [1, 1, 1, 0.9])
        p.fill_paint = g
        paths.append(p)
    sc = scene(paths, 64, 64)
    d = inputs(sc, 64, 64)
    assert d["paints"].shape[0] == 6
    t, b = twin_stages(d, 64, 64)
    args = (b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"])
    ref = fine(*args, 64, 64)
    got = glr.fine(*args, 64, 64)
    assert np.ptp(ref[..., 1]) > 0.3  # the paints vary
    np.testing.assert_allclose(got, ref, atol=1e-4)


def test_gradient_emoji_match_twin(glr, shared_data):
    """Real files with gradients (Noto), end to end through the fused forward."""
    files = sorted((shared_data / "corpus" / "noto").glob("*.svg"))
    n = 0
    for f in files:
        sc = svgshade.load_svg(f)
        if not any(p.fill_paint is not None for p in sc.paths):
            continue
        d = inputs(sc, 64, 64)
        t, b = twin_stages(d, 64, 64)
        ref = fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"],
                   d["paints"], 64, 64)
        got, _ = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                             d["item_width"], d["paints"], 64, 64)
        np.testing.assert_allclose(got, ref, atol=1e-4, err_msg=f.name)
        n += 1
        if n == 2:
            break
    if n == 0:
        pytest.skip("no Noto file with gradients in the corpus")


# ------------------------------------------------------------------------------------- fused path

def test_fused_forward_matches_twin_and_is_deterministic(glr, all_scenes):
    for name, sc, w in all_scenes:
        d = inputs(sc, w, w)
        t, b = twin_stages(d, w, w)
        ref = fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
                   w, w)
        args = (d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"], d["item_width"],
                d["paints"], w, w)
        img, frame = glr.forward(*args)
        np.testing.assert_allclose(img, ref, atol=1e-4, err_msg=name)
        assert frame.n_lines == t["lines"].shape[0] and frame.n_refs == b["tile_refs"].shape[0]
        # The frame keeps its buffers: what it holds is what the stages produced.
        np.testing.assert_array_equal(frame.read("tile_refs", np.int32, (frame.n_refs,)), b["tile_refs"])
        line_t, line_seg = frame.line_params()
        np.testing.assert_array_equal(line_seg, t["line_seg"])
        np.testing.assert_allclose(line_t, t["line_t"], atol=1e-6)
        img2, frame2 = glr.forward(*args)
        assert frame2.pool is not frame.pool  # a live frame's buffers are not reused
        np.testing.assert_array_equal(img2, img)  # sorted references: bit-identical reruns
        ids, _ = glr.forward(*args, mode=1)
        ref_ids = fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"],
                       d["paints"], w, w, mode=1)
        assert np.mean(ids == ref_ids) > 0.995, name


def test_stage_outputs_mix_between_backends(glr, all_scenes):
    """Shader tessellate + binning feeding the twin's fine gives the twin's image."""
    name, sc, w = all_scenes[0]
    d = inputs(sc, w, w)
    t = glr.tessellate(d["cubics"], d["seg_flags"], w, w)
    b = glr.binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"], d["item_width"],
                    w, w)
    got = fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
               w, w)
    tr, br = twin_stages(d, w, w)
    ref = fine(br, tr["lines"], tr["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
               w, w)
    np.testing.assert_allclose(got, ref, atol=1e-4)


def test_stage_methods_chain_on_the_gpu(glr, all_scenes):
    """tessellate → binning → fine → backward with each stage's own outputs reuse the GPU frame;
    the results equal the fused forward and the backward on freshly uploaded copies."""
    name, sc, w = all_scenes[0]
    d = inputs(sc, w, w)
    t = glr.tessellate(d["cubics"], d["seg_flags"], w, w)
    b = glr.binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"], d["item_width"],
                    w, w)
    chain = glr._chain
    img = glr.fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
                   w, w)
    assert glr._chain is chain  # no new frame: the buffers were reused
    fused, _ = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                           d["item_width"], d["paints"], w, w)
    np.testing.assert_array_equal(img, fused)
    g = np.random.default_rng(0).standard_normal((w, w, 4)).astype(np.float32)
    args = (d["items"], d["item_color"], d["item_width"], d["paints"], w, w, g)
    chained = glr.backward(b, t["lines"], t["line_flags"], *args)
    assert glr._chain is chain
    copies = {k: v.copy() for k, v in b.items()}
    fresh = glr.backward(copies, t["lines"].copy(), t["line_flags"].copy(), *args)
    _, frame = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                           d["item_width"], d["paints"], w, w)
    fused_bw = glr.backward_frame(frame, g)
    for k in ("grad_lines", "grad_color", "grad_width"):
        assert np.abs(chained[k]).max() > 0
        np.testing.assert_allclose(chained[k], fresh[k], rtol=1e-5, atol=1e-5, err_msg=k)
        np.testing.assert_allclose(fused_bw[k], fresh[k], rtol=1e-5, atol=1e-5, err_msg=k)


# ------------------------------------------------------------------------------------- GL layer

def test_compile_error_names_file_and_line(tmp_path):
    src = "layout(local_size_x = 1) in;\nvoid main() {\n    float x = 1.0;\n    x += undefined_thing;\n}\n"
    with pytest.raises(RenderError) as err:
        gl.compile_source(src, "shaders/broken.comp")
    msg = str(err.value)
    assert "shaders/broken.comp:4:" in msg and "undefined_thing" in msg and "\n" not in msg
    # With an #include in the middle, lines after it still map back to the .comp file.
    src2 = "#define FOO 1\n#include \"common.glsl\"\nlayout(local_size_x = 1) in;\nvoid main() { oops; }\n"
    with pytest.raises(RenderError, match=r"shaders/broken2\.comp:4:"):
        gl.compile_source(src2, "shaders/broken2.comp")
    # An error inside the included file names that file.
    with pytest.raises(RenderError, match=r"shaders/common\.glsl:\d+"):
        gl.compile_source("#define PAINTS_BINDING oops\n#include \"common.glsl\"\nvoid main() {}\n",
                          "shaders/broken3.comp")


def test_program_loads_installed_shaders_and_caches():
    assert (gl.shader_dir() / "fine.comp").is_file()
    assert gl.shader_dir() == Path(svgshade.__file__).parent / "shaders"
    a = gl.program("tessellate_count")
    assert gl.program("tessellate_count") is a
    assert gl.program("fine", {"MODE": 1}) is not gl.program("fine", {"MODE": 0})
    with pytest.raises(RenderError, match="no_such_stage"):
        gl.program("no_such_stage")


def test_float_atomics_switch(monkeypatch):
    ext = gl.context().extensions
    expected = "GL_NV_shader_atomic_float" in ext or "GL_EXT_shader_atomic_float" in ext
    monkeypatch.delenv("SVGSHADE_FLOAT_ATOMICS", raising=False)
    assert gl.has_float_atomics() == expected
    with gl.reproducible():  # the optimizer's loop: fixed-order sums
        assert gl.has_float_atomics() is False
        monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", "1")  # asked for explicitly: allowed even there
        assert gl.has_float_atomics() == expected
    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", "0")
    assert gl.has_float_atomics() is False


def test_buffer_pool_grows_and_round_trips():
    pool = gl.BufferPool()
    a = np.arange(10, dtype=np.int32)
    buf = pool.put("x", a)
    np.testing.assert_array_equal(gl.read(buf, np.int32, 10), a)
    same = pool.put("x", a[:4] * 3)
    assert same is buf  # no reallocation when it fits
    big = np.random.default_rng(0).standard_normal(5000).astype(np.float32)
    buf2 = pool.put("x", big)
    np.testing.assert_array_equal(gl.read(buf2, np.float32, 5000), big)
    z = pool.zeros("x", 400)
    assert not gl.read(z, np.float32, 100).any()
    assert gl.groups_1d(10, 64) == (1, 1, 1)
    gx, gy, _ = gl.groups_1d(64 * 70000, 64)
    assert gx * gy >= 70000 and gx <= 65535
    with pytest.raises(RenderError):
        gl.upload(np.zeros(3, np.complex64))
    pool.release()


def test_large_dispatch_folds_into_y():
    """More than 65535 workgroups: groups_1d folds into y and GLOBAL_INDEX_1D unfolds it."""
    prog = gl.compile_source(
        "layout(local_size_x = 64) in;\nlayout(std430, binding = 0) buffer B { int o[]; };\n"
        "uniform int n;\nvoid main() { uint i = GLOBAL_INDEX_1D; if (i < uint(n)) o[i] = int(i) * 3; }\n",
        "fold.comp")
    n = 65536 * 64 + 1000  # 65552 groups: does not fit in x
    assert gl.groups_1d(n, 64)[1] == 2
    buf = gl.upload(np.full(n, -1, np.int32), 0)
    gl.dispatch(prog, gl.groups_1d(n, 64), {"n": n})
    out = gl.read(buf, np.int32, n)
    np.testing.assert_array_equal(out, np.arange(n, dtype=np.int32) * 3)


# ------------------------------------------------------------------------------------- degenerate

def _forward(glr, sc: Scene, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    d = inputs(sc, w, h)
    got, _ = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                         d["item_width"], d["paints"], w, h)
    t, b = twin_stages(d, w, h)
    ref = fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"], d["paints"],
               w, h)
    return got, ref


def test_degenerate_inputs_finite_and_match_twin(glr):
    sq = [(10, 10), (40, 10), (40, 40), (10, 40)]
    zero_len = fill_path(poly_points([(20, 20), (20, 20), (50, 20), (50, 50), (50, 50)], dtype=torch.float32),
                         [0.3, 0.3, 0.9, 1])
    coincident = fill_path(torch.full((12, 2), 30.0), [1, 0, 0, 1])
    stroke_dot = SPath(points=torch.full((4, 2), 16.0), segments=[1], closed=[False], fill=None)
    stroke_dot.stroke = svgshade.Stroke(color=torch.tensor([0.0, 0.5, 0.0, 1.0]), width=torch.tensor(6.0),
                                        linecap="round")
    off = fill_path(poly_points([(x + 500, y - 300) for x, y in sq], dtype=torch.float32), [0, 1, 0, 1])
    left = fill_path(poly_points([(x - 200, y) for x, y in sq], dtype=torch.float32), [0, 1, 1, 1])
    huge = fill_path(poly_points([(-1e6, -1e6), (1e6, -1e6), (1e6, 1e6), (-1e6, 1e6)], dtype=torch.float32),
                     [0.5, 0.5, 0.5, 0.5])
    spike = fill_path(poly_points([(5, 5), (1e6, 30), (5, 60)], dtype=torch.float32), [0.9, 0.1, 0.1, 0.8])
    sc = scene([zero_len, coincident, stroke_dot, off, left, spike], 64, 64)
    got, ref = _forward(glr, sc, 64, 64)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref, atol=1e-4)
    assert got[..., 3].max() > 0.5
    # Under a 1e6 square at alpha 0.5, every pixel is the same composite over half of it.
    g2, r2 = _forward(glr, scene([huge, *sc.paths], 64, 64), 64, 64)
    assert np.isfinite(g2).all()
    np.testing.assert_allclose(g2, r2, atol=1e-4)
    np.testing.assert_allclose(g2, 0.5 * np.array([0.5, 0.5, 0.5, 1.0]) * (1 - got[..., 3:4]) + got,
                               atol=1e-4)


def test_canvas_covering_rect(glr):
    """A background rect larger than the canvas on every side covers every pixel exactly once.

    Only its left edge survives binning (the others are above, below or right of the canvas);
    the bbox must still span the canvas (contract item 9). Also a rect reaching past the right
    border only, and one wholly left of the canvas (nothing drawn); bboxes equal the twin's.
    """
    for w, h in ((64, 48), (70, 33)):
        bleed = fill_path(poly_points([(-10, -10), (w + 10, -10), (w + 10, h + 10), (-10, h + 10)],
                                      dtype=torch.float32), [0.2, 0.4, 0.6, 1.0])
        img = _forward(glr, scene([bleed], w, h), w, h)[0]
        np.testing.assert_allclose(img, np.broadcast_to([0.2, 0.4, 0.6, 1.0], (h, w, 4)), atol=1e-5)
        d = inputs(scene([bleed], w, h), w, h)
        t, ref = twin_stages(d, w, h)
        got = glr.binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"],
                          d["item_width"], w, h)
        np.testing.assert_array_equal(got["item_bbox"], ref["item_bbox"])
        assert got["item_bbox"][0].tolist() == [0, 0, -(-w // 16), -(-h // 16)]
        right = fill_path(poly_points([(w / 2, 5), (w + 40, 5), (w + 40, h - 5), (w / 2, h - 5)],
                                      dtype=torch.float32), [1.0, 0.0, 0.0, 1.0])
        img = _forward(glr, scene([right], w, h), w, h)[0]
        exp = np.zeros((h, w))
        exp[5:h - 5, w // 2:] = 1.0  # w is even: the left edge is on a pixel boundary
        np.testing.assert_allclose(img[..., 3], exp, atol=1e-5)
        left = fill_path(poly_points([(-50, 5), (-20, 5), (-20, h), (-50, h)], dtype=torch.float32),
                         [1.0, 0.0, 0.0, 1.0])
        assert not _forward(glr, scene([left], w, h), w, h)[0].any()


def test_empty_scene(glr):
    d = inputs(scene([], 40, 24), 40, 24)
    g, _ = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                       d["item_width"], d["paints"], 40, 24)
    assert g.shape == (24, 40, 4) and not g.any()
    ids, _ = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                         d["item_width"], d["paints"], 40, 24, mode=1)
    assert (ids == -1).all()
    # Items without any line that reaches the canvas, and zero segments.
    d = {"cubics": np.zeros((0, 8), np.float32), "seg_flags": np.zeros(0, np.int32),
         "seg_item": np.zeros(0, np.int32), "items": np.array([[0, -1, 0, 0]], np.int32),
         "item_color": np.ones((1, 4), np.float32), "item_width": np.zeros(1, np.float32)}
    img, frame = glr.forward(d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"],
                             d["item_width"], None, 17, 9)
    assert img.shape == (9, 17, 4) and not img.any() and frame.n_path_tiles == 0
    # The numpy twin agrees on the same degenerate buffers.
    from svgshade.raster import binning as twin_binning
    from svgshade.raster import fine as twin_fine
    from svgshade.raster import tessellate as twin_tessellate

    t = twin_tessellate(d["cubics"], d["seg_flags"], 17, 9)
    b = twin_binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"],
                     d["item_width"], 17, 9)
    twin = twin_fine(b, t["lines"], t["line_flags"], d["items"], d["item_color"], d["item_width"],
                     None, 17, 9)
    np.testing.assert_array_equal(img, twin)


def test_ten_thousand_paths(glr):
    """10,000 small paths at 256²: finite, equal to the twin, and every path drawn."""
    rng = np.random.default_rng(7)
    paths = []
    for _ in range(10_000):
        c = rng.uniform(0, 256, 2)
        paths.append(fill_path(circle_points(float(c[0]), float(c[1]), float(rng.uniform(0.5, 3)),
                                             dtype=torch.float32), [*rng.uniform(0, 1, 3), 0.8]))
    sc = scene(paths, 256, 256)
    got, ref = _forward(glr, sc, 256, 256)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref, atol=1e-4)
    assert got[..., 3].mean() > 0.3


def test_canvas_sizes_not_multiple_of_tile(glr):
    sc = f32_scene(random_scene(11, 6, 50))
    for w, h in ((50, 37), (17, 50), (1, 1)):
        got, ref = _forward(glr, sc, w, h)
        assert got.shape == (h, w, 4)
        np.testing.assert_allclose(got, ref, atol=1e-4)


def test_big_canvas_runs_in_bands(glr, monkeypatch):
    """Outputs over the SSBO size limit are rendered in bands of tile rows (limit lowered here)."""
    sc = f32_scene(random_scene(12, 8, 80))
    w, h = 80, 75
    d = inputs(sc, w, h)
    args = (d["cubics"], d["seg_flags"], d["seg_item"], d["items"], d["item_color"], d["item_width"],
            d["paints"], w, h)
    whole, _ = glr.forward(*args)
    ids_whole, _ = glr.forward(*args, mode=1)
    monkeypatch.setattr(gl_core, "_max_ssbo", 16 * w * 16 * 2 + 100)  # two tile rows of RGBA per band
    banded, _ = gl.GLRasterizer().forward(*args)
    ids_banded, _ = gl.GLRasterizer().forward(*args, mode=1)
    np.testing.assert_array_equal(banded, whole)
    np.testing.assert_array_equal(ids_banded, ids_whole)
    with pytest.raises(RenderError, match="storage limit"):
        gl.BufferPool().get("huge", 10**9)


def test_other_thread_gets_clear_error(glr):
    """The EGL context is current on one thread; another thread gets a RenderError, not a crash."""
    import threading

    gl.context()
    seen: list[BaseException] = []

    def work() -> None:
        try:
            glr.forward(np.zeros((0, 8), np.float32), np.zeros(0, np.int32), np.zeros(0, np.int32),
                        np.zeros((0, 4), np.int32), np.zeros((0, 4), np.float32), np.zeros(0, np.float32),
                        None, 8, 8)
        except BaseException as exc:  # noqa: BLE001 - the test inspects it
            seen.append(exc)

    th = threading.Thread(target=work)
    th.start()
    th.join()
    assert len(seen) == 1 and isinstance(seen[0], RenderError) and "thread" in str(seen[0])


def test_bad_sizes_raise(glr):
    with pytest.raises(RenderError):
        glr.tessellate(np.zeros((0, 8), np.float32), np.zeros(0, np.int32), 0, 10)
    with pytest.raises(RenderError):
        glr.forward(np.zeros((0, 8), np.float32), np.zeros(0, np.int32), np.zeros(0, np.int32),
                    np.zeros((0, 4), np.int32), np.zeros((0, 4), np.float32), np.zeros(0, np.float32),
                    None, 8, 8, mode=3)


def test_missing_egl_gives_clear_error(monkeypatch):
    """Where EGL is missing the context error names the Debian packages (simulated)."""
    import moderngl

    def fail(*a, **k):
        raise Exception("eglGetDisplay failed")

    from glcontext import egl

    monkeypatch.setattr(gl_core, "_ctx", None)
    monkeypatch.setattr(moderngl, "create_standalone_context", fail)
    monkeypatch.setattr(egl, "create_context", fail)  # gl_core._create calls glcontext directly
    with pytest.raises(RenderError) as err:
        gl.context()
    msg = str(err.value)
    assert "libegl1" in msg and "libgl1-mesa-dri" in msg and "libegl-mesa0" in msg and "4.3" in msg
