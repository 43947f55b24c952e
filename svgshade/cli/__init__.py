"""The `svgshade` command line: one subcommand per pipeline stage.

One module per subcommand, registered in ``COMMANDS`` below. Each module has
``register(subparsers)`` (its arguments), ``run(args)`` and ``NEEDS`` (the optional packages it
cannot run without). Modules import only argparse-level names, so every
subcommand shows in ``--help`` whatever is installed; one whose packages are missing says what to
install when run. Every :class:`SvgshadeError` becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import SvgshadeError
from . import batch, customize, finetune, metrics, render, sample
from ._common import require

COMMANDS = (render, customize, metrics, finetune, sample, batch)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="svgshade", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for mod in COMMANDS:
        mod.register(sub).set_defaults(func=mod.run, needs=mod.NEEDS)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        require(args.command, args.needs)
        return int(args.func(args) or 0)
    except SvgshadeError as exc:
        print(f"svgshade: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("svgshade: interrupted", file=sys.stderr)
        return 130


__all__ = ["COMMANDS", "build_parser", "main"]
