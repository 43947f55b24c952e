"""``python -m svgshade`` ends with ``os._exit`` after the command (no interpreter teardown): the
exit code, stdout, stderr, the written files and the atexit handlers must be what the ordinary
exit (``SVGSHADE_FULL_EXIT=1``) gives."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "svgshade" / "data"
# an atexit handler registered before the command must still run (multiprocessing's and
# logging's are registered the same way); the command's own prints are block-buffered in a pipe
RUN = ("import atexit, runpy, sys\n"
       "atexit.register(lambda: print('atexit ran'))\n"
       "sys.argv = ['svgshade'] + sys.argv[1:]\n"
       "runpy.run_module('svgshade', run_name='__main__')\n")


def _run(args: list[str], full: bool) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "SVGSHADE_FULL_EXIT": "1" if full else "0", "PYTHONUNBUFFERED": ""}
    return subprocess.run([sys.executable, "-c", RUN, *args], capture_output=True, text=True, env=env,
                          timeout=300)


def test_a_command_ends_as_with_the_ordinary_exit(tmp_path: Path) -> None:
    from PIL import Image

    runs = {}
    for full in (True, False):
        out = tmp_path / f"out{int(full)}.png"
        ok = _run(["render", str(DATA / "exemplar.svg"), "-o", str(out), "--width", "64", "--backend",
                   "reference"], full)
        bad = _run(["render", str(tmp_path / "missing.svg"), "-o", str(tmp_path / "x.png"), "--width",
                    "64"], full)
        with Image.open(out) as im:  # the whole file was written and closed
            im.load()
            assert im.size == (64, 64)
        runs[full] = [(p.returncode, p.stdout.replace(out.name, "OUT"), p.stderr) for p in (ok, bad)]
    assert runs[False] == runs[True]
    (ok_rc, ok_out, _), (bad_rc, bad_out, bad_err) = runs[False]
    assert ok_rc == 0 and ok_out.rstrip().endswith("atexit ran")
    assert bad_rc == 2 and bad_out.strip().endswith("atexit ran") and "missing.svg" in bad_err
    assert not (tmp_path / "x.png").exists()
