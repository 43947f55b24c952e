"""Residual repair: parts the alignment missed become traced paths, found where the render still
differs from the image after part of the optimization.

A part the segmentation drops (a pale part on a coloured face taken for background, a region
merged with its neighbour) or a match that failed leaves no path for its region; the optimizer
then paints over it with the neighbours' colours (a whole face repainted paler). After some
iterations every region that paths can explain is close to the image, so what still differs
beyond the noise level is a region nothing stands for. :func:`repair` finds those regions in
the Lab difference of render and image and traces each into a new path, at the layer slot just
above the paths that show wrongly there. :func:`repair_run` drives it from ``customize``: it
optimizes ``at`` of the iterations, repairs the initial Scene, and runs the optimization from
the repaired Scene (or, where nothing was added, continues the first run from its checkpoint, so
that a pair needing no repair costs one render and this analysis, not a second run). It is
bounded: ``rounds`` (1 by default) repairs per customization, at most ``max_paths`` paths each.

The threshold is the residual's own noise level: median + ``noise_k`` robust standard
deviations (1.4826 MAD) of the Delta E over the figure, never below a just-noticeable
difference. A region counts only if it survives an opening (so edge slivers of a fit still
converging do not), keeps ``min_area`` of the image, is not background in the image (a path
too large is the optimizer's to shrink, not a part to add), is not most of what one path shows
(a colour still converging), and no path of its colour borders it (a path that only has to move
or grow is the optimizer's too).

What lies under a path (the background, or the path beneath it) showing deep inside it, a
heart's crack that splits one shape in two, is not the optimizer's: a closed path cannot be
carved into a crack by moving its points, and a path beneath cannot rise above it. Such a region,
whose pixels lie deeper inside what the paths draw than twice its own thickness (a path only too
large leaves a band along its rim, as deep as it is thick), is cut out of the path on top by a
boolean difference of outlines (skia-pathops), and the optimization restarts from the cut Scene
as it does for an added path.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import cv2
import numpy as np
import torch

from ..align.trace import chains_to_path, trace_mask
from ..fileio import atomic_write_bytes
from ..foreground import border_pixels
from ..geometry import path_mask, pixel_affine
from ..images import prepare_target, to_rgb, working_size
from ..lab import fill_lab, to_lab
from ..scene import Path, Scene


@dataclass
class RepairConfig:
    """``customize``'s repair step (``CustomizeConfig.repair``): on by default (measured on all 78
    pairs of pairs.tsv, docs/repair.md); ``enabled=False`` turns it off, the rest are
    :func:`repair`'s knobs."""

    enabled: bool = True
    rounds: int = 1  # repairs per customization (each one costs at most ``at`` of a run)
    at: float = 0.3  # share of the iterations optimized before the residual is read
    noise_k: float = 6.0  # threshold: median + noise_k * 1.4826 MAD of the figure's Delta E
    floor: float = 2.3  # ... and never below a just-noticeable difference (Delta E)
    open_px: int = 2  # opening radius: slivers along edges narrower than ~2r+1 px are not parts
    min_area: float = 0.002  # share of the image a region keeps after the opening
    max_paths: int = 6  # new paths per repair, largest residual first
    explain_delta_e: float = 10.0  # a path this close to the region's colour ...
    explain_share: float = 0.3  # ... on this share of its rim explains it (it moves or grows)
    bg_delta_e: float = 1.0  # a region this close to the image's background is a path to shrink
    recolor_share: float = 0.5  # a region this share of one path's visible pixels is its colour
    max_cuts: int = 3  # regions showing what lies under a path cut out of it, per repair (0: off)
    cut_depth: float = 6.0  # px: such a region is cut when its median depth inside the drawn
    # area is at least this and twice its own largest inscribed radius (a rim band is as deep as thick)
    cut_max_share: float = 0.5  # a path the region would take more of than this is not cut
    trace_tolerance: float = 0.5  # px, as the alignment's tracer


REPAIR_OPTIONS = tuple(f.name for f in dataclasses.fields(RepairConfig) if f.name != "enabled")


def _options(options: RepairConfig | dict[str, Any] | None) -> RepairConfig:
    if isinstance(options, RepairConfig):
        return options
    unknown = set(options or {}) - set(REPAIR_OPTIONS)
    if unknown:
        raise ValueError(f"unknown repair options {sorted(unknown)}: {', '.join(REPAIR_OPTIONS)}")
    return dataclasses.replace(RepairConfig(), **(options or {}))


def _hw3(image: np.ndarray | torch.Tensor) -> np.ndarray:
    """[H, W, 3] float32 RGB from [H, W, 3] or [1, 3, H, W]."""
    a = image.detach().cpu().numpy() if isinstance(image, torch.Tensor) else np.asarray(image)
    if a.ndim == 4:
        a = a[0].transpose(1, 2, 0)
    return np.ascontiguousarray(np.clip(a[..., :3], 0, 1), dtype=np.float32)


def noise_threshold(d: np.ndarray, floor: float, k: float, rounds: int = 3) -> float:
    """median + k robust standard deviations (1.4826 MAD) of the residual ``d``, at least
    ``floor``; recomputed without what lies above it, so that a missing part covering a fifth of
    the figure does not count as noise itself."""
    x = np.asarray(d, np.float64).ravel()
    thr = float("inf")
    for _ in range(rounds):
        if x.size == 0:
            break
        med = float(np.median(x))
        thr = max(float(floor), med + k * 1.4826 * float(np.median(np.abs(x - med))))
        x = x[x <= thr]
    return thr if np.isfinite(thr) else float(floor)


def edge_tolerant_residual(lab_t: np.ndarray, ref: np.ndarray, r: int) -> np.ndarray:
    """Delta E of the image from the render, or from a blend of two render colours ``r`` px to
    either side (four directions), whichever is smaller: a soft or slightly shifted edge (the
    image blurred, the fit not yet converged) is explained as a blend; a missing part, with the
    same wrong colour on both sides, is not."""
    d = np.linalg.norm(lab_t - ref, axis=-1)
    if r <= 0:
        return d
    h, w = d.shape
    pad = np.pad(ref, ((r, r), (r, r), (0, 0)), mode="edge")
    for dy, dx in ((0, r), (r, 0), (r, r), (r, -r)):
        a = pad[r + dy:r + dy + h, r + dx:r + dx + w]
        b = pad[r - dy:r - dy + h, r - dx:r - dx + w]
        ab = b - a
        t = np.clip(((lab_t - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-9), 0, 1)
        d = np.minimum(d, np.linalg.norm(lab_t - (a + t[..., None] * ab), axis=-1))
    return d


def _disk(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _hex(rgb: np.ndarray) -> str:
    return "#" + "".join(f"{int(round(float(c) * 255)):02x}" for c in np.clip(rgb, 0, 1))


def repair(scene: Scene, render: np.ndarray | torch.Tensor, target: np.ndarray | torch.Tensor,
           options: RepairConfig | dict[str, Any] | None = None,
           place: Scene | None = None) -> tuple[Scene, list[dict[str, Any]]]:
    """(``place`` or ``scene`` with new traced paths inserted, one report entry per new path).

    ``render`` and ``target`` are [H, W, 3] (or [1, 3, H, W]) RGB at the same working size,
    over the same background; ``scene`` is what ``render`` shows. ``place`` (same paths, same
    order, e.g. the initial Scene of the run that produced ``scene``) receives the new paths.
    """
    opt = _options(options)
    base = place if place is not None else scene
    if len(base.paths) != len(scene.paths):
        raise ValueError(f"place has {len(base.paths)} paths, the scene {len(scene.paths)}")
    ren, tgt = _hw3(render), _hw3(target)
    if ren.shape != tgt.shape:
        raise ValueError(f"render {ren.shape} and target {tgt.shape} differ in size")
    h, w = tgt.shape[:2]
    a = pixel_affine(scene, w, h)
    masks = [path_mask(p, w, h, a) for p in scene.paths]
    top, below = _stacked(masks, (h, w))  # the topmost path at each pixel, and the one under it
    lab_t = to_lab(cv2.medianBlur(tgt, 3))  # pixel noise out, edges kept
    lab_r = to_lab(ren)
    bg = np.median(border_pixels(lab_t), axis=0)
    # Where no path draws, the render shows the canvas background; the image's own background
    # colour (jittered, grey) is what the canvas stands for there, so compare with that.
    ref = np.where((top < 0)[..., None], bg, lab_r)
    d = edge_tolerant_residual(lab_t, ref, opt.open_px)
    figure = (top >= 0) | (np.linalg.norm(lab_t - bg, axis=-1) > opt.floor)
    thr = noise_threshold(d[figure], opt.floor, opt.noise_k)
    seed = cv2.morphologyEx((d > thr).astype(np.uint8), cv2.MORPH_OPEN, _disk(opt.open_px))
    n, cc = cv2.connectedComponents(seed, connectivity=8)
    min_px = max(8, int(round(opt.min_area * w * h)))
    cands = []
    holes: list[np.ndarray] = []
    d_under = None  # the residual against the path under the top one, edge-tolerant as ``d`` is
    if opt.max_cuts > 0 and masks:
        under = _under_lab(scene.paths, below, bg)
        # where the background or a gradient lies underneath: no better than the render (the
        # background has its own, stricter test above: a pale part is not a hole)
        under = np.where(np.isnan(under) | (below < 0)[..., None], ref, under)
        d_under = edge_tolerant_residual(lab_t, under, opt.open_px)
    for i in range(1, n):
        core = cc == i
        if core.sum() < min_px:
            continue
        colour = np.median(lab_t[core], axis=0)
        if np.linalg.norm(colour - bg) < opt.bg_delta_e:
            # the image shows background: a path reaches too far, the optimizer's to fix, unless
            # it is deep inside what the paths draw (a crack): cut out below
            holes.append(core)
            continue
        if d_under is not None and float(np.median(d_under[core])) <= thr:
            holes.append(core)  # the image shows what lies under the top path: a cut, if deep
            continue
        # the region as the image draws it: its colour, connected to the core, still differing
        near = (np.linalg.norm(lab_t - colour, axis=-1) < opt.explain_delta_e) & (d > 0.5 * thr)
        m_n, m_cc = cv2.connectedComponents((near | core).astype(np.uint8), connectivity=8)
        region = np.isin(m_cc, np.unique(m_cc[core]))
        shown = np.bincount(top[region & (top >= 0)], minlength=len(scene.paths))
        if shown.any() and shown.max() >= opt.recolor_share * (top == int(shown.argmax())).sum():
            continue  # most of what one path shows: its colour is still off, the optimizer's to fix
        rim = cv2.dilate(region.astype(np.uint8), _disk(1)).astype(bool) & ~region
        same = [k for k, p in enumerate(scene.paths)
                if (lab := fill_lab(p)) is not None and np.linalg.norm(lab - colour) < opt.explain_delta_e]
        if same and rim.any():
            mine = np.zeros((h, w), bool)
            for k in same:
                mine |= masks[k]
            share = float(cv2.dilate(mine.astype(np.uint8), _disk(1)).astype(bool)[rim].mean())
            if share >= opt.explain_share:
                continue  # a path of its colour borders it: it has to move or grow, not be added
        cands.append((float(d[region].sum()), region, core, colour))
    cands.sort(key=lambda c: -c[0])
    out = copy.copy(base.flatten_layers())  # paths are inserted: layer ranges would shift
    out.paths = list(out.paths)
    used = {p.id for p in base.paths if p.id}
    inv = np.linalg.inv(a)
    entries: list[dict[str, Any]] = []
    if holes and opt.max_cuts > 0:
        depth = _depth(top >= 0)  # a cheap first look, by where the probe draws: a rim band is shallow
        holes = [c for c in holes if float(np.median(depth[c])) >= opt.cut_depth]
        if holes:  # cut from the Scene the run restarts from, by where its paths draw
            base_masks = [path_mask(p, w, h, a) for p in out.paths] if place is not None else masks
            entries += _cut_holes(out, holes, base_masks, lab_t, bg, d, thr, inv, opt)
    inserted: list[int] = []  # slots (in ``scene``'s indices) taken so far, for the offset
    taken = np.zeros((h, w), np.uint8)
    for _energy, region, core, _colour in cands:
        if len(entries) >= opt.max_paths:
            break
        # the soft edge between a new part and its neighbour is a band of blended colour that
        # differs too: what is left of a region away from the parts already added must count
        if taken.any() and (core & ~cv2.dilate(taken, _disk(opt.open_px + 2)).astype(bool)).sum() < min_px:
            continue
        shown = top[region]
        shown = shown[shown >= 0]
        counts = np.bincount(shown, minlength=len(scene.paths)) if shown.size else np.zeros(0, int)
        wrong = [k for k in range(len(counts)) if counts[k] >= 0.1 * region.sum()]
        slot = max(wrong) + 1 if wrong else 0  # above what shows wrongly there
        mask = region.copy()
        holes = _enclosed(region)
        above = holes & (top >= slot)  # enclosed parts that paths above the new one draw
        mask |= above
        chains = trace_mask(mask, tol=opt.trace_tolerance)
        if not chains:
            continue
        k = 0
        while f"repair{k}" in used:
            k += 1
        pid = f"repair{k}"
        used.add(pid)
        rgb = np.median(tgt[core], axis=0)
        path = chains_to_path(chains, inv, np.array([*rgb, 1.0], np.float32), pid)
        path.attrs = {"data-source": "traced", "data-repair": "residual"}
        taken |= mask.astype(np.uint8)
        at = slot + sum(s <= slot for s in inserted)
        out.paths.insert(at, path)
        inserted.append(slot)
        entries.append({
            "path_id": pid, "slot": at, "fill": _hex(rgb), "area_px": int(mask.sum()),
            "above": scene.paths[slot - 1].id if slot > 0 else None,
            "delta_e": round(float(np.median(d[region])), 2), "threshold": round(thr, 2),
            "why": (f"render differs from the image by Delta E {np.median(d[region]):.1f} "
                    f"(noise threshold {thr:.1f}) over {int(region.sum())} px and no path of its "
                    f"colour borders it"),
        })
    return out, entries


def _cut_holes(out: Scene, holes: list[np.ndarray], masks: list[np.ndarray], lab_t: np.ndarray,
               bg: np.ndarray, d: np.ndarray, thr: float, inv: np.ndarray,
               opt: RepairConfig) -> list[dict[str, Any]]:
    """Cut the regions deep inside the drawn area where the image shows what lies under the top
    path out of that path (``out``'s, ``masks`` theirs), in place; one report entry per region
    cut. Each region is connected to a residual ``core`` (the probe's), within what ``out``
    draws: the part of a crack the probe had already carved is cut too."""
    top, below = _stacked(masks, lab_t.shape[:2])
    drawn = top >= 0
    depth = _depth(drawn)
    under = np.nan_to_num(_under_lab(out.paths, below, bg), nan=1e3)  # a gradient underneath matches nothing
    shows_under = (np.linalg.norm(lab_t - under, axis=-1) < opt.explain_delta_e) & drawn
    entries: list[dict[str, Any]] = []
    for core in sorted(holes, key=lambda c: -int(c.sum())):
        if len(entries) >= opt.max_cuts:
            break
        _, m_cc = cv2.connectedComponents((shows_under | (core & drawn)).astype(np.uint8), connectivity=8)
        seeds = np.unique(m_cc[core & drawn])
        region = np.isin(m_cc, seeds[seeds > 0])
        if not region.any():
            continue
        radius = float(_depth(region).max())
        if float(np.median(depth[region])) < max(opt.cut_depth, 2.0 * radius):
            continue  # as thick as it is deep: a band along the rim, a path too large to shrink
        grown = cv2.dilate(region.astype(np.uint8), _disk(1)).astype(bool)
        chains = trace_mask(grown, tol=opt.trace_tolerance)
        if not chains:
            continue
        hole = chains_to_path(chains, inv, np.zeros(4, np.float32))
        cut = []
        for k, m in enumerate(masks):
            over = int((m & region).sum())
            if (top[region] == k).sum() < 0.5 * region.sum() or over > opt.cut_max_share * m.sum():
                continue  # only the path on top there is cut: what lies under it is what shows
            p = out.paths[k]
            if p.stroke is not None or (p.fill is None and p.fill_paint is None):
                continue
            new = difference(p, hole)
            if new is not None:
                out.paths[k] = new
                cut.append(p.id or f"#{k}")
        if cut:
            entries.append({
                "path_id": ",".join(cut), "slot": None, "fill": None, "area_px": int(region.sum()),
                "above": None, "cut": True, "delta_e": round(float(np.median(d[region])), 2),
                "threshold": round(thr, 2),
                "why": (f"the image shows what lies under {', '.join(cut)} (the background or a lower path) "
                        f"over {int(region.sum())} px, median {np.median(depth[region]):.0f} px deep inside "
                        f"it: cut out"),
            })
    return entries


def _stacked(masks: list[np.ndarray], shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The topmost path at each pixel and the one just under it ([H, W] indices, -1 for none)."""
    top = np.full(shape, -1, np.int32)
    below = top.copy()
    for k, m in enumerate(masks):
        below[m] = top[m]
        top[m] = k
    return top, below


def _under_lab(paths: list[Path], below: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """[H, W, 3] Lab of what lies under the topmost path at each pixel: the fill of the path
    ``below`` names, or ``bg``; NaN where that path has no flat fill."""
    labs = np.array([lab if (lab := fill_lab(p)) is not None else np.full(3, np.nan) for p in paths]
                    + [bg], np.float64).reshape(-1, 3)
    return labs[np.where(below >= 0, below, len(paths))]


def _depth(mask: np.ndarray) -> np.ndarray:
    """Each pixel's distance to the nearest pixel outside ``mask`` (the image's edge counts as outside)."""
    return cv2.distanceTransform(np.pad(mask.astype(np.uint8), 1), cv2.DIST_L2, 3)[1:-1, 1:-1]


def _subpaths(p: Path) -> list[tuple[np.ndarray, bool]]:
    pts = p.points.detach().cpu().numpy().astype(np.float64)
    return [(pts[o:o + 3 * n + (0 if c else 1)], c)
            for o, n, c in zip(p.subpath_offsets(), p.segments, p.closed, strict=True)]


def difference(p: Path, hole: Path) -> Path | None:
    """``p`` with ``hole``'s area taken out (its fill region minus the hole, as cubic subpaths),
    or None when skia-pathops is missing or fails, or nothing is left."""
    from ..svg import clip

    if not clip.available():
        return None
    try:
        a = clip.to_skia(_subpaths(p), p.fill_rule == "evenodd")
        b = clip.to_skia(_subpaths(hole), hole.fill_rule == "evenodd")
        subs, evenodd = clip.from_skia(clip.pathops.op(a, b, clip.pathops.PathOp.DIFFERENCE))
    except clip.ClipError:
        return None
    if not subs:
        return None
    subs = [(q, c) for q, c in subs if q.shape[0] % 3 == 0]  # closed cubic subpaths: 3 points a segment
    if not subs:
        return None
    pts = torch.tensor(np.concatenate([q for q, _ in subs]), dtype=p.points.dtype)
    return dataclasses.replace(p, points=pts, segments=[q.shape[0] // 3 for q, _ in subs],
                               closed=[True] * len(subs), fill_rule="evenodd" if evenodd else "nonzero",
                               fill=None if p.fill is None else p.fill.detach().clone(),
                               fill_paint=copy.deepcopy(p.fill_paint),
                               attrs={**p.attrs, "data-repair": "cut"})


def _enclosed(region: np.ndarray) -> np.ndarray:
    """Pixels not in ``region`` that it encloses (holes)."""
    holes = (~region).astype(np.uint8)
    n, cc = cv2.connectedComponents(np.pad(holes, 1, constant_values=1), connectivity=4)
    outside = np.unique(border_pixels(cc))  # the frame is outside by construction
    cc = cc[1:-1, 1:-1]
    return (cc > 0) & ~np.isin(cc, outside) if n > 1 else np.zeros_like(region)


class _Stop(Exception):
    """Raised by the probe's callback once its checkpoint at ``at`` is written."""


def _load_current(scene: Scene, state: dict[str, Any]) -> Scene:
    """``scene`` (a copy) with the checkpoint's current tensors: where the run stood."""
    from .checkpoint import state_tensors

    out = scene.clone()
    with torch.no_grad():
        for t, v in zip(state_tensors(out), state["current"], strict=True):
            t.copy_(v)
    return out


def repair_run(init_scene: Scene, target: np.ndarray, cfg: Any, *, render_fn: Callable | None = None,
               clip: Any = None, options: RepairConfig | dict[str, Any] | None = None,
               checkpoint: str | os.PathLike[str] | None = None,
               on_result: Callable[[Scene, list[dict[str, Any]]], None] | None = None,
               ) -> tuple[Scene, list[dict[str, Any]], bool]:
    """(initial Scene, repairs, whether ``checkpoint`` now holds the run's state at ``at``).

    Optimizes ``init_scene`` with ``cfg`` for ``at`` of its iterations, repairs, and repeats up
    to ``rounds`` times while something is added. When the last probe added nothing its state is
    left in ``checkpoint`` (the optimization then resumes from it and ends exactly where an
    uninterrupted run ends); otherwise the returned Scene starts a new run. ``on_result(scene,
    repairs)`` runs before ``checkpoint`` is written (a work folder records the repair first, so
    that a run killed in between never resumes a probe's state for the wrong Scene).
    """
    from .checkpoint import load_checkpoint
    from .optimizer import default_render_fn, optimize

    opt = _options(options)
    stop = int(round(opt.at * cfg.iterations))
    if opt.rounds <= 0 or stop <= 0 or stop >= cfg.iterations:
        return init_scene, [], False
    w, h = working_size(init_scene, cfg.size)
    tgt = prepare_target(target, w, h, cfg.background)
    probe_cfg = dataclasses.replace(cfg, checkpoint_every=stop, snapshot_every=0, gif=False, progress=False)
    found: list[dict[str, Any]] = []
    scene = init_scene
    with tempfile.TemporaryDirectory(prefix="svgshade-repair-") as tmp:
        ck = FsPath(tmp) / "probe.pt"
        for r in range(opt.rounds):
            ck.unlink(missing_ok=True)

            def halt(i: int, _rec: dict[str, float]) -> None:
                if i + 1 == stop:
                    raise _Stop

            try:
                optimize(scene, target, config=probe_cfg, clip=clip, checkpoint=ck, resume=False,
                         render_fn=render_fn, callback=halt)
            except _Stop:
                pass
            state = load_checkpoint(ck)
            mid = _load_current(scene, state)
            rf = render_fn or default_render_fn(cfg.backend, cfg.background)
            with torch.no_grad():
                img = to_rgb(rf(mid, w, h), cfg.background)
            scene, added = repair(mid, img, tgt, opt, place=scene)
            for e in added:
                e["round"] = r
            found += added
            if not added:
                if on_result is not None:
                    on_result(scene, found)
                if checkpoint is not None:
                    atomic_write_bytes(FsPath(checkpoint), ck.read_bytes())
                return scene, found, checkpoint is not None
    if on_result is not None:
        on_result(scene, found)
    return scene, found, False
