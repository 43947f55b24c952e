"""pydiffvg's device switches: which torch device rendered images are returned on.

svgshade renders on its OpenGL context whatever the device; these only decide where the output
tensor lives (inputs on any device are copied to the CPU differentiably, so gradients return on
the device of each input tensor).
"""

from __future__ import annotations

import torch

_use_gpu: bool = torch.cuda.is_available()
_device: torch.device = torch.device("cuda") if _use_gpu else torch.device("cpu")


def set_use_gpu(v: bool) -> None:
    global _use_gpu, _device
    _use_gpu = bool(v)
    if not _use_gpu:
        _device = torch.device("cpu")
    elif _device.type != "cuda":
        _device = torch.device("cuda")


def get_use_gpu() -> bool:
    return _use_gpu


def set_device(d: torch.device | str) -> None:
    global _use_gpu, _device
    _device = torch.device(d)
    _use_gpu = _device.type == "cuda"


def get_device() -> torch.device:
    return _device
