"""The rasterizer: pack (Scene → buffers), the numpy twin of the shader stages, and ``render``.

Stages (``docs/architecture.md``): :func:`tessellate`, :func:`binning`, :func:`fine`,
:func:`backward`; the shader backend is ``svgshade.raster.gl.GLRasterizer``. The numbers both
share are in ``svgshade.raster.contract``; ``svgshade.raster.stages`` pairs every shader with its
numpy twin.

The stage functions are imported on first use: ``svgshade render`` (forward, shader backend)
needs none of the twins, and the backward ones not at all (``tests/test_render_cli.py``).
Each name is a function of the submodule of the same name (``svgshade.raster.pack`` the
attribute is ``pack.pack``), as it was when this file imported them eagerly: the import system
sets a submodule as an attribute of its package when it loads it, so this package's module
class keeps those five names bound to their functions.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

_FUNCTIONS = {"backward": "backward", "binning": "binning", "fine": "fine", "pack": "pack",
              "tessellate": "tessellate", "viewbox_transform": "pack"}


class _RasterPackage(types.ModuleType):
    def __getattr__(self, name: str) -> Any:
        if name in _FUNCTIONS:
            fn = getattr(importlib.import_module(f"{__name__}.{_FUNCTIONS[name]}"), name)
            types.ModuleType.__setattr__(self, name, fn)
            return fn
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _FUNCTIONS and isinstance(value, types.ModuleType):
            return  # the import system binding submodule ``name``: the name stays the function
        types.ModuleType.__setattr__(self, name, value)


sys.modules[__name__].__class__ = _RasterPackage

__all__ = ["backward", "binning", "fine", "pack", "tessellate", "viewbox_transform"]
