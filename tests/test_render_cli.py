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


BAD = ["<svg", '<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0"></svg>']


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


# --------------------------------------------------------------------- many files per invocation

def _svg(color: str, w: int = 40, h: int = 20) -> str:
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">'
            f'<rect x="3" y="2" width="20" height="12" fill="{color}"/>'
            f'<path d="M 2 19 L 10 12 L 14 19" fill="#8000ff"/>'  # open: the fill closes it
            f'<path d="M 5 18 A 12 8 30 0 1 35 4" stroke="black" stroke-width="2" fill="none"/>'
            f'<polyline points="24 3 30 9 36 3" stroke="#f80" stroke-width="1.5" fill="#0ff8"/></svg>')


def _want_png(src, width: int, backend: str, background=None) -> np.ndarray:
    """The 8-bit pixels of the torch path, ``svgshade.render``, rounded as the CLI rounds."""
    scene = svgshade.load_svg(src)
    h = max(1, round(width * scene.canvas.height / scene.canvas.width))
    img = svgshade.render(scene, width, h, background=background, backend=backend).numpy()
    arr = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
    return arr[..., :3] if background is not None else arr


def test_several_files_and_a_folder_to_an_output_folder(tmp_path, capsys):
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "a.svg").write_text(_svg("red"))
    (folder / "b.svg").write_text(_svg("#00ff0080", 30, 30))
    (folder / "notes.txt").write_text("not an SVG: a folder gives only its *.svg / *.svgz")
    other = tmp_path / "c.svg"
    other.write_text(_svg("blue", 20, 40))
    out = tmp_path / "out"
    assert main(["render", str(folder), str(other), "-o", str(out), "--width", "48",
                 "--backend", "reference"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.png", "c.png"]
    for src in (folder / "a.svg", folder / "b.svg", other):
        got = np.asarray(Image.open(out / (src.stem + ".png")))
        assert np.array_equal(got, _want_png(src, 48, "reference")), src.name
    stdout = capsys.readouterr().out
    assert "rendered 3 of 3 files" in stdout


def test_one_bad_file_is_reported_in_one_line_and_skipped(tmp_path, capsys):
    good1, bad, good2 = tmp_path / "g1.svg", tmp_path / "broken.svg", tmp_path / "g2.svg"
    good1.write_text(_svg("red"))
    bad.write_text('<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0"></svg>')  # malformed XML
    good2.write_text(_svg("blue"))
    out = tmp_path / "out"
    rc = main(["render", str(good1), str(bad), str(tmp_path / "missing.svg"), str(good2), "-o", str(out),
               "--width", "32", "--background", "white", "--backend", "reference"])
    assert rc == 2  # documented: some inputs failed, the others were written
    cap = capsys.readouterr()
    errors = [ln for ln in cap.err.splitlines() if ln.startswith("svgshade: error:")]
    assert len(errors) == 2 and len(cap.err.strip().splitlines()) == 2
    assert str(bad) in errors[0] and "malformed XML" in errors[0]
    assert str(tmp_path / "missing.svg") in errors[1] and "not found" in errors[1]
    assert sorted(p.name for p in out.iterdir()) == ["g1.png", "g2.png"]  # nothing half-written
    for src in (good1, good2):
        assert np.array_equal(np.asarray(Image.open(out / (src.stem + ".png"))),
                              _want_png(src, 32, "reference", "white"))
    assert "rendered 2 of 4 files" in cap.out and "2 failed" in cap.out


def test_never_overwrites_an_input_nor_an_earlier_output(tmp_path, capsys):
    d1, d2 = tmp_path / "d1", tmp_path / "d2"
    d1.mkdir()
    d2.mkdir()
    (d1 / "x.svg").write_text(_svg("red"))
    (d2 / "x.svg").write_text(_svg("blue"))
    decoy = d1 / "x.png"  # an input that the output of d1/x.svg would replace
    decoy.write_bytes(b"not a png, and an input")
    rc = main(["render", str(d1 / "x.svg"), str(decoy), "-o", str(d1), "--width", "16",
               "--backend", "reference"])
    assert rc == 2 and decoy.read_bytes() == b"not a png, and an input"
    assert "would overwrite an input" in capsys.readouterr().err
    out = tmp_path / "out"
    assert main(["render", str(d1 / "x.svg"), str(d2 / "x.svg"), "-o", str(out), "--width", "16",
                 "--backend", "reference"]) == 2
    assert "already written for" in capsys.readouterr().err
    assert np.array_equal(np.asarray(Image.open(out / "x.png")), _want_png(d1 / "x.svg", 16, "reference"))


def test_several_inputs_need_a_folder_and_an_empty_folder_is_an_error(tmp_path, capsys):
    a = tmp_path / "a.svg"
    a.write_text(_svg("red"))
    f = tmp_path / "file.png"
    f.write_bytes(b"x")
    assert main(["render", str(a), str(a), "-o", str(f), "--width", "8"]) == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["render", str(empty), "-o", str(tmp_path / "o"), "--width", "8"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "must be a folder" in err[0] and "no SVG files" in err[1]
    assert f.read_bytes() == b"x"


def test_resources_reads_an_image_only_inside_the_folder(tmp_path, capsys):
    res = tmp_path / "res"
    res.mkdir()
    inner = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 10 10">'
             '<rect width="10" height="10" fill="#00ff00"/></svg>')
    (res / "in.svg").write_text(inner)
    (tmp_path / "secret.svg").write_text(inner)
    head = ('<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" '
            'width="20" height="20" viewBox="0 0 20 20">')
    inside, outside = res / "inside.svg", res / "outside.svg"
    inside.write_text(head + '<image width="20" height="20" href="in.svg"/></svg>')
    outside.write_text(head + '<image width="20" height="20" href="../secret.svg"/></svg>')
    out = tmp_path / "out"
    assert main(["render", str(inside), str(outside), "-o", str(out), "--width", "20",
                 "--resources", str(res), "--backend", "reference"]) == 0
    warn = capsys.readouterr().err
    assert np.array_equal(np.asarray(Image.open(out / "inside.png"))[10, 10], [0, 255, 0, 255])
    assert np.asarray(Image.open(out / "outside.png"))[..., 3].max() == 0  # not read: nothing drawn
    assert "outside the resources folder" in warn and str(outside) in warn
    assert main(["render", str(inside), "-o", str(out / "none.png"), "--width", "20",
                 "--backend", "reference"]) == 0  # without --resources no file is read at all
    assert np.asarray(Image.open(out / "none.png"))[..., 3].max() == 0
    assert "files are read only inside" in capsys.readouterr().err
    assert main(["render", str(inside), "-o", str(out / "x.png"), "--width", "20",
                 "--resources", str(tmp_path / "nope")]) == 2


def test_forward_render_never_imports_torch(tmp_path):
    import subprocess
    import sys

    src = tmp_path / "a.svg"
    src.write_text(SVG)  # fills only: exact strokes (stroke_expand) are torch code, see docs
    out = tmp_path / "a.png"
    code = ("import sys; from svgshade.cli import main; "
            f"rc = main(['render', {str(src)!r}, '-o', {str(out)!r}, '--width', '24', "
            "'--background', 'white']); "
            "assert 'torch' not in sys.modules, 'torch was imported'; sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert out.is_file()


def _real_svgs() -> list:
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    files = sorted((repo / "svgshade" / "data").glob("*.svg"))
    corpus = repo.parent / "shared" / "data" / "corpus"
    for sub in ("twemoji", "noto", "openmoji", "fluent-emoji-flat"):
        files += sorted((corpus / sub).glob("*.svg"))[:: 97][:3]
    return files


@pytest.mark.parametrize("background", [None, "white", (0.2, 0.4, 0.7, 0.3)])
def test_render_array_equals_svgshade_render_on_real_svgs(background, glr, monkeypatch):
    from svgshade.raster.forward import render_array

    # the twin's stroke outlines (the shader stage's are within float32 noise of them:
    # tests/test_raster_stroke_twin.py), so that the packs are compared bit for bit
    monkeypatch.setenv("SVGSHADE_STROKE_STAGE", "twin")

    files = [_svg("red"), _svg("#00ff0080", 30, 30), *_real_svgs()]
    for backend in ("shader", "reference"):
        for f in files[: (None if backend == "shader" else 5)]:
            want = svgshade.render(svgshade.load_svg(f), 72, 60, background=background, backend=backend)
            got = render_array(svgshade.load_svg(f, tensors=False), 72, 60, background=background,
                               backend=backend)
            assert got.dtype == np.float32 and np.array_equal(got, want.numpy()), (str(f)[-40:], backend)


def test_cli_png_equals_svgshade_render_with_the_shader(tmp_path, glr):
    files = _real_svgs()
    out = tmp_path / "out"
    assert main(["render", *map(str, files), "-o", str(out), "--width", "64"]) == 0
    for f in files:
        assert np.array_equal(np.asarray(Image.open(out / (f.stem + ".png"))), _want_png(f, 64, "shader"))
