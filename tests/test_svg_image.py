"""``<image>``: data: URIs and files only inside ``load_svg(..., resources=DIR)``; SVG images are
drawn as nested vector content, raster images are loaded into ``scene.images`` (not drawn yet).
"""

from __future__ import annotations

import base64
import io
import os
import warnings
from pathlib import Path

import pytest

import svgshade
from svgshade.errors import SvgParseError
from svgshade.svg import SvgUnsupportedWarning

NS = 'xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'
INNER = f'<svg {NS} viewBox="0 0 20 10"><rect width="20" height="10" fill="#00ff00"/></svg>'


def png(w: int, h: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGBA", (w, h), (255, 0, 0, 255)).save(buf, "PNG")
    return buf.getvalue()


def load(body: str, **kw: object) -> tuple[svgshade.Scene, list[str]]:
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        s = svgshade.load_svg(f'<svg {NS} viewBox="0 0 200 200">{body}</svg>', **kw)  # type: ignore[arg-type]
    return s, [str(w.message) for w in rec if issubclass(w.category, SvgUnsupportedWarning)]


def test_svg_data_uri_is_drawn_as_nested_content_with_preserve_aspect_ratio() -> None:
    uri = "data:image/svg+xml;base64," + base64.b64encode(INNER.encode()).decode()
    s, _ = load(f'<image x="10" y="10" width="100" height="100" href="{uri}"/>'
                f'<image x="10" y="10" width="100" height="100" href="{uri}" '
                'preserveAspectRatio="xMinYMin slice"/>')
    meet, sliced = s.paths
    # 20 × 10 into 100 × 100, meet: 100 × 50 centred vertically
    assert meet.points.numpy().min(0).tolist() == pytest.approx([10, 35])
    assert meet.points.numpy().max(0).tolist() == pytest.approx([110, 85])
    # slice: 200 × 100 from the top left, clipped to the 100 × 100 viewport
    assert sliced.points.numpy().min(0).tolist() == pytest.approx([10, 10], abs=1e-3)
    assert sliced.points.numpy().max(0).tolist() == pytest.approx([110, 110], abs=1e-3)


def test_files_only_inside_resources(tmp_path: Path) -> None:
    res = tmp_path / "res"
    res.mkdir()
    (res / "in.svg").write_text(INNER)
    (tmp_path / "secret.svg").write_text(INNER)
    os.symlink(tmp_path / "secret.svg", res / "link.svg")
    doc = res / "doc.svg"
    doc.write_text(f'<svg {NS} viewBox="0 0 200 200"><image width="20" height="10" href="in.svg"/></svg>')
    assert len(svgshade.load_svg(doc, resources=res).paths) == 1
    with pytest.warns(SvgUnsupportedWarning, match="resources"):  # no folder named: nothing read
        assert svgshade.load_svg(doc).paths == []
    for href in ("../secret.svg", "link.svg", str(tmp_path / "secret.svg"), "file:///etc/passwd",
                 "http://example.com/x.svg"):
        s, msgs = load(f'<image width="20" height="10" href="{href}"/><rect width="1" height="1"/>',
                       resources=res)
        assert len(s.paths) == 1 and msgs, href  # skipped with a warning, the rest drawn
    with pytest.raises(SvgParseError, match="resources"):
        svgshade.load_svg(doc, resources=tmp_path / "nope")


def test_recursive_svg_image_is_skipped(tmp_path: Path) -> None:
    doc = tmp_path / "self.svg"
    doc.write_text(f'<svg {NS} viewBox="0 0 10 10"><rect width="1" height="1"/>'
                   '<image width="10" height="10" href="self.svg"/></svg>')
    with pytest.warns(SvgUnsupportedWarning, match="includes itself"):
        s = svgshade.load_svg(doc, resources=tmp_path)
    assert len(s.paths) == 2  # the file, and itself once inside


def test_raster_image_goes_to_scene_images() -> None:
    uri = "data:image/png;base64," + base64.b64encode(png(4, 2)).decode()
    s, msgs = load(f'<rect width="1" height="1"/><image x="10" y="20" width="40" href="{uri}"/>'
                   '<rect width="2" height="2"/>')
    (img,) = s.images
    assert img.pixels.shape == (2, 4, 4) and img.pixels[0, 0].tolist() == [255, 0, 0, 255]
    assert img.index == 1  # drawn between the two rects
    assert img.transform == pytest.approx((10, 0, 0, 10, 10, 20))  # 4 × 2 px to 40 × 20 (height auto)
    assert any("not drawn" in m for m in msgs)


def test_undecodable_or_huge_raster_is_skipped() -> None:
    s, msgs = load('<image width="10" height="10" href="data:image/png;base64,AAAA"/>')
    assert s.images == [] and any("undecodable" in m for m in msgs)
    from PIL import Image

    buf = io.BytesIO()
    Image.new("1", (9000, 9000)).save(buf, "PNG")  # 81 Mpx, a few kB
    uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    s, msgs = load(f'<image width="10" height="10" href="{uri}"/>')
    assert s.images == [] and any("refused" in m for m in msgs)
