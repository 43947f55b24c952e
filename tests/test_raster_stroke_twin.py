"""The numpy twin of stroke expansion (``stroke_expand`` over ``arrayops.NumpyArrays``).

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
from svgshade.raster import pack, stroke_expand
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
def test_render_array_equals_render_on_strokes(backend: str, request) -> None:
    if backend == "shader":
        request.getfixturevalue("glr")
    want = svgshade.render(svgshade.load_svg(STROKED_SVG), 80, 60, backend=backend).numpy()
    got = render_array(svgshade.load_svg(STROKED_SVG, tensors=False), 80, 60, backend=backend)
    assert want[..., 3].sum() > 100
    assert np.array_equal(got, want)
