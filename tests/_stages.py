"""The stage tests' shared case: one scene through pack, tessellate and binning (the numpy twins).

Used by test_raster_stages.py (every shader stage against its twin) and
test_raster_coverage_mode.py (fine's mode 2 and the five-channel backward), so both check the
stages on the same geometry.
"""

from __future__ import annotations

import numpy as np
import torch
from _raster_scenes import fill_path, poly_points, random_scene, rect_path, scene

from svgshade.raster import pack, stroke_expand
from svgshade.raster.binning import binning
from svgshade.raster.tessellate import tessellate
from svgshade.scene import Gradient, GradientStop, Path, Scene, Stroke

W, H = 72, 61  # not a multiple of the tile size


def packed_arrays(sc: Scene, w: int, h: int) -> dict[str, np.ndarray]:
    """``pack``'s buffers as the stages take them: float32 and int32 numpy arrays."""
    out = {}
    for k, v in pack(sc, w, h).items():
        v = v.detach().cpu()
        out[k] = v.numpy().astype(np.float32) if v.dtype.is_floating_point else v.numpy().astype(np.int32)
    return out


def stage_scene() -> Scene:
    """Fills (nonzero, evenodd, off the left edge so backdrops matter), open strokes with each cap,
    one gradient paint, and crispEdges (aliased) items, a fill and a stroke."""
    sc = random_scene(2, 8, 72, strokes=True, dtype=torch.float32)
    sc.paths.append(rect_path(-10.0, 20.0, 50.0, 30.0, (0.2, 0.7, 0.3, 0.8)))
    sc.paths.append(fill_path(poly_points([(5, 5), (60, 12), (20, 60), (50, 50)], dtype=torch.float32),
                              (0.9, 0.2, 0.4, 0.6), rule="evenodd"))
    radial = Gradient("radial", (36.0, 30.0, 25.0, 30.0, 26.0),
                      [GradientStop(0.0, (1.0, 0.9, 0.1, 1.0)), GradientStop(1.0, (0.1, 0.2, 0.8, 0.7))])
    sc.paths.append(fill_path(poly_points([(20, 15), (55, 20), (45, 50)], dtype=torch.float32),
                              (1.0, 1.0, 1.0, 0.9), fill_paint=radial))
    for k, cap in enumerate(("butt", "round", "square")):  # open: capped ends
        y = 12.0 + 17 * k
        pts = torch.tensor([[6, y], [20, y - 9], [34, y + 9], [62, y]], dtype=torch.float32)
        sc.paths.append(Path(points=pts, segments=[1], closed=[False], fill=None, stroke=Stroke(
            color=torch.tensor([0.2, 0.4, 0.9, 0.8]), width=torch.tensor(2.0 + 2 * k), linecap=cap),
            attrs={"shape-rendering": "crispEdges"} if k == 1 else {}))
    # shape-rendering="crispEdges": an aliased fill (ITEM_ALIASED), through fine and backward
    sc.paths.append(fill_path(poly_points([(38.3, 28.6), (70.2, 36.1), (57.7, 58.4)], dtype=torch.float32),
                              (0.3, 0.8, 0.6, 0.7), attrs={"shape-rendering": "crispEdges"}))
    return sc


def stage_case(strokes: str) -> dict:
    """:func:`stage_scene` packed (``d``), tessellated (``t``) and binned (``b``) by the twins at
    W x H, with a seeded upstream gradient ``g`` [H, W, 4]. ``strokes``: "ramp" (the stages'
    distance-ramp stroke items) or "exact" (expanded to outlines, STRAIGHT lines)."""
    sc = scene(stage_scene().paths, W, H)
    if strokes == "ramp":
        with stroke_expand.ramp_strokes():
            d = packed_arrays(sc, W, H)
    else:
        d = packed_arrays(sc, W, H)
    t = tessellate(d["cubics"], d["seg_flags"], W, H)
    b = binning(t["lines"], t["line_seg"], t["line_flags"], d["seg_item"], d["items"], d["item_width"], W, H)
    g = np.random.default_rng(7).normal(size=(H, W, 4)).astype(np.float32)
    return {"d": d, "t": t, "b": b, "w": W, "h": H, "g": g, "mode": strokes}


def layered_stages(sc: Scene, size: int) -> tuple[dict, dict, dict]:
    """(packed, tessellated, binned) of a layered scene as the blend stack takes it: its layers
    flattened into markers (``layer_items.flatten``), on a size x size canvas."""
    from svgshade.raster import forward
    from svgshade.raster.layer_items import flatten

    flat = flatten(sc)
    assert flat is not None
    pk = forward._pack_for_forward(flat[0], size, size, markers=flat[1])
    tess = tessellate(pk["cubics"], pk["seg_flags"], size, size)
    b = binning(tess["lines"], tess["line_seg"], tess["line_flags"], pk["seg_item"], pk["items"],
                pk["item_width"], size, size)
    return pk, tess, b
