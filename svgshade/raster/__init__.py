"""The rasterizer: pack (Scene → buffers), the numpy twin of the shader stages, and ``render``.

Stages (``docs/architecture.md``): :func:`tessellate`, :func:`binning`, :func:`fine`,
:func:`backward`; the shader backend is ``svgshade.raster.gl.GLRasterizer``. The numbers both
share are in ``svgshade.raster.contract``; ``svgshade.raster.stages`` pairs every shader with its
numpy twin.
"""

from __future__ import annotations

from .backward import backward
from .binning import binning
from .fine import fine
from .pack import pack, viewbox_transform
from .tessellate import tessellate

__all__ = ["backward", "binning", "fine", "pack", "tessellate", "viewbox_transform"]

