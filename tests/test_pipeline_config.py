"""CustomizeConfig: flat options (the CLI's names, CSV strings) land on the right stage field, bad
ones are one-line InputErrors; the stage configs it hands out are the ones customize used to build."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from svgshade.align.align import AlignOptions
from svgshade.backends import AUTO, check_backend
from svgshade.config import CustomizeConfig, set_align_option
from svgshade.errors import InputError, RenderError
from svgshade.fileio import atomic_write, atomic_write_bytes
from svgshade.images import load_image, working_size
from svgshade.optimize.optimizer import OptimizeConfig
from svgshade.scene import Canvas, Scene


def test_flat_string_options_reach_every_stage() -> None:
    cfg = CustomizeConfig.from_options({
        "iterations": "20", "--size": "64", "backend": "reference", "checkpoint-every": "5",
        "lambda": "0.1,0.3",
        "procrustes": "sum", "no-resume": "true", "quiet": "yes", "reclaim": "1", "snapshots": "4",
        "optimize.lr_points": "2", "align.min_fit": "0.5", "align.refine": "3", "align.calibrate": "false",
        "reclaim.min_iou": "0.4", "reclaim.iterations": "50", "concept.steps": "7", "sd_model": "/sd",
        "dino_model": None, "clip_model": " ",  # not given, an empty CSV cell: the defaults stay
    })
    assert (cfg.iterations, cfg.size, cfg.backend, cfg.checkpoint_every, cfg.snapshot_every) == \
        (20, 64, "reference", 5, 4)
    assert cfg.resume is False and cfg.progress is False and cfg.dino_model is None
    o = cfg.optimize
    assert (o.lambda_start, o.lambda_end, o.procrustes_reduction, o.lr_points) == (0.1, 0.3, "sum", 2.0)
    a = cfg.align
    assert (a.flat("min_fit"), a.flat("refine"), a.calibrate) == (0.5, 3, False)
    assert isinstance(a.flat("refine"), int)
    r = cfg.reclaim
    assert (r.enabled, r.min_iou, r.iterations, r.size) == (True, 0.4, 50, None)
    assert cfg.concept.steps == 7 and cfg.concept.sd_model == Path("/sd")
    # typed values (argparse's) give the same config as strings (a CSV manifest's)
    typed = CustomizeConfig.from_options({"iterations": 20, "optimize.lr_points": 2, "align.min_fit": 0.5})
    assert typed.iterations == 20 and typed.optimize.lr_points == 2.0 and typed.align.flat("min_fit") == 0.5
    assert CustomizeConfig.from_options({}) == CustomizeConfig()


@pytest.mark.parametrize("options, message", [
    ({"iteratons": 3}, "unknown customize option 'iteratons'"),
    ({"optimize.lr_pionts": 1}, "unknown optimize option 'lr_pionts'"),
    ({"reclaim.min_iuo": 0.5}, "unknown reclaim option 'min_iuo'"),
    ({"align.min_fitt": 0.5}, "unknown alignment option 'min_fitt'"),
    ({"align.components": 1}, "unknown alignment option 'components'"),
    ({"iterations": "many"}, "option 'iterations' takes an integer, got 'many'"),
    ({"iterations": 2.5}, "takes an integer"),
    ({"iterations": True}, "takes an integer"),
    ({"optimize.lr_points": "nan"}, "takes a finite number"),
    ({"lambda": "0.1"}, "takes START,END"),
    ({"gif": "maybe"}, "takes true or false"),
    ({"backend": "vulkan"}, "unknown backend 'vulkan'"),
    ({"features": "clip"}, "weightfree or dino"),
    ({"optimize.size": 64}, "takes size from the run's 'size' option"),
    ({"align.backend": "shader"}, "takes backend from the run's 'backend' option"),
])
def test_bad_options_are_one_line_input_errors(options: dict, message: str) -> None:
    with pytest.raises(InputError) as exc:
        CustomizeConfig.from_options(options)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_stage_configs_are_what_customize_built_before() -> None:
    cfg = CustomizeConfig.from_options({"iterations": 30, "size": 96, "backend": "reference", "seed": 3,
                                        "optimize.lr_points": 2.0, "procrustes": "sum"})
    weights = {"pyramid": 1.0}
    # customize's old composition: OptimizeConfig(shared settings) then the optimize_options dict
    old = dataclasses.replace(
        OptimizeConfig(iterations=30, size=96, loss=weights, backend="reference", seed=3, checkpoint_every=25,
                       snapshot_every=0, gif=False, progress=True),
        lr_points=2.0, procrustes_reduction="sum")
    assert cfg.optimize_config(weights, checkpoints=True) == old
    assert cfg.optimize_config(weights, checkpoints=False).checkpoint_every == 0
    # the alignment gets the run's size and backend, on a copy
    a = cfg.align_options()
    assert (a.size, a.backend) == (96, "reference") and (cfg.align.size, cfg.align.backend) == (224, "auto")
    assert dataclasses.replace(a, size=224, backend="auto") == AlignOptions()
    # the resume key's settings do not depend on output knobs (progress, checkpoints)
    quiet = CustomizeConfig.from_options({"quiet": True, "checkpoint_every": 3}, base=cfg)
    assert quiet.resume_settings(weights, initial=False) == cfg.resume_settings(weights, initial=False)
    assert cfg.progress is True  # from_options copied its base


def test_set_align_option_refuses_unknown_names() -> None:
    opts = AlignOptions()
    set_align_option(opts, "threshold", "0.25")
    assert opts.flat("threshold") == 0.25
    with pytest.raises(InputError, match="unknown alignment option"):
        set_align_option(opts, "__class__", 1)


def test_one_backend_vocabulary() -> None:
    assert check_backend("shader") == "shader" and check_backend("auto", also=(AUTO,)) == "auto"
    with pytest.raises(InputError, match=r"unknown backend 'auto' \(use 'shader' or 'reference'\)"):
        check_backend("auto")
    with pytest.raises(RenderError, match="unknown backend None"):
        check_backend(None, error=RenderError)


def test_working_size_floors() -> None:
    thin = Scene(canvas=Canvas(width=100, height=2, view_box=(0, 0, 100, 2)), paths=[])
    tall = Scene(canvas=Canvas(width=30, height=70, view_box=(0, 0, 30, 70)), paths=[])
    assert working_size(thin, 224) == (224, 4)  # 224 * 2 / 100 = 4.48
    assert working_size(thin, 224, floor=8) == (224, 8)  # the alignment's floor
    assert working_size(tall, 224) == working_size(tall, 224, floor=8) == (96, 224)
    bad = Scene(canvas=Canvas(width=1, height=1, view_box=(0, 0, 0, 10)), paths=[])
    with pytest.raises(InputError, match="viewBox"):
        working_size(bad, 64)


def test_atomic_writer_leaves_no_half_file(tmp_path: Path) -> None:
    dest = tmp_path / "out.bin"
    atomic_write_bytes(dest, b"old")

    def fail(tmp: str) -> None:
        Path(tmp).write_bytes(b"half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(dest, fail)
    assert dest.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_one_image_loader(tmp_path: Path) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (5, 6, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "a.png")
    exact = load_image(tmp_path / "a.png", exact=True)
    assert exact.dtype == np.uint8 and exact.shape == (5, 6, 4)
    assert np.array_equal(exact[..., :3], rgb) and (exact[..., 3] == 255).all()
    assert np.array_equal(load_image(tmp_path / "a.png"), exact.astype(np.float32) / 255.0)
    (tmp_path / "b.png").write_text("not an image")
    with pytest.raises(InputError, match="cannot read target image"):
        load_image(tmp_path / "b.png")
