"""``svgshade render``: writes the PNG that ``render`` computes; bad input exits 2, writes nothing."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import svgshade
from svgshade.cli import main

SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="40" height="20" viewBox="0 0 40 20">'
       '<rect x="2" y="2" width="20" height="10" fill="#ff0000" fill-opacity="0.5"/>'
       '<circle cx="30" cy="10" r="6" fill="blue"/></svg>')


def test_render_writes_png_matching_render(tmp_path, capsys):
    src = tmp_path / "in.svg"
    src.write_text(SVG)
    out = tmp_path / "sub" / "out.png"
    assert main(["render", str(src), "-o", str(out), "--width", "80", "--backend", "reference"]) == 0
    png = np.asarray(Image.open(out))
    assert png.shape == (40, 80, 4)  # height from the aspect ratio
    want = svgshade.render(svgshade.load_svg(SVG), 80, 40, backend="reference").numpy()
    np.testing.assert_allclose(png / 255.0, want, atol=0.5 / 255 + 1e-6)
    assert str(out) in capsys.readouterr().out
    assert not [p for p in out.parent.iterdir() if p.name != "out.png"]  # no temp file left


def test_render_with_background_and_height(tmp_path):
    src = tmp_path / "in.svg"
    src.write_text(SVG)
    out = tmp_path / "out.png"
    assert main(["render", str(src), "-o", str(out), "--width", "40", "--height", "30",
                 "--background", "white", "--backend", "reference"]) == 0
    png = np.asarray(Image.open(out))
    assert png.shape == (30, 40, 3)
    assert tuple(png[0, 0]) == (255, 255, 255)  # letterbox: xMidYMid meet leaves white bands
    assert tuple(png[15, 30]) == (0, 0, 255)
    np.testing.assert_allclose(png[12, 10], [255, 128, 128], atol=1)  # 50% red over white


BAD = ["<svg", '<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 Q"/></svg>']


@pytest.mark.parametrize("text", BAD)
def test_bad_svg_exits_2_with_one_line_and_no_output(tmp_path, capsys, text):
    src = tmp_path / "bad.svg"
    src.write_text(text)
    out = tmp_path / "out.png"
    assert main(["render", str(src), "-o", str(out), "--width", "32", "--backend", "reference"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("svgshade: error:") and "\n" not in err
    assert not out.exists()


def test_refuses_to_overwrite_input_and_bad_background(tmp_path, capsys):
    src = tmp_path / "in.svg"
    src.write_text(SVG)
    assert main(["render", str(src), "-o", str(src), "--width", "32", "--backend", "reference"]) == 2
    assert src.read_text() == SVG
    out = tmp_path / "o.png"
    assert main(["render", str(src), "-o", str(out), "--width", "32", "--background", "notacolour",
                 "--backend", "reference"]) == 2
    assert not out.exists()
    assert main(["render", str(tmp_path / "missing.svg"), "-o", str(out), "--width", "32"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 3
