"""``<image>``: data: URIs and files only inside ``load_svg(..., resources=DIR)``; SVG images are
drawn as nested vector content, raster images are loaded into ``scene.images`` (drawn by
svgshade/raster/image_layer.py: tests/test_raster_image_layer.py).
"""

from __future__ import annotations

import base64
import io
import os
import warnings
from pathlib import Path

import numpy as np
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
    assert img.clip == pytest.approx((0, 0, 4, 2)) and img.rendering == "auto"
    assert not msgs  # drawn: nothing to warn about


@pytest.mark.parametrize("par,transform,clip", [
    # 4 × 2 px into 40 × 40: meet scales by 10 and centres; slice scales by 20 and clips
    ("xMidYMid meet", (10, 0, 0, 10, 0, 10), (0, -1, 4, 4)),
    ("xMidYMid slice", (20, 0, 0, 20, -20, 0), (1, 0, 2, 2)),
    ("xMaxYMax slice", (20, 0, 0, 20, -40, 0), (2, 0, 2, 2)),
    ("none", (10, 0, 0, 20, 0, 0), (0, 0, 4, 2)),
])
def test_raster_preserve_aspect_ratio_and_viewport_clip_in_image_pixels(
        par: str, transform: tuple[float, ...], clip: tuple[float, ...]) -> None:
    uri = "data:image/png;base64," + base64.b64encode(png(4, 2)).decode()
    s, _ = load(f'<image width="40" height="40" preserveAspectRatio="{par}" href="{uri}"/>')
    (img,) = s.images
    assert img.transform == pytest.approx(transform)
    assert img.clip == pytest.approx(clip)


def test_image_rendering_is_inherited() -> None:
    uri = "data:image/png;base64," + base64.b64encode(png(2, 2)).decode()
    s, _ = load(f'<g style="image-rendering: pixelated"><image width="4" height="4" href="{uri}"/>'
                f'<image width="4" height="4" image-rendering="optimizeQuality" href="{uri}"/></g>'
                f'<image width="4" height="4" href="{uri}"/>')
    assert [im.rendering for im in s.images] == ["pixelated", "optimizeQuality", "auto"]


def test_undecodable_or_huge_raster_is_skipped() -> None:
    s, msgs = load('<image width="10" height="10" href="data:image/png;base64,AAAA"/>')
    assert s.images == [] and any("undecodable" in m for m in msgs)
    from PIL import Image

    buf = io.BytesIO()
    Image.new("1", (9000, 9000)).save(buf, "PNG")  # 81 Mpx, a few kB
    uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    s, msgs = load(f'<image width="10" height="10" href="{uri}"/>')
    assert s.images == [] and any("refused" in m for m in msgs)


def test_raster_image_under_a_clip_path_is_clipped() -> None:
    from svgshade.svg import clip as clipping

    if not clipping.available():
        pytest.skip("clip paths need skia-pathops")
    uri = "data:image/png;base64," + base64.b64encode(png(4, 4)).decode()
    clip = ('<clipPath id="c"><circle cx="90" cy="110" r="60"/>'
            '<rect x="20" y="20" width="50" height="30"/></clipPath>')
    s_img, _ = load(f'{clip}<g clip-path="url(#c)"><image width="200" height="200" href="{uri}"/></g>')
    s_rect, _ = load(f'{clip}<g clip-path="url(#c)"><rect width="200" height="200" fill="#f00"/></g>')
    (la,) = s_img.layers
    assert la.mask is not None and la.mask.kind == "alpha" and (la.image_start, la.image_stop) == (0, 1)
    img = svgshade.render(s_img, 100, 100, backend="reference").numpy()
    ref = svgshade.render(s_rect, 100, 100, backend="reference").numpy()  # the clip as geometry
    assert np.abs(img[..., 3] - ref[..., 3]).max() < 2 / 255
    assert img[..., 3].sum() == pytest.approx(ref[..., 3].sum(), rel=1e-3) and 1000 < ref[..., 3].sum() < 5000


def test_16_bit_grey_png_keeps_its_high_byte() -> None:
    from PIL import Image

    from svgshade.svg.image import decode_raster

    grey = (np.arange(16).reshape(4, 4) * 4000).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(grey).save(buf, "PNG", transparency=8000)
    px = decode_raster(buf.getvalue())
    assert px.shape == (4, 4, 4) and px.dtype == np.uint8
    np.testing.assert_array_equal(px[..., 0], grey >> 8)
    np.testing.assert_array_equal(px[..., 1], px[..., 2])
    assert px[0, 2, 3] == 0 and (px[..., 3] == 255).sum() == 15
