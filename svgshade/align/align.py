"""``align``: the exemplar's paths moved onto the customized image, plus traced new paths.

Pipeline (paper, stage 2): exemplar segments from the ID pass; flat components of the image;
descriptors for both; dual-softmax matching; per matched path, coherent point drift of the
path's convex hull onto the target region's convex hull (the best of CPD, a bounding-box
similarity and a plain centroid shift by overlap with the region is kept); unmatched components
traced; layer order from occlusion. Each phase has its own module and reads a :class:`Frame`
and hands a :class:`Draft` on; this one only runs them in order.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from ..errors import InputError
from ..images import working_size
from ..scene import Scene
from .accept import accept
from .components import find_components
from .descriptor_match import describe, match_rest
from .features import Features
from .follow import follow_containers, keep_hidden, recall_strays
from .frame import Draft, Frame
from .keep import keep_in_place
from .layers import item_colours, layer_order
from .new_paths import trace_unclaimed
from .options import AlignOptions
from .register import register_matches
from .render_match import match_by_rendering
from .report import AlignReport
from .residual import match_residuals, split_leftovers
from .segments import exemplar_segments

__all__ = ["AlignOptions", "align"]


@contextmanager
def _timed(timings: dict[str, float], key: str) -> Iterator[None]:
    t = time.perf_counter()
    yield
    timings[key] = time.perf_counter() - t


def align(exemplar: Scene, image: np.ndarray, *, features: str | Features = "weightfree",
          dino_model: str | None = None, dino_stride: int | None = None,
          options: AlignOptions | None = None, **overrides: object) -> tuple[Scene, AlignReport]:
    """Initial customized Scene for ``image`` (H, W, 3 or 4) from the ``exemplar`` Scene.

    ``overrides`` set options by their flat names (size, backend, temperature, min_fit, ...;
    see :meth:`AlignOptions.with_flat`).
    """
    if not isinstance(exemplar, Scene):
        raise InputError(f"exemplar must be a Scene, got {type(exemplar).__name__}")
    exemplar = exemplar.flatten_layers()  # alignment reorders and adds paths: a flat list
    opt = (options if options is not None else AlignOptions()).with_flat(**overrides)
    opt.validate()
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    w, h = working_size(exemplar, opt.size, floor=8)  # segmentation needs a few pixels across
    with _timed(timings, "components"):
        comps = find_components(image, w, h, opt.components)
    with _timed(timings, "segments"):
        segs = exemplar_segments(exemplar, w, h, opt.backend)
    frame = Frame.build(exemplar, opt, comps, segs)
    with _timed(timings, "features"):
        feats, pdesc, cdesc = describe(frame, features, dino_model, dino_stride)

    draft = Draft.empty(frame.n_paths, comps.n)
    keep_in_place(frame, draft)
    with _timed(timings, "matching"):
        match_rest(frame, draft, pdesc, cdesc)
        frame, draft = match_residuals(frame, draft, feats, pdesc)
        comps = frame.comps
    claimed = {p: list(cs) for p, cs in draft.regions.items() if cs}
    with _timed(timings, "registration"):
        moves = register_matches(frame, draft)
        if opt.register.render_match:
            moves = match_by_rendering(frame, draft, moves)
        accept(frame, draft, moves)
        recall_strays(frame, draft)
        follow_containers(frame, draft)
        keep_hidden(frame, draft)
    with _timed(timings, "tracing"):
        frame = split_leftovers(frame, draft)
        comps = frame.comps
        trace_unclaimed(frame, draft)
    with _timed(timings, "layers"):
        sources = [it.source for it in draft.items]
        colours = item_colours([it.path for it in draft.items], sources, frame.seg_lab, frame.segs.ids)
        order, dropped = layer_order([it.mask for it in draft.items], [it.owners for it in draft.items],
                                     comps.labels, sources, colours=colours, img_lab=frame.img_lab,
                                     delta_e=opt.layers.order_delta_e)
    out = Scene(canvas=copy.deepcopy(exemplar.canvas), paths=[draft.items[i].path for i in order],
                warnings=list(exemplar.warnings))
    timings["total"] = time.perf_counter() - t_start
    rep = _report(frame, draft, out, getattr(feats, "name", str(features)), dropped, timings)
    rep.claimed = claimed
    return out, rep


def _report(frame: Frame, draft: Draft, out: Scene, features: str, dropped: int,
            timings: dict[str, float]) -> AlignReport:
    """What was matched, moved, traced and left out (and why), with the pictures' arrays."""
    segs, comps, n_paths = frame.segs, frame.comps, frame.n_paths
    warnings: list[str] = []
    if n_paths == 0:
        warnings.append("exemplar has no paths: every image region is traced")
    elif not segs.filled:
        warnings.append("exemplar paths draw nothing (no fill, no stroke): every region is traced")
    matches = [it.match for it in draft.items if it.match is not None]
    matched = {m.path_index for m in matches}

    def left_out(i: int) -> str:
        if i in draft.why:
            return draft.why[i]
        if i not in segs.filled:
            return "draws nothing"
        return f"{int(frame.vis[i])} visible px < min_visible" if not frame.valid[i] else "no match"

    return AlignReport(
        size=(frame.width, frame.height), features=features, temperature=frame.opt.match.temperature,
        threshold=frame.opt.match.threshold, backend=segs.backend, matches=matches, traced=draft.traced,
        unmatched_paths=[i for i in range(n_paths) if i not in matched], n_components=comps.n,
        left_out={i: left_out(i) for i in range(n_paths) if i not in matched},
        order=[p.id or "" for p in out.paths], cycles_broken=dropped, timings=timings, warnings=warnings,
        agree_in_place=draft.agree_in_place, exemplar_image=segs.image, exemplar_ids=segs.ids,
        image=comps.image, labels=comps.labels, probability=draft.prob, pieces=dict(draft.pieces))
