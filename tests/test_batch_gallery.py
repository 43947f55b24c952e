"""OUTDIR/index.html in headless Chromium: the page opens from the file system, every image in it
loads (checked in the browser, not by reading the HTML), and a screenshot shows the rows."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import svgshade
from svgshade.batch import run_batch

DATA = Path(svgshade.__file__).parent / "data"
BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
CHECK = """<script>window.addEventListener('load', () => { for (const im of document.images)
  im.setAttribute('data-loaded', im.complete && im.naturalWidth > 0 ? 'yes' : 'no'); });</script>"""


def _chromium(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                           "--virtual-time-budget=10000", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(BROWSER is None, reason="no chromium (apt-get install chromium)")
def test_gallery_in_headless_chromium(tmp_path: Path, glr, one_thread) -> None:
    from PIL import Image

    inp = tmp_path / "in"
    inp.mkdir()
    (inp / "ex.svg").write_bytes((DATA / "exemplar.svg").read_bytes())
    img = svgshade.render(svgshade.load_svg(DATA / "target.svg"), 48, 48, background="white")
    Image.fromarray((img[..., :3].detach().numpy() * 255 + 0.5).astype(np.uint8)).save(inp / "t.png")
    (inp / "bad.png").write_bytes(b"not an image")
    m = tmp_path / "jobs.csv"
    m.write_text("id,exemplar,target,iterations,size\n"
                 "cat,in/ex.svg,in/t.png,1,32\nbroken,in/ex.svg,in/bad.png,1,32\nodd,in/ex.svg,in/t.png,1,2\n")
    out = tmp_path / "out"
    run_batch(m, out, workers=0, progress=False)
    page = (out / "index.html").read_text()
    srcs = re.findall(r'<img src="([^"]+)"', page)
    # exemplar, target, result of the finished job; exemplar and target of the failed one
    assert sorted(srcs) == sorted(["_gallery/cat.exemplar.svg", "_gallery/cat.target.png", "cat/result.svg",
                                   "_gallery/broken.exemplar.svg"])  # its target is unreadable
    assert "cannot read target image" in page and "size must be between" in page

    # every image loads in the browser, from file:// (no server)
    probe = out / "_probe.html"
    probe.write_text(page.replace("</body>", CHECK + "</body>"))
    dom = _chromium("--dump-dom", probe.as_uri())
    assert dom.returncode == 0, dom.stderr[-2000:]
    states = re.findall(r'data-loaded="(yes|no)"', dom.stdout)
    assert states == ["yes"] * 4, dom.stdout[-3000:]

    shot = tmp_path / "shot.png"
    res = _chromium(f"--screenshot={shot}", "--window-size=1100,700", (out / "index.html").as_uri())
    assert res.returncode == 0 and shot.is_file(), res.stderr[-2000:]
    with Image.open(shot) as im:
        px = np.asarray(im.convert("RGB")).astype(int)
    assert px.shape[:2] == (700, 1100)
    # the exemplar's colours are on the page (the images were drawn, not only laid out)
    ex = svgshade.load_svg(DATA / "exemplar.svg")
    fills = [np.round(p.fill.detach().numpy()[:3] * 255).astype(int) for p in ex.paths if p.fill is not None]
    found = [np.any(np.abs(px - c).max(axis=-1) <= 6) for c in fills]
    assert sum(found) >= max(1, len(fills) - 1), (fills, found)
