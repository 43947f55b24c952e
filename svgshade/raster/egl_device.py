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

:func:`warm_up` runs ``eglInitialize`` of the chosen device's display on a thread, for a caller
(``svgshade render``) that has other work to do before its first render.
"""

from __future__ import annotations

import ctypes
import os
import threading
from dataclasses import dataclass
from typing import Any

from ..errors import RenderError

ENV = "SVGSHADE_EGL_DEVICE"
_EGL_EXTENSIONS = 0x3055
_EGL_VENDOR = 0x3053
_EGL_DRM_DEVICE_FILE_EXT = 0x3233
_EGL_DRM_RENDER_NODE_FILE_EXT = 0x3377
_EGL_RENDERER_EXT = 0x335F
_EGL_PLATFORM_DEVICE_EXT = 0x313F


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


def _query(egl: Any) -> tuple[Any, list[int]]:
    """``eglGetProcAddress`` and the EGLDeviceEXT handles, in ``eglQueryDevicesEXT`` order."""
    get_proc = egl.eglGetProcAddress
    get_proc.restype = ctypes.c_void_p
    get_proc.argtypes = [ctypes.c_char_p]
    q_addr = get_proc(b"eglQueryDevicesEXT")
    if not q_addr or not get_proc(b"eglQueryDeviceStringEXT"):
        return get_proc, []
    query = ctypes.CFUNCTYPE(
        ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)
    )(q_addr)
    n = ctypes.c_int(0)
    if not query(0, None, ctypes.byref(n)) or n.value <= 0:
        return get_proc, []
    arr = (ctypes.c_void_p * n.value)()
    if not query(n.value, arr, ctypes.byref(n)):
        return get_proc, []
    return get_proc, list(arr[: n.value])


_devices: list[EglDevice] | None = None  # the process's list (devices do not come and go)


def devices() -> list[EglDevice]:
    """Every EGL device, in ``eglQueryDevicesEXT`` order (the order glcontext's ``device_index`` uses)."""
    global _devices
    if _devices is None:
        _devices = _enumerate()
    return _devices


def _enumerate() -> list[EglDevice]:
    egl = _lib()
    if egl is None:
        return []
    get_proc, handles = _query(egl)
    if not handles:
        return []
    string = ctypes.CFUNCTYPE(ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int)(
        get_proc(b"eglQueryDeviceStringEXT"))
    out = []
    for i, handle in enumerate(handles):

        def s(key: int, dev: Any = handle) -> str:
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


_warm: threading.Thread | None = None


def warm_up() -> None:
    """Start initializing the display the context will be made on, on a thread; returns at once.

    Why: ``eglInitialize`` is where Mesa loads its driver and LLVM (~40 ms of a one-file
    ``svgshade render`` on llvmpipe). Made through ctypes, the call runs without the GIL, so it
    overlaps the numpy import and the SVG parse. glcontext then gets the same display, already
    initialized (EGL returns one handle per platform and device), for the device that
    :func:`context_kwargs` names. Nothing is reported here: any failure is met again, and
    reported, when the context is made. :func:`wait_warm_up` joins the thread.
    """
    global _warm
    if _warm is None:
        _warm = threading.Thread(target=_initialize_display, name="svgshade-egl-init", daemon=True)
        _warm.start()


def wait_warm_up() -> None:
    """Wait for :func:`warm_up`'s thread (before the context is made, and before exiting, so that
    no thread is inside the driver while the process tears it down)."""
    if _warm is not None:
        _warm.join()


def _initialize_display() -> None:
    try:
        k = choose(devices(), os.environ.get(ENV))
        egl = _lib()
        if k is None or egl is None:
            return  # glcontext makes EGL's default display; nothing to do ahead
        get_proc, handles = _query(egl)
        addr = get_proc(b"eglGetPlatformDisplayEXT")
        if not addr or k >= len(handles):
            return
        platform_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p,
                                            ctypes.c_void_p)(addr)
        display = platform_display(_EGL_PLATFORM_DEVICE_EXT, handles[k], None)
        if display:
            init = egl.eglInitialize
            init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            init(display, None, None)
    except Exception:  # noqa: BLE001 - reported by the context's own creation instead
        pass
