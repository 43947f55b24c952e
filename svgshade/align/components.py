"""Components of the customized image: background removal, Lab quantization, connected regions.

Diffusion output is not flat: gradients, noise, soft edges and JPEG blocks. The steps here turn it
back into flat regions: an edge-keeping mean-shift smoothing, a greedy Lab palette refined by a
few k-means steps with near colours (Delta E below a threshold) merged, connected components, then
tiny or thin specks (anti-aliasing rings, noise) merged into the neighbour they share most border
with. Background: the alpha channel when the image has one, else a flood fill from the border in
Lab that only removes background-coloured pixels connected to the border, so white parts inside
the figure stay (:mod:`svgshade.foreground`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import InputError
from ..foreground import ForegroundOptions, border_pixels, foreground
from ..lab import to_lab


@dataclass
class ComponentOptions(ForegroundOptions):
    """The foreground mask's options (:class:`ForegroundOptions`, first, in the same order) and
    the palette's."""

    merge_delta_e: float = 10.0  # palette colours closer than this are one colour
    min_area: float = 0.0002  # specks below this share of the image are merged (at least 6 px)
    thin_width: float = 1.0  # components whose distance-transform max is <= this are specks
    smooth: bool = True  # mean-shift smoothing before quantization
    kmeans_iters: int = 4


@dataclass
class Components:
    """Flat regions of the customized image at the working resolution."""

    labels: np.ndarray  # [H, W] int32, component index, -1 background
    fg: np.ndarray  # [H, W] bool foreground
    image: np.ndarray  # [H, W, 3] float RGB in [0, 1] (resized, alpha composited on white)
    lab: np.ndarray  # [N, 3] mean Lab per component
    rgb: np.ndarray  # [N, 3] mean RGB per component
    area: np.ndarray  # [N] pixel counts
    warnings: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.area.shape[0])

    def mask(self, i: int) -> np.ndarray:
        return self.labels == i


def prepare_image(image: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate, scale to [0, 1] and resize to W x H; returns (RGB, alpha or None)."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy array (H, W, 3 or 4), got {type(image).__name__}")
    img = image
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.shape[0] < 2 or img.shape[1] < 2:
        raise InputError(f"image must have shape (H, W, 3 or 4), got {tuple(image.shape)}")
    if img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    elif img.dtype == np.uint16:
        img = img.astype(np.float32) / 65535.0
    else:
        img = img.astype(np.float32)
        if not np.isfinite(img).all():
            raise InputError("image contains NaN or infinite values")
        if img.max() > 1.5:
            img = img / 255.0
    img = np.clip(img, 0.0, 1.0)
    if img.shape[0] != height or img.shape[1] != width:
        small = width < img.shape[1] or height < img.shape[0]
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA if small else cv2.INTER_LINEAR)
    alpha = None
    if img.shape[2] == 4:
        alpha = img[..., 3]
        rgb = img[..., :3] * alpha[..., None] + (1.0 - alpha[..., None])
        if alpha.min() > 0.99:
            alpha = None
    else:
        rgb = img
    return np.ascontiguousarray(rgb, dtype=np.float32), alpha


def _palette(x: np.ndarray, merge: float, iters: int, min_count: int) -> np.ndarray:
    """Greedy Lab palette (most frequent colours first) refined by k-means, near colours merged."""
    keys, inv, counts = np.unique(np.round(x / 3.0).astype(np.int32), axis=0, return_inverse=True,
                                  return_counts=True)
    inv = inv.ravel()
    sums = np.zeros((len(keys), 3))
    np.add.at(sums, inv, x)
    means = sums / counts[:, None]
    pal: list[np.ndarray] = []
    for k in np.argsort(-counts, kind="stable"):
        if counts[k] < 2 and pal:
            break
        if not pal or np.min(np.linalg.norm(np.asarray(pal) - means[k], axis=1)) > merge:
            pal.append(means[k])
        if len(pal) >= 48:
            break
    p = np.asarray(pal)
    for _ in range(iters):
        d = np.linalg.norm(x[:, None, :] - p[None], axis=-1)
        a = d.argmin(1)
        cnt = np.bincount(a, minlength=len(p))
        keep = cnt >= min_count
        if not keep.any():
            keep = cnt == cnt.max()
        newp = np.stack([x[a == i].mean(0) if c else p[i] for i, c in enumerate(cnt)])[keep]
        order = np.argsort(-cnt[keep], kind="stable")
        merged: list[np.ndarray] = []
        for q in newp[order]:
            if not merged or np.min(np.linalg.norm(np.asarray(merged) - q, axis=1)) > merge:
                merged.append(q)
        p = np.asarray(merged)
    return p


def _adjacency(labels: np.ndarray) -> dict[int, dict[int, int]]:
    """Shared border length (4-neighbour pixel pairs) between labels, -1 included."""
    adj: dict[int, dict[int, int]] = {}
    for a, b in ((labels[:, :-1], labels[:, 1:]), (labels[:-1], labels[1:])):
        diff = a != b
        pa, pb = a[diff].astype(np.int64), b[diff].astype(np.int64)
        if pa.size == 0:
            continue
        code = np.stack([np.minimum(pa, pb), np.maximum(pa, pb)], 1)
        u, c = np.unique(code, axis=0, return_counts=True)
        for (i, j), k in zip(u.tolist(), c.tolist(), strict=True):
            adj.setdefault(i, {})[j] = adj.get(i, {}).get(j, 0) + k
            adj.setdefault(j, {})[i] = adj.get(j, {}).get(i, 0) + k
    return adj


def _blend_like(i: int, nb: dict[int, int], col: np.ndarray, bg: np.ndarray, tol: float) -> bool:
    """Whether component i's colour lies between those of its two main neighbours (a soft edge)."""
    top = sorted(nb.items(), key=lambda kv: -kv[1])[:2]
    if not top:
        return False
    cs = [bg if j < 0 else col[j] for j, _ in top]
    if len(cs) == 1:
        cs.append(bg)
    a, b = cs
    d = b - a
    t = float(np.clip(np.dot(col[i] - a, d) / max(float(np.dot(d, d)), 1e-9), 0, 1))
    return float(np.linalg.norm(col[i] - (a + t * d))) < tol


def _merge_specks(labels: np.ndarray, min_area: int, thin: float, lab: np.ndarray | None = None,
                  bg: np.ndarray | None = None, blend_tol: float = 12.0) -> np.ndarray:
    """Merge tiny components, and thin or edge-hugging ones that look like a blend of their
    neighbours (anti-aliasing, soft edges), into the neighbour sharing most border; a tiny
    isolated one goes to the background. Thin parts of their own colour (outlines) stay."""
    n = int(labels.max()) + 1
    if n <= 0:
        return labels
    area = np.bincount(labels[labels >= 0], minlength=n)
    speck = area < min_area
    if lab is not None:
        flat = labels.ravel()
        sel = flat >= 0
        col = np.stack([np.bincount(flat[sel], weights=lab.reshape(-1, 3)[sel, c], minlength=n)
                        for c in range(3)], 1) / np.maximum(area, 1)[:, None]
    else:
        col = None
    bgc = bg if bg is not None else np.array([100.0, 0.0, 0.0])
    # thin: the distance transform inside the component never exceeds `thin`
    pad = np.pad(labels, 1, constant_values=-1)
    inner = np.ones_like(pad, bool)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        inner &= pad == np.roll(np.roll(pad, dy, 0), dx, 1)
    inner = inner[1:-1, 1:-1] & (labels >= 0)
    if thin >= 1.0:
        has_core = np.bincount(labels[inner], minlength=n) > 0
        if thin > 1.0:
            lab2 = np.where(inner, labels, -1)
            inner2 = np.ones_like(lab2, bool)
            pad2 = np.pad(lab2, 1, constant_values=-1)
            for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                inner2 &= (pad2 == np.roll(np.roll(pad2, dy, 0), dx, 1))[1:-1, 1:-1]
            has_core = np.bincount(labels[inner2 & (lab2 >= 0)], minlength=n) > 0
    else:
        has_core = np.ones(n, bool)
    adj = _adjacency(np.pad(labels, 1, constant_values=-1))  # the image frame counts as background
    for i in range(n):
        if speck[i]:
            continue
        nb = adj.get(i, {})
        tot = sum(nb.values())
        edge = area[i] < 4 * min_area and tot and nb.get(-1, 0) >= 0.35 * tot  # small, on the rim
        if (not has_core[i] or edge) and (col is None or _blend_like(i, nb, col, bgc, blend_tol)):
            speck[i] = True
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    dropped = np.zeros(n, bool)
    for i in np.argsort(area, kind="stable"):
        if not speck[i]:
            continue
        nb: dict[int, int] = {}
        for j, k in adj.get(int(i), {}).items():
            if j < 0:
                continue
            r = find(j)
            if r != i and not dropped[r]:
                nb[r] = nb.get(r, 0) + k
        if not nb:
            if area[i] < min_area:
                dropped[i] = True
            continue
        best = max(nb, key=lambda r: (not speck[r], nb[r], -r))
        parent[i] = best
        area[best] += area[i]
        for j, k in adj.get(int(i), {}).items():
            adj.setdefault(best, {})[j] = adj.get(best, {}).get(j, 0) + k
    root = np.array([find(i) for i in range(n)])
    root[dropped[root]] = -1
    out = np.where(labels >= 0, root[np.maximum(labels, 0)], -1)
    # renumber densely in order of first appearance (row-major): deterministic
    u = np.unique(out[out >= 0])
    remap = np.full(n, -1, np.int64)
    remap[u] = np.arange(len(u))
    return np.where(out >= 0, remap[np.maximum(out, 0)], -1).astype(np.int32)


def find_components(image: np.ndarray, width: int = 224, height: int = 224,
                    options: ComponentOptions | None = None) -> Components:
    """Flat-colour connected components of the customized image at the working size."""
    opt = options or ComponentOptions()
    rgb, alpha = prepare_image(image, width, height)
    lab0 = to_lab(rgb)
    fg = foreground(rgb, alpha, lab0, opt)
    border = border_pixels(lab0)
    bg_lab = np.median(border, axis=0) if alpha is None else np.array([100.0, 0.0, 0.0])
    min_area = max(6, int(round(opt.min_area * width * height)))
    if fg.sum() < min_area:
        raise InputError("the image has no foreground: it is one flat colour or background only")
    if opt.smooth:
        u8 = np.ascontiguousarray((rgb * 255 + 0.5).astype(np.uint8))
        sm = cv2.pyrMeanShiftFiltering(u8, sp=3, sr=12).astype(np.float32) / 255.0
        lab = to_lab(sm)
    else:
        lab = lab0
    x = lab[fg].astype(np.float64)
    pal = _palette(x, opt.merge_delta_e, opt.kmeans_iters, min_area)
    q = np.full(fg.shape, -1, np.int64)
    q[fg] = np.linalg.norm(x[:, None] - pal[None], axis=-1).argmin(1)
    labels = np.full(fg.shape, -1, np.int32)
    nxt = 0
    for k in range(len(pal)):
        m = (q == k).astype(np.uint8)
        if not m.any():
            continue
        cnt, cc = cv2.connectedComponents(m, connectivity=8)
        sel = cc > 0
        labels[sel] = cc[sel] - 1 + nxt
        nxt += cnt - 1
    for _ in range(4):  # merged pieces can become specks themselves (a soft edge in bands)
        before = int(labels.max())
        labels = _merge_specks(labels, min_area, opt.thin_width, lab, bg_lab, opt.merge_delta_e)
        if int(labels.max()) == before:
            break
    if int(labels.max()) < 0:
        raise InputError("the image has no foreground regions after removing specks")
    return relabelled(labels, rgb, lab0)


def relabelled(labels: np.ndarray, rgb: np.ndarray, lab: np.ndarray | None = None,
               warnings: list[str] | None = None) -> Components:
    """Components of a label map over an image (0..n-1 each non-empty, -1 background): the
    per-component means, for a segmentation that a later phase refines."""
    n = int(labels.max()) + 1
    lab = to_lab(rgb) if lab is None else lab
    flat = labels.ravel()
    sel = flat >= 0
    area = np.bincount(flat[sel], minlength=n)
    lab_mean = np.stack([np.bincount(flat[sel], weights=lab.reshape(-1, 3)[sel, c], minlength=n)
                         for c in range(3)], 1) / np.maximum(area, 1)[:, None]
    rgb_mean = np.stack([np.bincount(flat[sel], weights=rgb.reshape(-1, 3)[sel, c], minlength=n)
                         for c in range(3)], 1) / np.maximum(area, 1)[:, None]
    return Components(labels=labels, fg=labels >= 0, image=rgb, lab=lab_mean, rgb=rgb_mean, area=area,
                      warnings=list(warnings or []))
