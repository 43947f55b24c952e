"""The whole numpy twin (via ``load_svg`` and ``render``) against an independent renderer, resvg:
mean absolute difference of premultiplied RGBA ≤ 1/255 at 128 px."""

from __future__ import annotations

import numpy as np
import pytest

import svgshade
from svgshade.evaluation.resvg import premultiplied, resvg_at

pytest.importorskip("resvg_py")
pytest.importorskip("PIL.Image")

N = 128


def mad_vs_resvg(svg_text: str) -> float:
    """Both renderers at N px wide (the harness sets the root's width/height, so both apply the same meet)."""
    scene = svgshade.load_svg(svg_text)
    h = max(1, round(N * scene.canvas.height / scene.canvas.width))
    ref = premultiplied(resvg_at(svg_text, scene, N, h))
    ours = svgshade.render(scene, N, h, backend="reference").detach().numpy().astype(np.float64)
    ours = premultiplied(ours)
    assert ref.shape == ours.shape
    return float(np.abs(ours - ref).mean())


def _random_svg(seed: int) -> str:
    rng = np.random.default_rng(seed)
    body = []
    for i in range(12):
        c = rng.uniform(8, 56, 2)
        col = "#" + "".join(f"{int(v):02x}" for v in rng.integers(0, 256, 3))
        op = rng.uniform(0.5, 1)
        if i % 3 == 0:
            body.append(f'<circle cx="{c[0]:.3f}" cy="{c[1]:.3f}" r="{rng.uniform(3, 15):.3f}" '
                        f'fill="{col}" fill-opacity="{op:.3f}"/>')
        elif i % 3 == 1:
            pts = " ".join(f"{x:.3f},{y:.3f}" for x, y in rng.uniform(2, 62, (6, 2)))
            body.append(f'<polygon points="{pts}" fill="{col}" fill-rule="evenodd" opacity="{op:.3f}"/>')
        else:
            q = rng.uniform(4, 60, (7, 2))
            d = (f"M{q[0,0]:.3f} {q[0,1]:.3f} C{q[1,0]:.3f} {q[1,1]:.3f} {q[2,0]:.3f} {q[2,1]:.3f} "
                 f"{q[3,0]:.3f} {q[3,1]:.3f} S{q[4,0]:.3f} {q[4,1]:.3f} {q[5,0]:.3f} {q[5,1]:.3f} Z")
            sw = rng.uniform(0.5, 3)
            body.append(f'<path d="{d}" fill="{col}" stroke="#203040" stroke-width="{sw:.3f}" '
                        'stroke-linejoin="round"/>')
    return ('<svg xmlns="http://www.w3.org/2000/svg" width="64" height="64" viewBox="0 0 64 64">'
            + "".join(body) + "</svg>")


@pytest.mark.parametrize("seed", [0, 1])
def test_random_shapes_match_resvg(seed):
    assert mad_vs_resvg(_random_svg(seed)) <= 1 / 255


GRADIENTS = """<svg xmlns="http://www.w3.org/2000/svg" width="128" height="128" viewBox="0 0 64 64"><defs>
<linearGradient id="a" x1="0" y1="0" x2="1" y2="0.3"><stop offset="0.1" stop-color="#f00"/>
<stop offset="0.6" stop-color="#0f0" stop-opacity="0.5"/><stop offset="1" stop-color="#00f"/></linearGradient>
<linearGradient id="b" gradientUnits="userSpaceOnUse" x1="10" y1="10" x2="30" y2="20" spreadMethod="reflect">
<stop offset="0" stop-color="#ff0"/><stop offset="1" stop-color="#0ff"/></linearGradient>
<radialGradient id="c" cx="0.5" cy="0.5" r="0.5" fx="0.3" fy="0.4"><stop offset="0" stop-color="#fff"/>
<stop offset="1" stop-color="#808"/></radialGradient>
<radialGradient id="d" gradientUnits="userSpaceOnUse" cx="40" cy="40" r="8" spreadMethod="repeat"
 gradientTransform="rotate(30 40 40) scale(1 0.5)"><stop offset="0" stop-color="#f80"/>
<stop offset="1" stop-color="#08f"/></radialGradient></defs>
<rect x="4" y="4" width="56" height="56" fill="url(#b)" opacity="0.7"/>
<rect x="4" y="4" width="40" height="30" fill="url(#a)"/>
<circle cx="24" cy="36" r="16" fill="url(#c)"/>
<ellipse cx="40" cy="40" rx="20" ry="16" fill="url(#d)" fill-opacity="0.8"/>
<circle cx="32" cy="32" r="20" fill="none" stroke="url(#a)" stroke-width="4"/></svg>"""


def test_linear_and_radial_gradients_match_resvg():
    assert mad_vs_resvg(GRADIENTS) <= 1 / 255


TWEMOJI = ["1f408.svg", "1f415.svg", "1f3c3.svg", "1f401.svg"]
# openclipart with strokes, transforms and style= (measured ≤ 0.5/255; miter joins are drawn round,
# so files with sharp mitred strokes differ more).
OPENCLIPART = ["animals/rana02_architetto_france_01.svg", "people/police_man_ganson.svg"]


@pytest.mark.parametrize("name", TWEMOJI)
def test_twemoji_match_resvg(shared_data, name):
    path = shared_data / "twemoji" / name
    if not path.is_file():
        pytest.skip(f"{name} not in shared data")
    assert mad_vs_resvg(path.read_text()) <= 1 / 255


@pytest.mark.parametrize("name", OPENCLIPART)
def test_openclipart_match_resvg(shared_data, name):
    path = shared_data / "openclipart" / name
    if not path.is_file():
        pytest.skip(f"{name} not in shared data")
    assert mad_vs_resvg(path.read_text()) <= 1 / 255
