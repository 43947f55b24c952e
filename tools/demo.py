"""The README's demo: render a real SVG to PNG, then customize an exemplar towards a target image.

Uses ../shared/data when it is there, else the small pair the package ships in svgshade/data.
Prints where every output went.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import svgshade
from svgshade.cli import main as cli

SHIPPED = Path(svgshade.__file__).parent / "data"


def _pair(data: Path) -> tuple[Path, Path]:
    ex, tg = data / "twemoji" / "1f642.svg", data / "twemoji" / "1f607.svg"
    if ex.is_file() and tg.is_file():
        return ex, tg
    return SHIPPED / "exemplar.svg", SHIPPED / "target.svg"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data"))
    ap.add_argument("--out", type=Path, default=Path("out"))
    ap.add_argument("--iterations", type=int, default=200)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    exemplar, target_svg = _pair(args.data)

    png = args.out / "exemplar.png"
    rc = cli(["render", str(exemplar), "-o", str(png), "--width", "512", "--background", "white"])
    if rc:
        return rc
    print(f"rendered {exemplar} -> {png.resolve()}")

    target_png = args.out / "target.png"
    rc = cli(["render", str(target_svg), "-o", str(target_png), "--width", "224", "--background", "white"])
    if rc:
        return rc
    work = args.out / "customize"
    result = args.out / "result.svg"
    rc = cli(["customize", str(exemplar), "--target", str(target_png), "-o", str(result),
              "--work", str(work), "--iterations", str(args.iterations)])
    if rc:
        return rc
    print(f"customized {exemplar.name} towards {target_png} -> {result.resolve()}")
    print(f"contact sheet, report and intermediate files in {work.resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
