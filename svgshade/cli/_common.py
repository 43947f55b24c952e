"""What the subcommands share: the optional-package check, input checks and loaders."""

from __future__ import annotations

import argparse
import importlib.util
import os
from pathlib import Path
from typing import Any

from ..backends import DEFAULT, RENDER_BACKENDS
from ..errors import InputError, SvgParseError, SvgshadeError

MODELS_EXTRA = ("diffusers", "transformers", "safetensors")  # pip install 'svgshade[models]'


class MissingPackageError(SvgshadeError):
    """An optional package a subcommand needs is not installed."""


def require(command: str, modules: tuple[str, ...]) -> None:
    """MissingPackageError naming what to install when one of ``modules`` cannot be imported."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        extra = " (pip install 'svgshade[models]')" if set(missing) <= set(MODELS_EXTRA) else ""
        raise MissingPackageError(f"svgshade {command} needs {', '.join(missing)}: install it{extra}")


def add_backend(p: argparse.ArgumentParser, text: str | None = None) -> None:
    p.add_argument("--backend", choices=RENDER_BACKENDS, default=DEFAULT,
                   help=text or "GLSL compute shaders (default) or the numpy reference twin")


def load_scene(path: str | os.PathLike[str], what: str) -> Any:
    """A Scene from an SVG file; InputError when it is missing, SvgParseError when malformed."""
    from ..svg import load_svg

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} SVG not found: {p}")
    return load_svg(p)


def load_exemplar(path: str | os.PathLike[str]) -> Any:
    """The exemplar Scene; InputError when missing, SvgParseError when not a usable SVG."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"exemplar {p} does not exist")
    if not p.is_file():
        raise InputError(f"exemplar {p} is not a file")
    with open(p, "rb") as fh:
        head = fh.read(512).lstrip(b"\xef\xbb\xbf \t\r\n")
    if not head.startswith(b"<"):
        raise SvgParseError(f"exemplar {p} is not an SVG file")
    from ..svg import load_svg

    scene = load_svg(p)
    if not scene.paths:
        raise SvgParseError(f"exemplar {p} has no shapes to customize")
    return scene


def same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)
