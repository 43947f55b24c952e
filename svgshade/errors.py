"""Exceptions svgshade raises on purpose; the CLI prints them in one line and exits 2."""

from __future__ import annotations


class SvgshadeError(Exception):
    """Base of every error svgshade raises for bad input or a missing resource."""


class SvgParseError(SvgshadeError):
    """The SVG is malformed, unsafe (entities, external references) or has bad path data."""


class RenderError(SvgshadeError):
    """The rasterizer cannot run: no OpenGL 4.3 context, a shader that fails to compile, bad sizes."""


class LoopBudgetError(RenderError):
    """A canvas tile is too dense for llvmpipe's loop cap: the render falls back to the numpy twin."""


class ModelNotFoundError(SvgshadeError):
    """Model weights a stage needs are not in the place the user named."""


class InputError(SvgshadeError):
    """Bad input to a pipeline stage: unreadable image, output equal to an input, bad options."""
