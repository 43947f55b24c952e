"""The numpy twin of stroke expansion (``stroke_expand`` over ``arrayops.NumpyArrays``) and the
shader stage ``stroke_expand.comp`` against it.

The expansion is written once over an array namespace; these tests check that the numpy run (the
forward path: ``svgshade render``) and the torch run (autograd) give the same outlines on every
kind of stroke (joins, caps, sharp turns, dashes, dots, degenerate segments, a non-uniform
stroke transform; float32 bit for bit, as arrayops rounds transcendentals the same), that a
stroked render never imports torch, and that ``render_array``'s pixels equal ``svgshade.render``'s.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from _raster_scenes import scene
from test_raster_stroke_expand import polyline, stroked

import svgshade
from svgshade.raster import gl, pack, stroke_expand
from svgshade.raster.contract import STROKE_TRANSFORM_ATTR
from svgshade.raster.forward import _pack_for_forward, render_array

ZIGZAG = [(10.0, 10.0), (90.0, 14.0), (14.0, 22.0), (80.0, 60.0), (20.0, 80.0)]  # turns up to ~176°
CURVE = [[10.0, 80.0], [30.0, 10.0], [70.0, 10.0], [90.0, 80.0], [95.0, 90.0], [60.0, 95.0], [50.0, 60.0]]


def cases() -> dict[str, list]:
    out: dict[str, list] = {}
    for join in ("miter", "miter-clip", "round", "bevel", "arcs"):
        for ml in (1.5, 4.0, 30.0):
            out[f"{join}-{ml}"] = [stroked(polyline(ZIGZAG), 6.0, join=join, ml=ml)]
    for cap in ("butt", "round", "square"):
        out[f"cap-{cap}"] = [stroked(CURVE, 5.0, join="round", cap=cap, segments=[2])]
    out["closed"] = [stroked(polyline(ZIGZAG, closed=True), 4.0, join="miter", closed=True)]
    out["sharp-170"] = [stroked(polyline([(10.0, 50.0), (90.0, 50.0), (10.0, 53.0)]), 8.0)]
    out["hairpin-180"] = [stroked(polyline([(10.0, 50.0), (90.0, 50.0), (20.0, 50.0)]), 8.0, cap="round")]
    out["zero-length-segments"] = [stroked(polyline([(10.0, 10.0), (10.0, 10.0), (60.0, 20.0), (60.0, 20.0),
                                                     (60.0, 70.0)]), 5.0, join="bevel", cap="square")]
    out["dot-round"] = [stroked(polyline([(40.0, 40.0), (40.0, 40.0)]), 9.0, cap="round")]
    out["dot-square"] = [stroked(polyline([(40.0, 40.0), (40.0, 40.0)]), 9.0, cap="square")]
    out["dashes"] = [stroked(CURVE, 3.0, join="miter", cap="butt", segments=[2], dash=[7, 3, 2, 3],
                             offset=4.0)]
    out["dashes-dots"] = [stroked(polyline(ZIGZAG), 4.0, cap="round", dash=[0, 6])]
    out["dashes-closed"] = [stroked(polyline(ZIGZAG, closed=True), 3.0, closed=True, cap="square",
                                    dash=[11, 4], offset=-3.0)]
    aniso = stroked(polyline(ZIGZAG[:3]), 4.0, join="round")
    aniso.attrs = {STROKE_TRANSFORM_ATTR: "2 0 0.5 0.5"}
    out["non-uniform"] = [aniso]
    out["two-strokes-and-a-fill"] = [stroked(polyline(ZIGZAG), 2.0), *out["cap-round"], *out["dashes"]]
    return out


CASES = cases()


def _expanded(paths: list, dtype: torch.dtype) -> tuple[dict, dict]:
    """The same packed buffers expanded by the torch run and by the numpy run."""
    sc = scene([_as(p, dtype) for p in paths], 100, 100)
    with stroke_expand.ramp_strokes():
        raw = pack(sc, 100, 100)
    t = stroke_expand.expand_packed(raw, sc, 1.0)
    n = stroke_expand.expand_packed({k: v.detach().numpy() for k, v in raw.items()}, sc, 1.0)
    return {k: v.detach().numpy() for k, v in t.items()}, n


def _as(p, dtype):
    import copy

    q = copy.copy(p)
    q.points = p.points.to(dtype)
    q.stroke = copy.copy(p.stroke)
    q.stroke.color, q.stroke.width = p.stroke.color.to(dtype), p.stroke.width.to(dtype)
    return q


@pytest.mark.parametrize("case", sorted(CASES))
def test_numpy_twin_gives_torchs_outline(case: str) -> None:
    for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 0.0)):  # float32: the same bits
        t, n = _expanded(CASES[case], dtype)
        for k in ("seg_item", "seg_flags", "items"):
            assert np.array_equal(t[k], n[k]), (case, k)
        assert n["cubics"].dtype == t["cubics"].dtype, case
        assert t["cubics"].shape[0] > 0
        np.testing.assert_allclose(n["cubics"], t["cubics"], rtol=0, atol=tol, err_msg=case)


def test_forward_pack_expands_strokes_as_pack_does() -> None:
    """forward's float32 numpy pack + expansion equals pack()'s torch one bit for bit."""
    paths = CASES["two-strokes-and-a-fill"]
    sc32 = scene([_as(p, torch.float32) for p in paths], 100, 100)
    want = {k: v.detach().numpy() for k, v in pack(sc32, 100, 100).items()}
    got = _pack_for_forward(sc32, 100, 100)
    assert got["cubics"].dtype == np.float32
    assert np.array_equal(got["seg_item"], want["seg_item"]) and np.array_equal(got["items"], want["items"])
    assert np.array_equal(got["cubics"], want["cubics"])


STROKED_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="40" height="30">'
               '<path d="M4 4 L30 8 L6 20 Q30 30 36 4" fill="none" stroke="#0a6" stroke-width="3" '
               'stroke-linejoin="miter" stroke-dasharray="5 2" stroke-linecap="round"/>'
               '<rect x="8" y="8" width="20" height="12" fill="#f80" stroke="black" stroke-width="2"/></svg>')


def test_stroked_render_never_imports_torch(tmp_path) -> None:
    src = tmp_path / "s.svg"
    src.write_text(STROKED_SVG)
    out = tmp_path / "s.png"
    code = ("import sys; from svgshade.cli import main; "
            f"rc = main(['render', {str(src)!r}, '-o', {str(out)!r}, '--width', '40', "
            "'--backend', 'reference']); "
            "assert 'torch' not in sys.modules, 'torch was imported'; sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    from PIL import Image

    img = np.asarray(Image.open(out))
    assert img[14, 18, 3] == 255 and img[2, 1, 3] == 0  # the stroke over the fill; empty corner


@pytest.mark.parametrize("backend", ["reference", "shader"])
def test_render_array_equals_render_on_strokes(backend: str, request, monkeypatch) -> None:
    """Bit for bit with the twin's outline (the shader stage's: test_fused_forward_draws_...)."""
    if backend == "shader":
        request.getfixturevalue("glr")
    monkeypatch.setenv("SVGSHADE_STROKE_STAGE", "twin")
    want = svgshade.render(svgshade.load_svg(STROKED_SVG), 80, 60, backend=backend).numpy()
    got = render_array(svgshade.load_svg(STROKED_SVG, tensors=False), 80, 60, backend=backend)
    assert want[..., 3].sum() > 100
    assert np.array_equal(got, want)


def stage_inputs(paths: list, size: int = 100) -> dict[str, np.ndarray]:
    """The stroke stage's buffers for paths (expand_packed's deferred form, numpy float32)."""
    sc = scene([_as(p, torch.float32) for p in paths], size, size)
    with stroke_expand.ramp_strokes():
        raw = {k: v.detach().numpy() for k, v in pack(sc, size, size).items()}
    out = stroke_expand.expand_packed(raw, sc, 1.0, defer=True)
    assert "strokes" in out and not (out["items"][:, 0] == 2).any()
    return out["strokes"]


def check_stage(glr, sx: dict[str, np.ndarray]) -> int:
    """stroke_expand.comp's lines equal the twin's, line for line, to float32 rounding (of the
    coordinates and of the offsets: h·cos θ on the GPU's float32 cos is off by ~1e-6·h)."""
    ref = stroke_expand.stroke_expand(**sx)
    got = glr.stroke_expand(**sx)
    assert got["lines"].shape == ref["lines"].shape
    np.testing.assert_array_equal(got["line_poly"], ref["line_poly"])
    h = sx["poly_param"][ref["line_poly"], 0][:, None]
    scale = np.maximum(np.maximum(1.0, np.abs(ref["lines"])), h)
    assert np.all(np.abs(got["lines"] - ref["lines"]) <= 1.6e-5 * scale)
    return ref["lines"].shape[0]


@pytest.mark.parametrize("case", sorted(k for k in CASES if k != "non-uniform"))
def test_shader_stage_matches_twin(glr, case: str) -> None:
    assert check_stage(glr, stage_inputs(CASES[case])) > 0


def test_shader_stage_twin_is_expand() -> None:
    """The twin's lines, zero-length ones dropped, are expand_packed's outline, in order."""
    paths = CASES["two-strokes-and-a-fill"]
    ref = stroke_expand.stroke_expand(**stage_inputs(paths))["lines"]
    t, _ = _expanded(paths, torch.float32)
    c = t["cubics"].reshape(-1, 4, 2)
    want = np.concatenate([c[:, 0], c[:, 3]], 1)[t["seg_flags"] == stroke_expand.STRAIGHT]
    keep = (ref[:, 0] != ref[:, 2]) | (ref[:, 1] != ref[:, 3])
    assert np.array_equal(ref[keep], want)


def test_stroke_offsets_order_the_contour() -> None:
    """Blocks run left by vertex, end cap, right backwards, start cap; polylines one after another."""
    counts = np.array([[1, 0, 1, 3], [2, 0, 3, 0], [1, 4, 1, 0], [1, 2, 1, 2]])
    info = np.array([[0, 3, 0, 0], [3, 1, 0, 0]])
    off, total = stroke_expand.stroke_offsets(counts, info)
    assert total == 22
    assert off.tolist() == [[0, 4, 12, 13], [1, 4, 9, 16], [3, 4, 8, 16], [16, 17, 19, 20]]


def test_fused_forward_draws_strokes_with_the_stage(glr, monkeypatch) -> None:
    """render_array on the shader expands on the GPU; within float32 noise of the twin's outline."""
    sc = svgshade.load_svg(STROKED_SVG, tensors=False)
    calls = []
    real = gl.GLRasterizer._stroke_points_gpu

    def spy(self, fr, sx):
        calls.append(sx["vtx"].shape[0])
        return real(self, fr, sx)

    monkeypatch.setattr(gl.GLRasterizer, "_stroke_points_gpu", spy)
    got = render_array(sc, 160, 120, backend="shader")
    assert calls and calls[0] > 10
    monkeypatch.setenv("SVGSHADE_STROKE_STAGE", "twin")
    want = render_array(sc, 160, 120, backend="shader")
    assert len(calls) == 1 and want[..., 3].sum() > 1000
    assert np.abs(got - want).max() < 1e-4


def test_shader_stage_matches_twin_on_random_strokes(glr) -> None:
    """Random polylines, widths 0.5-300 px, every join and cap, closed and dashed: the stage's
    float32 decisions (join kinds, arc steps) give the twin's line counts. (150 such scenes, 66k
    lines, all matched when this was written; 30 run here.)"""
    rng = np.random.default_rng(11)
    lines = 0
    for _ in range(30):
        paths = []
        for _ in range(4):
            pts = [tuple(50 + rng.uniform(-45, 45, 2)) for _ in range(int(rng.integers(2, 7)))]
            closed = bool(rng.random() < 0.3)
            dash = [float(rng.uniform(0, 10)), float(rng.uniform(1, 10))] if rng.random() < 0.3 else None
            width = float(rng.choice([0.5, 3.0, 9.0, 40.0, 300.0]))
            paths.append(stroked(polyline(pts, closed=closed), width,
                                 join=str(rng.choice(["miter", "miter-clip", "round", "bevel"])),
                                 cap=str(rng.choice(["butt", "round", "square"])), closed=closed,
                                 ml=float(rng.uniform(1, 10)), dash=dash))
        lines += check_stage(glr, stage_inputs(paths))
    assert lines > 5000


def test_render_array_keeps_crisp_edges(monkeypatch) -> None:
    """pack_arrays flags shape-rendering="crispEdges" fills ITEM_ALIASED as pack does (it did not:
    stroked scenes went through pack itself then, so this showed once strokes took pack_arrays)."""
    monkeypatch.setenv("SVGSHADE_STROKE_STAGE", "twin")
    src = ('<svg viewBox="0 0 200 200" xmlns="http://www.w3.org/2000/svg"><circle cx="100" cy="100" r="80" '
           'fill="green" shape-rendering="crispEdges"/><rect x="1" y="1" width="198" height="198" '
           'fill="none" stroke="black"/></svg>')
    for backend in ("reference", "shader"):
        want = svgshade.render(svgshade.load_svg(src), 150, 150, backend=backend).numpy()
        got = render_array(svgshade.load_svg(src, tensors=False), 150, 150, backend=backend)
        assert np.array_equal(got, want), backend
        assert set(np.unique(got[20:-20, 20:-20, 3])) <= {0.0, 1.0}  # aliased: no partial coverage
