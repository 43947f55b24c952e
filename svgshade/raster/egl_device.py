"""EGL device enumeration: which GPU the headless OpenGL context is made on.

Why: on a machine with a GPU, EGL's default display may be Mesa's software rasterizer (or the
first of several GPUs). ``eglQueryDevicesEXT`` lists every device (GPUs and llvmpipe alike) and
glcontext's EGL backend accepts a ``device_index`` into that list. The choice:

* ``SVGSHADE_EGL_DEVICE`` unset or ``auto``: the first hardware device (one whose extensions
  lack ``EGL_MESA_device_software``), else device 0;
* an integer: that index of :func:`devices` (an index past the list is a RenderError naming
  the devices);
* any other text: the first device whose name, vendor or DRM file contains it (case-insensitive),
  e.g. ``nvidia``, ``renderD129``, ``llvmpipe``.

Enumeration goes through ctypes on ``libEGL.so.1``; where it is missing or has no device
extension, :func:`devices` is empty and the context is created as before (EGL's default).
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from typing import Any

from ..errors import RenderError

ENV = "SVGSHADE_EGL_DEVICE"
_EGL_EXTENSIONS = 0x3055
_EGL_VENDOR = 0x3053
_EGL_DRM_DEVICE_FILE_EXT = 0x3233
_EGL_DRM_RENDER_NODE_FILE_EXT = 0x3377
_EGL_RENDERER_EXT = 0x335F


@dataclass(frozen=True)
class EglDevice:
    index: int
    name: str  # EGL_RENDERER_EXT where the driver gives it, else the DRM file, else "device N"
    vendor: str
    drm_file: str
    software: bool
    extensions: tuple[str, ...]


def _lib() -> Any | None:
    try:
        return ctypes.CDLL("libEGL.so.1")
    except OSError:
        pass
    from ctypes.util import find_library  # only now: it imports subprocess (~10 ms of a render)

    name = find_library("EGL")
    if name:
        try:
            return ctypes.CDLL(name)
        except OSError:
            pass
    return None


def devices() -> list[EglDevice]:
    """Every EGL device, in ``eglQueryDevicesEXT`` order (the order glcontext's ``device_index`` uses)."""
    egl = _lib()
    if egl is None:
        return []
    get_proc = egl.eglGetProcAddress
    get_proc.restype = ctypes.c_void_p
    get_proc.argtypes = [ctypes.c_char_p]
    q_addr = get_proc(b"eglQueryDevicesEXT")
    s_addr = get_proc(b"eglQueryDeviceStringEXT")
    if not q_addr or not s_addr:
        return []
    query = ctypes.CFUNCTYPE(
        ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)
    )(q_addr)
    string = ctypes.CFUNCTYPE(ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int)(s_addr)
    n = ctypes.c_int(0)
    if not query(0, None, ctypes.byref(n)) or n.value <= 0:
        return []
    arr = (ctypes.c_void_p * n.value)()
    if not query(n.value, arr, ctypes.byref(n)):
        return []
    out = []
    for i in range(n.value):

        def s(key: int, dev: Any = arr[i]) -> str:
            v = string(dev, key)
            return v.decode("utf-8", "replace") if v else ""

        ext = tuple(s(_EGL_EXTENSIONS).split())
        drm = s(_EGL_DRM_RENDER_NODE_FILE_EXT) if "EGL_EXT_device_drm_render_node" in ext else ""
        if not drm and "EGL_EXT_device_drm" in ext:
            drm = s(_EGL_DRM_DEVICE_FILE_EXT)
        query_name = "EGL_EXT_device_query_name" in ext
        name = (s(_EGL_RENDERER_EXT) if query_name else "") or drm or f"device {i}"
        vendor = s(_EGL_VENDOR) if query_name else ""
        out.append(EglDevice(i, name, vendor, drm, "EGL_MESA_device_software" in ext, ext))
    return out


def choose(devs: list[EglDevice], setting: str | None) -> int | None:
    """The device index for ``setting`` (the environment variable's value), or None for EGL's default."""
    setting = (setting or "").strip()
    if not devs:
        if setting and setting.lower() != "auto":
            raise RenderError(f"{ENV}={setting!r}, but EGL lists no devices (no EGL_EXT_device_enumeration)")
        return None
    listing = "; ".join(f"{d.index}: {d.name}{' (software)' if d.software else ''}" for d in devs)
    if not setting or setting.lower() == "auto":
        for d in devs:
            if not d.software:
                return d.index
        return devs[0].index
    if setting.lstrip("-").isdigit():
        k = int(setting)
        if not 0 <= k < len(devs):
            raise RenderError(f"{ENV}={setting} is not a device index; EGL lists {listing}")
        return k
    low = setting.lower()
    for d in devs:
        if low in d.name.lower() or low in d.vendor.lower() or (d.drm_file and low in d.drm_file.lower()):
            return d.index
    raise RenderError(f"{ENV}={setting!r} matches no EGL device; EGL lists {listing}")


def context_kwargs() -> dict[str, int]:
    """Keyword arguments for ``moderngl.create_standalone_context(backend="egl", ...)``."""
    k = choose(devices(), os.environ.get(ENV))
    return {} if k is None else {"device_index": k}
