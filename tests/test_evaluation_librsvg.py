"""The librsvg peer of issue 15's openclipart comparison (``tools/svg_conformance.py --peer``)."""

from __future__ import annotations

import numpy as np
import pytest

import svgshade
from svgshade.evaluation import librsvg

pytestmark = pytest.mark.skipif(not librsvg.available(), reason="rsvg-convert (librsvg2-bin) not installed")

SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="5" viewBox="0 0 20 10">'
       '<rect x="4" y="2" width="8" height="4" fill="#ff0000"/></svg>')


def test_librsvg_draws_the_rect_on_the_rewritten_viewport() -> None:
    scene = svgshade.load_svg(SVG)
    img = librsvg.librsvg_at(SVG, scene, 40, 20)  # 2 px per user unit
    assert img.shape == (20, 40, 4)
    inside = np.zeros((20, 40), bool)
    inside[4:12, 8:24] = True
    np.testing.assert_allclose(img[inside], np.tile([1, 0, 0, 1], (inside.sum(), 1)), atol=1 / 255)
    assert np.all(img[~inside][:, 3] == 0)


def test_librsvg_reads_no_file_through_href(tmp_path) -> None:
    secret = tmp_path / "secret.svg"
    secret.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10">'
                      '<rect width="10" height="10" fill="blue"/></svg>')
    text = ('<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" '
            f'width="10" height="10"><image width="10" height="10" xlink:href="{secret}"/></svg>')
    img = librsvg.librsvg_at(text, svgshade.load_svg(text), 10, 10)
    assert img[..., 3].max() == 0
