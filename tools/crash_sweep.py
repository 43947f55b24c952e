"""Load and render every SVG under a folder, and report crashes, hangs and refusals.

Usage: python tools/crash_sweep.py DIR [--size 64] [--timeout 60] [--start N] [--stop N]

Why: issue 15 asks for no crash and no hang on files nobody tuned the loader for. Debian's
``openclipart-svg`` (8,121 files under /usr/share/openclipart/svg) is such a corpus. A crash is
any exception that is not an ``SvgshadeError``; a hang is a file that takes over ``--timeout``
seconds (SIGALRM, so Unix only); a refusal is an ``SvgshadeError``. Prints each crash and hang
as it happens, then the totals and the most common refusals; exits 1 on any crash or hang.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
import traceback
import warnings
from collections import Counter
from pathlib import Path

import svgshade
from svgshade.raster.forward import render_array


class _Hang(Exception):
    pass


def _alarm(*_: object) -> None:
    raise _Hang


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--size", type=int, default=64, help="render width in px")
    ap.add_argument("--timeout", type=int, default=60, help="seconds per file before it is a hang")
    ap.add_argument("--start", type=int, default=0, help="first file (sorted order)")
    ap.add_argument("--stop", type=int, default=None, help="one past the last file")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    signal.signal(signal.SIGALRM, _alarm)
    files = sorted(args.dir.rglob("*.svg"))[args.start:args.stop]
    warm = '<svg xmlns="http://www.w3.org/2000/svg" width="4" height="4"><rect width="2" height="2"/></svg>'
    render_array(svgshade.load_svg(warm), 4, 4)  # the GL context and shaders, outside the alarm
    ok, crashes, hangs, refused = 0, 0, 0, Counter()
    t0 = time.time()
    for f in files:
        signal.alarm(args.timeout)
        try:
            scene = svgshade.load_svg(f.read_bytes())
            w = args.size
            h = max(1, min(8 * w, round(w * scene.canvas.height / max(scene.canvas.width, 1e-9))))
            render_array(scene, w, h)
            ok += 1
        except _Hang:
            hangs += 1
            print(f"HANG   {f}", flush=True)
        except svgshade.SvgshadeError as exc:
            refused[f"{type(exc).__name__}: {str(exc)[:70]}"] += 1
        except Exception as exc:  # noqa: BLE001 - a crash is what this tool reports
            crashes += 1
            where = traceback.extract_tb(exc.__traceback__)[-1]
            print(f"CRASH  {f}: {type(exc).__name__}: {str(exc)[:150]} "
                  f"({Path(where.filename).name}:{where.lineno})", flush=True)
        finally:
            signal.alarm(0)
    print(f"{len(files)} files in {time.time() - t0:.0f} s: {ok} drawn, {crashes} crashed, {hangs} hung, "
          f"{sum(refused.values())} refused")
    for msg, n in refused.most_common(20):
        print(f"  refused {n}x  {msg}")
    return 1 if crashes or hangs else 0


if __name__ == "__main__":
    sys.exit(main())
