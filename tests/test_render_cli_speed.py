"""What makes ``svgshade render`` fast must not change what it draws.

The speed itself is measured by ``tools/bench_render_cli.py`` (never in a timed test); these check
the structure that speed rests on: a forward-only render loads no backward, torch or Pillow
module; many files in one invocation (one GL context, its programs and its pooled buffers
reused) write the very bytes that one file per invocation writes; the PNG writer is lossless.
"""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from svgshade.cli import main
from svgshade.fileio import encode_png

REPO = Path(__file__).resolve().parents[1]
FILL_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="40" height="30" viewBox="0 0 40 30">'
            '<rect x="2" y="2" width="20" height="10" fill="#ff000080"/>'
            '<circle cx="30" cy="15" r="9" fill="navy"/>'
            '<path d="M2 28 C 10 14 20 34 38 20 Z" fill="rgb(0, 160, 80)" fill-rule="evenodd"/></svg>')


def test_forward_render_loads_no_backward_torch_or_pillow(tmp_path):
    """A fills-only file through the shader backend: only what the forward needs is imported
    (torch ~2 s, the backward modules and Pillow were loaded by every render before)."""
    src = tmp_path / "a.svg"
    src.write_text(FILL_SVG)
    out = tmp_path / "a.png"
    banned = ("torch", "PIL", "pathops", "svgshade.raster.backward", "svgshade.raster.gl_backward",
              "svgshade.raster.render", "svgshade.raster.fine", "svgshade.raster.binning",
              "svgshade.raster.tessellate", "ctypes.util")  # ctypes.util: glcontext's factory
    code = ("import sys; from svgshade.cli import main; "
            f"rc = main(['render', {str(src)!r}, '-o', {str(out)!r}, '--width', '40']); "
            f"bad = sorted(m for m in sys.modules if m.startswith({banned!r})); "
            "print('imported:', *bad); sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         cwd=REPO)
    if run.returncode != 0 and "OpenGL 4.3" in run.stderr:  # pragma: no cover - machines without EGL
        pytest.skip("no OpenGL 4.3 context")
    assert run.returncode == 0, run.stderr
    last = run.stdout.splitlines()[-1]
    assert last == "imported:", f"a forward render {last}"
    assert out.is_file()


def test_raster_names_stay_functions_whatever_is_imported_first():
    """``svgshade.raster.backward`` & co. are imported lazily; the package keeps each name the
    function (as when it imported them eagerly), even after the submodule of that name loads."""
    code = ("import svgshade.raster.backward, svgshade.raster.pack, svgshade.raster.fine; "
            "import svgshade.raster as r; from svgshade.raster import backward, tessellate; "
            "from svgshade.raster.stages import STAGES; "
            "assert all(callable(f) and not isinstance(f, type(r)) for f in "
            "(backward, tessellate, r.pack, r.fine, r.binning, r.viewbox_transform)), 'a module'; "
            "assert backward.__module__ == 'svgshade.raster.backward'; "
            "assert [s.twin.__name__ for s in STAGES] == [s.name for s in STAGES]")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=REPO)
    assert run.returncode == 0, run.stderr


def _inputs(tmp_path: Path) -> list[Path]:
    """Files of different sizes (fills only: a stroke imports torch, ~10 s a process), so that a
    later file reuses grown buffers (without clearing a reused tile count, the exemplar differs
    in reverse order)."""
    files = sorted((REPO / "svgshade" / "data").glob("*.svg"))[:1]
    corpus = REPO.parent / "shared" / "data" / "corpus"
    for sub in ("twemoji", "noto"):
        files += sorted((corpus / sub).glob("*.svg"))[5:6]
    small = tmp_path / "zz_small.svg"
    small.write_text(FILL_SVG)
    return [*files, small]


def test_many_files_in_one_invocation_equal_one_file_per_invocation(tmp_path, glr):
    files = _inputs(tmp_path)
    bad = tmp_path / "bad.svg"
    bad.write_text("<svg")  # a failure in the middle must leave nothing behind for the next file
    assert main(["render", *map(str, files[:2]), str(bad), *map(str, files[2:]), "-o",
                 str(tmp_path / "fwd"), "--width", "96"]) == 2
    assert main(["render", *map(str, reversed(files)), "-o", str(tmp_path / "rev"), "--width", "96"]) == 0
    for f in files:
        name = f.stem + ".png"
        code = (f"import sys; from svgshade.cli import main; sys.exit(main(['render', {str(f)!r}, "
                f"'-o', {str(tmp_path / 'one' / name)!r}, '--width', '96']))")
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                             cwd=REPO)
        assert run.returncode == 0, run.stderr
        alone = (tmp_path / "one" / name).read_bytes()
        assert (tmp_path / "fwd" / name).read_bytes() == alone, f"{name}: differs in a folder run"
        assert (tmp_path / "rev" / name).read_bytes() == alone, f"{name}: differs in reverse order"
    assert not (tmp_path / "fwd" / "bad.png").exists()


@pytest.mark.parametrize("shape", [(5, 7), (5, 7, 1), (5, 7, 2), (6, 3, 3), (4, 9, 4), (1, 1, 4),
                                   (300, 2, 3)])
def test_encode_png_reads_back_exactly(shape):
    rng = np.random.default_rng(sum(shape))
    a = rng.integers(0, 256, shape, dtype=np.uint8)
    im = Image.open(io.BytesIO(encode_png(a)))
    assert im.mode == ("L", "LA", "RGB", "RGBA")[(1 if len(shape) == 2 else shape[2]) - 1]
    assert np.array_equal(np.asarray(im).reshape(a.shape), a)


def test_encode_png_takes_views_and_refuses_what_png_cannot_hold():
    a = np.arange(6 * 8 * 4, dtype=np.uint8).reshape(6, 8, 4)[::2, ::3]  # not contiguous
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(encode_png(a)))), a)
    for bad in (np.zeros((2, 2), np.float32), np.zeros((2, 2, 5), np.uint8), np.zeros((0, 3, 3), np.uint8),
                np.zeros(4, np.uint8)):
        with pytest.raises(ValueError):
            encode_png(bad)


LAYERED_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="30" height="30">'
               '<g opacity="0.6"><rect width="20" height="20" fill="#f00"/>'
               '<circle cx="18" cy="18" r="10" fill="#00f8"/></g>'
               '<rect x="4" y="22" width="22" height="6" fill="lime" fill-opacity="0.3"/></svg>')


@pytest.mark.parametrize("background", [None, "white", "#336699", "#c80a0a80", (0.2, 0.4, 0.7, 0.0)])
@pytest.mark.parametrize("backend", ["shader", "reference"])
def test_render_uint8_is_to_uint8_of_render_array(background, backend, glr):
    """The CLI's fused un-premultiply and rounding equals the float path bit for bit, layers
    (group opacity: the compositor) and translucent or transparent backgrounds included."""
    from svgshade.raster.forward import background_rgba, render_array, render_uint8, to_uint8
    from svgshade.svg import load_svg

    bg = background_rgba(background)
    opaque = bg is not None and float(bg[3]) >= 1.0
    corpus = REPO.parent / "shared" / "data" / "corpus" / "twemoji"
    for src in [FILL_SVG, LAYERED_SVG, *sorted(corpus.glob("*.svg"))[:: 131][:3]]:
        scene = load_svg(src, tensors=False)
        want = to_uint8(render_array(scene, 48, 40, background=background, backend=backend), opaque)
        got = render_uint8(scene, 48, 40, background=background, backend=backend)
        assert got.dtype == np.uint8 and got.shape == want.shape and np.array_equal(got, want), str(src)[-30:]


def test_path_tokenizer_fast_path_equals_the_scan():
    """``shapes._tokenize`` takes one regex pass for data without a stray character; its tokens
    (and the error for data with one) must be those of the one-match-at-a-time scan."""
    import random

    from svgshade.svg import shapes

    rng = random.Random(7)
    alphabet = [*"MmLlCcZzHhVvAaQqSsTt0123456789.-+eE ,\n\t", "é", "٣", "²", "#", "(", "1e", ".5",
                "1.", "..", "e-", "+.", "\u00a0", "\u2003"]
    cases = ["M 0 0 L 1.5.5-3e2,4E+1 .5 z", "m10-20c1 2 3 4 5 6s7 8 9 10", "M 1 1 L 2 2 . 3", "M1e 2",
             *("".join(rng.choice(alphabet) for _ in range(rng.randint(0, 14))) for _ in range(20000))]
    for d in cases:
        assert shapes._tokenize(d) == shapes._scan(d), repr(d)
    assert shapes._tokenize("M 1 1 L 2 2 . 3")[1] is not None  # the stray "." is still an error


def test_forward_only_fine_draws_what_the_fused_forward_draws(glr):
    """``for_backward=False`` (the CLI's renders) leaves out fine's Z_OUT writes, not a bit of the
    image: same pixels as the forward an optimizer's backward follows."""
    from svgshade.raster.forward import _pack_for_forward
    from svgshade.svg import load_svg

    corpus = REPO.parent / "shared" / "data" / "corpus" / "twemoji"
    for src in [FILL_SVG, LAYERED_SVG, *sorted(corpus.glob("*.svg"))[:: 97][:4]]:
        scene = load_svg(src, tensors=False)
        pk = _pack_for_forward(scene, 64, 56, defer=False)
        args = [pk[k] for k in ("cubics", "seg_flags", "seg_item", "items", "item_color", "item_width",
                                "paints")]
        full, f1 = glr.forward(*args, 64, 56)
        fwd, f2 = glr.forward(*args, 64, 56, for_backward=False)
        assert f1.z_ready and not f2.z_ready, str(src)[-30:]
        assert full.tobytes() == fwd.tobytes(), str(src)[-30:]


def test_render_context_errors_and_the_collector_stay_as_they_were(tmp_path):
    """The context made through glcontext's EGL backend directly: a device choice that fails
    still exits 2 with one line naming the devices (no traceback, no file); and an in-process
    caller gets its collector back as it was (enabled, nothing frozen)."""
    src = tmp_path / "a.svg"
    src.write_text(FILL_SVG)
    out = tmp_path / "a.png"
    cmd = [sys.executable, "-m", "svgshade", "render", str(src), "-o", str(out), "--width", "40"]
    env = dict(__import__("os").environ, SVGSHADE_EGL_DEVICE="no-such-gpu")
    bad = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO, env=env)
    if "OpenGL 4.3" in bad.stderr and "no-such-gpu" not in bad.stderr:  # pragma: no cover
        pytest.skip("no OpenGL 4.3 context")
    if "lists no devices" in bad.stderr:  # pragma: no cover - no EGL_EXT_device_enumeration
        pytest.skip("EGL lists no devices here")
    assert bad.returncode == 2 and "matches no EGL device" in bad.stderr, bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not out.exists(), bad.stderr
    code = ("import gc, sys; from svgshade.cli import main; "
            f"rc = main(['render', {str(src)!r}, '-o', {str(out)!r}, '--width', '40']); "
            "print(gc.isenabled(), gc.get_freeze_count()); sys.exit(rc)")
    ok = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.splitlines()[-1] == "True 0" and out.is_file()
