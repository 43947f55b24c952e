"""``python -m svgshade.pydiffvg SCRIPT [ARGS...]``: run a pydiffvg script unmodified on svgshade.

``import pydiffvg`` inside the script (and anything it imports) gets ``svgshade.pydiffvg``; the
script runs as ``__main__`` with ``sys.argv = [SCRIPT, *ARGS]`` and its folder first on
``sys.path``, like ``python SCRIPT``.
"""

from __future__ import annotations

import importlib.util
import os
import runpy
import sys


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(
            "usage: python -m svgshade.pydiffvg SCRIPT [ARGS...]\n"
            "runs SCRIPT with `import pydiffvg` bound to svgshade.pydiffvg",
            file=sys.stderr,
        )
        return 0 if argv else 2
    script = argv[0]
    if not os.path.isfile(script):
        print(f"svgshade.pydiffvg: no such script: {script}", file=sys.stderr)
        return 2
    from svgshade import pydiffvg

    sys.modules["pydiffvg"] = pydiffvg
    if importlib.util.find_spec("diffvg") is None:
        from svgshade.pydiffvg import _diffvg_shim

        sys.modules["diffvg"] = _diffvg_shim
    sys.argv = [script, *argv[1:]]
    sys.path.insert(0, os.path.dirname(os.path.abspath(script)))
    runpy.run_path(script, run_name="__main__")
    return 0


if __name__ == "__main__":
    sys.exit(main())
