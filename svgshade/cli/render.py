"""``svgshade render IN.svg... -o OUT``: rasterize SVG files (or folders of them) to PNGs.

Made for CI: many files per invocation share one GL context and its compiled shaders; a bad file
is reported in one line and skipped while the rest are rendered, and the exit code is 2 when any
failed. The render is forward only (``svgshade.raster.forward.render_uint8``), so this command
never imports torch.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from ..errors import InputError, SvgshadeError
from ._common import add_backend

NEEDS: tuple[str, ...] = ()
SVG_SUFFIXES = (".svg", ".svgz")


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "render", help="render SVG files to PNGs with svgshade's rasterizer",
        description="Render SVG files (or every *.svg / *.svgz of a folder) to PNGs with svgshade's "
                    "rasterizer. One input file with -o OUT.png writes that file; otherwise -o names a "
                    "folder that gets NAME.png per input. A file that cannot be rendered is reported "
                    "in one line and skipped; the exit code is then 2 (0 when every file was written).")
    p.add_argument("inputs", nargs="+", metavar="IN", help="SVG files and/or folders of SVG files")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="PNG file (one input file) or output folder (created if missing)")
    p.add_argument("--width", type=int, required=True, help="output width in pixels")
    p.add_argument("--height", type=int, default=None,
                   help="output height in pixels (default: from each SVG's aspect ratio)")
    p.add_argument("--background", default=None,
                   help="colour to composite over (name, #hex, rgb(...)); default transparent")
    p.add_argument("--resources", default=None, metavar="DIR",
                   help="folder <image> files may be read from (nothing outside it is read); "
                        "default: only data: URIs")
    add_backend(p)
    return p


def default_height(canvas_w: float, canvas_h: float, width: int) -> int:
    """Height that keeps the SVG's aspect ratio at ``width`` pixels."""
    if not (canvas_w > 0 and canvas_h > 0):
        return width
    return max(1, int(round(width * canvas_h / canvas_w)))


def collect_inputs(inputs: list[str]) -> tuple[list[Path], bool]:
    """The SVG files named or found (not recursively) in named folders, in order, and whether a
    folder was among them; InputError for a name that is neither."""
    files: list[Path] = []
    had_dir = False
    for name in inputs:
        p = Path(name)
        if p.is_dir():
            had_dir = True
            files.extend(sorted(q for q in p.iterdir() if q.suffix.lower() in SVG_SUFFIXES and q.is_file()))
        else:
            files.append(p)  # a missing file is reported (and skipped) with the others
    return files, had_dir


def output_paths(files: list[Path], out: Path, to_folder: bool) -> list[Path]:
    """Where each input's PNG goes: ``out`` itself for one file, else ``out/STEM.png``."""
    if not to_folder:
        return [out]
    return [out / (f.stem + ".png") for f in files]


def run(args: argparse.Namespace) -> int:
    if "numpy" not in sys.modules:
        # numpy's OpenBLAS starts a thread per core at import (~0.1 s of a 0.5 s one-file render
        # on 2 cores) and its worker spins; a forward render does no BLAS work worth a thread.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from ..raster.forward import background_rgba, render_uint8

    if args.width <= 0 or (args.height is not None and args.height <= 0):
        raise InputError("--width and --height must be positive")
    # RenderError (exit 2) before any file is read; parsed once, as float32 RGBA (exact again)
    args.bg = background_rgba(args.background)
    if args.resources is not None and not Path(args.resources).is_dir():
        raise InputError(f"--resources folder not found: {args.resources}")
    files, had_dir = collect_inputs(args.inputs)
    if not files:
        raise InputError("no SVG files found in " + ", ".join(args.inputs))
    out = Path(args.output)
    to_folder = (len(args.inputs) > 1 or had_dir or out.is_dir()
                 or args.output.endswith((os.sep, "/")))
    if to_folder and out.exists() and not out.is_dir():
        raise InputError(f"output {out} must be a folder for several inputs")
    written: dict[str, Path] = {}
    inputs = set().union(*(_identity(f) for f in files))
    failed = 0
    for src, dest in zip(files, output_paths(files, out, to_folder), strict=True):
        try:
            msg = _render_one(src, dest, inputs, written, args, render_uint8)
        except SvgshadeError as exc:
            failed += 1
            print(f"svgshade: error: {src}: {exc}", file=sys.stderr)
            continue
        print(msg)
    if len(files) > 1 or had_dir:
        print(f"rendered {len(files) - failed} of {len(files)} files to {out}"
              + (f"; {failed} failed" if failed else ""))
    return 2 if failed else 0


def _identity(p: Path) -> set[object]:
    """What makes two names the same file: the resolved path, and (dev, inode) if it exists."""
    keys: set[object] = {os.path.realpath(p)}
    try:
        st = os.stat(p)
        keys.add((st.st_dev, st.st_ino))
    except OSError:
        pass
    return keys


def _render_one(src: Path, dest: Path, inputs: set[object], written: dict[str, Path],
                args: argparse.Namespace, render_uint8) -> str:
    from ..fileio import atomic_write_png
    from ..svg import load_svg

    if not src.is_file():
        raise InputError("input SVG not found")
    if _identity(dest) & inputs:
        raise InputError(f"output {dest} would overwrite an input")
    key = os.path.realpath(dest)
    if key in written:
        raise InputError(f"output {dest} was already written for {written[key]}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the Scene lists them; printed below, one line each
        scene = load_svg(src, resources=args.resources, tensors=False)
    for w in scene.warnings:
        print(f"svgshade: warning: {src}: {w}", file=sys.stderr)
    height = args.height or default_height(scene.canvas.width, scene.canvas.height, args.width)
    img = render_uint8(scene, args.width, height, background=args.bg, backend=args.backend)
    try:
        atomic_write_png(dest, img)
    except OSError as exc:
        raise InputError(f"cannot write {dest}: {exc.strerror or exc}") from exc
    written[key] = src
    return f"wrote {dest} ({args.width}x{height}, {len(scene.paths)} paths)"
