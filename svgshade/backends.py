"""The rasterizer backends' names, checked in one place.

``shader`` is the GLSL compute-shader rasterizer, ``reference`` its numpy twin. ``auto`` (where a
caller allows it) means the shader when an OpenGL 4.3 context opens, else the reference. The
alignment's exemplar ID pass also takes ``polygon`` (a polygon fill, no rasterizer).
"""

from __future__ import annotations

from .errors import InputError, SvgshadeError

SHADER = "shader"
REFERENCE = "reference"
AUTO = "auto"
POLYGON = "polygon"
RENDER_BACKENDS = (SHADER, REFERENCE)  # what ``svgshade.render`` and the optimizer take
DEFAULT = SHADER


def check_backend(name: object, *, also: tuple[str, ...] = (),
                  error: type[SvgshadeError] = InputError) -> str:
    """``name`` when it is a render backend (or one of ``also``, e.g. ``(AUTO,)``); else ``error``
    with the names to choose from, in one line."""
    allowed = RENDER_BACKENDS + tuple(also)
    if not isinstance(name, str) or name not in allowed:
        raise error(f"unknown backend {name!r} (use {' or '.join(repr(a) for a in allowed)})")
    return name


def candidates(name: str) -> tuple[str, ...]:
    """The render backends to try in order for ``name`` (``auto``: shader, then reference)."""
    return RENDER_BACKENDS if name == AUTO else (check_backend(name, also=(POLYGON,)),)
