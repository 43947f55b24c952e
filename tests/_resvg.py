"""Re-export of :mod:`svgshade.evaluation.resvg` for the tests that still import ``_resvg``."""

from svgshade.evaluation.resvg import pixel_size, premultiplied, resvg_at, resvg_over_white

__all__ = ["pixel_size", "premultiplied", "resvg_at", "resvg_over_white"]
