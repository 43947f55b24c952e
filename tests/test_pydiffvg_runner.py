"""The runner, batched rendering (drop-in and svgshade.render_batch) and EGL device selection."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import svgshade
from svgshade import RenderError
from svgshade import pydiffvg as pd
from svgshade.raster import batch as raster_batch
from svgshade.raster import egl_device
from svgshade.scene import Canvas, Scene
from svgshade.scene import Path as SPath

REPO = Path(__file__).resolve().parents[1]


def test_nothing_named_pydiffvg_is_installed():
    assert importlib.util.find_spec("pydiffvg") is None


def test_runner_binds_pydiffvg_and_passes_argv(tmp_path):
    script = tmp_path / "client.py"
    script.write_text(
        "import sys, pydiffvg, diffvg\n"
        "import helper\n"
        "same = diffvg.FilterType.box == pydiffvg.FilterType.box\n"
        "print(pydiffvg.__name__, sys.argv[1:], __name__, same, helper.X)\n"
    )
    (tmp_path / "helper.py").write_text("import pydiffvg\nX = pydiffvg.Circle.__module__\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run(
        [sys.executable, "-m", "svgshade.pydiffvg", str(script), "--a", "1"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "svgshade.pydiffvg ['--a', '1'] __main__ True svgshade.pydiffvg.shape"
    bad = subprocess.run(
        [sys.executable, "-m", "svgshade.pydiffvg", str(tmp_path / "missing.py")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "no such script" in bad.stderr and "Traceback" not in bad.stderr


def _scene(seed: int, size: int, spill: float) -> Scene:
    g = torch.Generator().manual_seed(seed)
    paths = []
    for _ in range(5):
        lo, hi = -spill, size + spill
        pts = (torch.rand(12, 2, generator=g) * (hi - lo) + lo).requires_grad_(True)
        fill = torch.rand(4, generator=g).clamp(0.3, 1).requires_grad_(True)
        paths.append(SPath(pts, [4], [True], fill=fill))
    return Scene(Canvas(size, size, (0, 0, size, size)), paths)


@pytest.mark.usefixtures("glr", "one_thread")
@pytest.mark.parametrize(("spill", "passes"), [(-8, 1), (20, 3)])
def test_render_batch_equals_single_renders_with_gradients(monkeypatch, spill, passes):
    """Inside their canvases: one pass, side by side; spilling out: one by one."""
    scenes = [_scene(s, 48, spill) for s in range(3)]
    calls = []
    real = raster_batch.raster
    monkeypatch.setattr(raster_batch, "raster", lambda *a, **k: calls.append(1) or real(*a, **k))
    target = torch.rand(3, 48, 48, 4, generator=torch.Generator().manual_seed(9))
    out = svgshade.render_batch(scenes, 48, 48)
    assert len(calls) == passes
    monkeypatch.undo()
    assert out.shape == (3, 48, 48, 4)
    ((out - target) ** 2).sum().backward()
    batched = [[p.points.grad.clone() for p in s.paths] for s in scenes]
    for b, s in enumerate(scenes):
        for p in s.paths:
            p.points.grad = None
        one = svgshade.render(s, 48, 48)
        np.testing.assert_allclose(out[b].detach().numpy(), one.detach().numpy(), atol=1e-4)  # float32 shift
        ((one - target[b]) ** 2).sum().backward()
        for gb, p in zip(batched[b], s.paths, strict=True):
            np.testing.assert_allclose(gb.numpy(), p.points.grad.numpy(), rtol=1e-3, atol=1e-3)


@pytest.mark.usefixtures("glr", "one_thread")
def test_pydiffvg_render_batch_matches_apply():
    args = []
    for k in range(3):
        c = pd.Circle(torch.tensor(8.0 + 3 * k), torch.tensor([20.0 + 5 * k, 24.0]))
        grp = pd.ShapeGroup(torch.tensor([0]), torch.tensor([0.2 * k, 0.5, 0.9, 0.6 + 0.2 * k]))
        args.append(pd.RenderFunction.serialize_scene(48, 48, [c], [grp]))
    out = pd.render_batch(48, 48, args)
    assert out.shape == (3, 48, 48, 4)
    for b, a in enumerate(args):
        np.testing.assert_allclose(
            out[b].numpy(), pd.RenderFunction.apply(48, 48, 2, 2, 0, None, *a).numpy(), atol=1e-4
        )  # float32: side by side, x is offset by a tile column


def test_egl_device_choice():
    devs = [
        egl_device.EglDevice(0, "llvmpipe", "Mesa", "", True, ("EGL_MESA_device_software",)),
        egl_device.EglDevice(1, "NVIDIA H100", "NVIDIA", "/dev/dri/renderD129", False, ()),
    ]
    assert egl_device.choose(devs, None) == 1  # hardware first
    assert egl_device.choose(devs, "0") == 0
    assert egl_device.choose(devs, "llvm") == 0
    assert egl_device.choose(devs, "renderD129") == 1
    with pytest.raises(RenderError, match="0: llvmpipe"):
        egl_device.choose(devs, "7")
    with pytest.raises(RenderError, match="matches no EGL device"):
        egl_device.choose(devs, "amd")
    assert egl_device.choose([], None) is None
    assert egl_device.choose(devs[:1], "auto") == 0  # software only: it is the one


def test_egl_devices_lists_this_machines_devices_and_the_context_uses_the_choice():
    devs = egl_device.devices()
    if not devs:
        pytest.skip("EGL lists no devices here (no EGL_EXT_device_enumeration)")
    assert [d.index for d in devs] == list(range(len(devs)))
    assert egl_device.context_kwargs()["device_index"] in range(len(devs))
    # in a subprocess: a second context made here would steal this process's current GL context
    code = "from svgshade.raster import gl; print(gl.context().info['GL_RENDERER'])"
    env = dict(os.environ, PYTHONPATH=str(REPO), SVGSHADE_EGL_DEVICE=str(len(devs) - 1))
    ok = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ok.stdout.strip(), ok.stderr
    env["SVGSHADE_EGL_DEVICE"] = "no-such-gpu"
    bad = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "matches no EGL device" in bad.stderr and "0: " in bad.stderr
