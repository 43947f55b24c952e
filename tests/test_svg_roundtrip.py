"""save_svg / load_svg round trips, and the loader's semantics checked against resvg on real files.

Parser conformance without our rasterizer: resvg renders the original file and our flattened
``save_svg`` output (a Scene with every transform, style, <use> and gradient unit baked in); the
two images must agree within 1/255 mean absolute difference (premultiplied RGBA). Files that use a
feature svgshade refuses are listed in ``REFUSED`` with the reason, and must warn about it.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import svgshade
from svgshade.errors import InputError
from svgshade.svg import SvgUnsupportedWarning, save_svg, scene_to_svg_string

resvg_py = pytest.importorskip("resvg_py")
from PIL import Image  # noqa: E402

FOLDERS = ["corpus/twemoji", "corpus/openmoji", "corpus/fluent-emoji-flat", "corpus/noto", "openclipart",
           "twemoji", "openmoji", "fluent-emoji-flat", "dicebear", "facesjs"]

# Files whose flattened drawing differs from the original because of a refused feature.
REFUSED: dict[str, str] = {
    "dicebear/bottts_alice_top-glowingBulb02.svg": "filter (not supported)",
}
_REASON_WARNING = {"mask": "mask", "filter": "filter"}


def _files(root: Path, folder: str) -> list[Path]:
    out = sorted((root / folder).rglob("*.svg"))
    assert out, f"no SVG files under {folder}"
    return out


def _load(path: Path | str) -> svgshade.Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SvgUnsupportedWarning)
        return svgshade.load_svg(path)


def assert_same_scene(a: svgshade.Scene, b: svgshade.Scene, what: str = "") -> None:
    """Same canvas, paths, colours (1e-6), fill rules, strokes and ids; points within 1e-5 of the canvas."""
    scale = max(a.canvas.view_box[2], a.canvas.view_box[3])
    assert b.canvas.width == pytest.approx(a.canvas.width, rel=1e-6), what
    assert b.canvas.height == pytest.approx(a.canvas.height, rel=1e-6), what
    assert np.allclose(b.canvas.view_box, a.canvas.view_box, rtol=0, atol=1e-7 * scale), what
    assert len(a.paths) == len(b.paths), what
    assert_same_layers(a.layers, b.layers, what)
    if not a.paths:
        return
    def meta(p: svgshade.Path) -> tuple:
        data = {k: v for k, v in p.attrs.items() if k.startswith("data-")}
        kinds = (p.fill is None, p.fill_paint is None, p.stroke is None)
        return (p.segments, p.closed, p.fill_rule, p.id, kinds, data)

    for i, (m, n) in enumerate(zip(map(meta, a.paths), map(meta, b.paths), strict=True)):
        assert m == n, f"{what} path {i}: {m} != {n}"
    pa = torch.cat([p.points for p in a.paths]).double()
    pb = torch.cat([p.points for p in b.paths]).double()
    err = (pa - pb).abs().max().item()
    assert err <= 1e-5 * scale, f"{what}: points differ by {err}"
    fa = [p.fill for p in a.paths if p.fill is not None]
    if fa:
        fb = [p.fill for p in b.paths if p.fill is not None]
        assert torch.allclose(torch.stack(fa), torch.stack(fb), atol=1e-6), what
    sa = [p.stroke for p in a.paths if p.stroke is not None]
    sb = [p.stroke for p in b.paths if p.stroke is not None]
    if sa:
        ca, cb = torch.stack([s.color for s in sa]), torch.stack([s.color for s in sb])
        assert torch.allclose(ca, cb, atol=1e-6), what
        wa = torch.stack([s.width for s in sa]).double()
        wb = torch.stack([s.width for s in sb]).double()
        assert (wa - wb).abs().max().item() <= 1e-5 * scale, what
        assert [(s.linecap, s.linejoin) for s in sa] == [(s.linecap, s.linejoin) for s in sb], what
        assert np.allclose([s.miterlimit for s in sa], [s.miterlimit for s in sb], rtol=1e-6), what
    paints = [(p.fill_paint, q.fill_paint) for p, q in zip(a.paths, b.paths, strict=True)]
    paints += [(s.paint, t.paint) for s, t in zip(sa, sb, strict=True)]
    for g, h in paints:
        assert (g is None) == (h is None), what
        if g is not None and h is not None:
            assert (g.kind, g.spread, len(g.stops)) == (h.kind, h.spread, len(h.stops)), what
            assert np.allclose(g.coords, h.coords, rtol=1e-6, atol=1e-6 * scale), what
            assert np.allclose(g.transform, h.transform, rtol=1e-6, atol=1e-6 * scale), what
            assert np.allclose([st.offset for st in g.stops], [st.offset for st in h.stops], atol=1e-6), what
            assert np.allclose([st.color for st in g.stops], [st.color for st in h.stops], atol=1e-6), what


def assert_same_layers(a: list, b: list, what: str) -> None:
    """Same layer ranges, opacity, blend, isolation; masks of the same kind and content size."""
    assert len(a) == len(b), what
    for la, lb in zip(a, b, strict=True):
        assert (la.start, la.stop, la.blend, la.isolate) == (lb.start, lb.stop, lb.blend, lb.isolate), what
        assert float(la.opacity) == pytest.approx(float(lb.opacity), abs=1e-6), what
        ma, mb = la.mask, lb.mask
        while ma is not None or mb is not None:
            assert ma is not None and mb is not None, what
            assert (ma.kind, len(ma.paths), len(ma.layers)) == (mb.kind, len(mb.paths), len(mb.layers)), what
            ma, mb = ma.mask, mb.mask


def _resvg(**kw: object) -> np.ndarray:
    png = resvg_py.svg_to_bytes(width=128, height=128, dpi=96.0, **kw)  # dpi=0 would zero pt/mm widths
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"), dtype=np.float64) / 255.0
    return np.concatenate([a[..., :3] * a[..., 3:], a[..., 3:]], axis=-1)


@pytest.mark.parametrize("folder", FOLDERS)
def test_roundtrip_and_resvg_agree(shared_data: Path, folder: str) -> None:
    """Every file: load → save → load gives the same scene, save is idempotent, and resvg draws
    the flattened scene like the original (except the REFUSED files, which must warn)."""
    failures: list[str] = []
    for f in _files(shared_data, folder):
        rel = f.relative_to(shared_data).as_posix()
        s = _load(f)
        text = scene_to_svg_string(s)
        s2 = _load(text)
        assert_same_scene(s, s2, rel)
        assert scene_to_svg_string(s2) == text, f"{rel}: save is not idempotent"
        if rel in REFUSED:
            kinds = [k for k in _REASON_WARNING if REFUSED[rel].startswith(k) or f" {k}" in REFUSED[rel]]
            assert kinds, rel
            for k in kinds:
                assert any(w.startswith(_REASON_WARNING[k]) for w in s.warnings), (rel, s.warnings)
            continue
        a, b = _resvg(svg_path=str(f)), _resvg(svg_string=text)
        if a.shape != b.shape:
            failures.append(f"{rel}: size {a.shape} vs {b.shape}")
            continue
        d = float(np.abs(a - b).mean() * 255.0)
        if d > 1.0:
            failures.append(f"{rel}: mean |diff| {d:.3f}/255 warnings={s.warnings}")
    assert not failures, "\n".join(failures)


def test_refused_list_is_honest(shared_data: Path) -> None:
    """Every refused file exists and really does differ when drawn without the refused feature."""
    for rel in REFUSED:
        f = shared_data / rel
        assert f.is_file(), rel
        flat = scene_to_svg_string(_load(f))
        d = float(np.abs(_resvg(svg_path=str(f)) - _resvg(svg_string=flat)).mean() * 255)
        assert d > 1.0, f"{rel} now agrees with resvg (diff {d:.3f}); remove it from REFUSED"


def test_save_svg_file_is_atomic_and_clean(tmp_path: Path) -> None:
    s = _load('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 36 36"><g transform="translate(1 2)">'
              '<linearGradient id="g"><stop stop-color="red"/><stop offset="1" stop-color="blue"/>'
              '</linearGradient><rect id="r" data-k="v" width="10" height="10" fill="url(#g)" opacity="0.5"/>'
              '<circle r="3" fill="none" stroke="#123456" stroke-width="2" stroke-linecap="round"/>'
              "</g></svg>")
    out = tmp_path / "o.svg"
    assert save_svg(s, out) == str(out)
    text = out.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["o.svg"]  # no temp file left behind
    assert text.count("<path ") == 2 and "transform=" not in text.replace("gradientTransform", "")
    assert 'id="r"' in text and 'data-k="v"' in text and "<defs><linearGradient" in text
    assert_same_scene(s, _load(out))
    # optimized colours that are not 8-bit values survive too
    s.paths[1].stroke.color = torch.tensor([0.123456, 0.5, 0.999, 0.3])
    s.paths[0].points = s.paths[0].points + 0.0123456
    assert_same_scene(s, _load(scene_to_svg_string(s)))
    with pytest.raises(InputError):
        save_svg(s, tmp_path / "missing-dir" / "o.svg")
    s.paths[0].points[0, 0] = float("nan")
    with pytest.raises(InputError):
        scene_to_svg_string(s)


def test_scene_comparison_can_fail() -> None:
    s = _load('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 100"><rect width="10" height="10" '
              'fill="red" stroke="blue"/></svg>')
    assert_same_scene(s, s.clone())
    moved = s.clone()
    moved.paths[0].points[2, 1] += 1e-3 * 100
    with pytest.raises(AssertionError):
        assert_same_scene(s, moved)
    recoloured = s.clone()
    recoloured.paths[0].stroke.color[0] = 0.01
    with pytest.raises(AssertionError):
        assert_same_scene(s, recoloured)


def test_layers_round_trip() -> None:
    """Group opacity, a mask with a masked mask, a blend mode and isolation survive save → load,
    and draw the same."""
    text = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 40 40">'
            '<mask id="inner" maskUnits="userSpaceOnUse" x="0" y="0" width="40" height="20">'
            '<rect width="40" height="40" fill="white"/></mask>'
            '<mask id="m" mask="url(#inner)" style="mask-type:alpha"><circle cx="20" cy="20" r="15" '
            'fill-opacity="0.7"/></mask>'
            '<rect width="40" height="40" fill="#88c"/>'
            '<g opacity="0.6" mask="url(#m)"><rect x="5" y="5" width="20" height="20" fill="red"/>'
            '<rect x="15" y="15" width="20" height="20" fill="blue" style="mix-blend-mode:screen"/></g>'
            '<g style="isolation:isolate"><rect x="0" y="30" width="40" height="10" fill="green"/>'
            '<rect x="30" y="0" width="10" height="40" fill="#f80" style="mix-blend-mode:multiply"/></g>'
            '</svg>')
    s = _load(text)
    assert [(la.start, la.stop, la.blend, la.isolate, la.mask is not None) for la in s.layers] == [
        (1, 3, "normal", False, True), (2, 3, "screen", False, False), (3, 5, "normal", True, False),
        (4, 5, "multiply", False, False)]
    out = scene_to_svg_string(s)
    s2 = _load(out)
    assert_same_scene(s, s2, "layers")
    assert scene_to_svg_string(s2) == out
    a = svgshade.render(s, 40, 40, backend="reference").numpy()
    b = svgshade.render(s2, 40, 40, backend="reference").numpy()
    assert np.abs(a - b).max() < 1e-5
    d = float(np.abs(_resvg(svg_string=text) - _resvg(svg_string=out)).mean() * 255.0)
    assert d < 0.5, d  # resvg draws the written layers like the original
