"""The `svgshade` command line: one subcommand per pipeline stage.

Each area registers its own subcommands through a ``register(subparsers)`` function; this module
only dispatches and turns every :class:`SvgshadeError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import SvgshadeError

# Modules that define ``register(subparsers)``; a module that is missing is skipped.
_COMMAND_MODULES = (
    "svgshade.raster.cli",
    "svgshade.pipeline_cli",
    "svgshade.metrics_cli",
    "svgshade.concept.cli",
    "svgshade.batch.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="svgshade", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        mod.register(sub)
    return parser




def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SvgshadeError as exc:
        print(f"svgshade: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("svgshade: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
