"""The foreground mask of a flat image: alpha where there is one, else a flood fill from the border.

Alignment finds the figure of the customized image with it, and the concept stage masks its
training images with the same rule, so both agree on what counts as background. The fill runs in
Lab (:mod:`svgshade.lab`) and only removes background-coloured pixels connected to the border, so
white parts inside the figure stay.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class ForegroundOptions:
    bg_tolerance: float = 12.0  # Delta E from the border colour that still counts as background
    pale_parts: bool = True  # look again, at the border's noise level, for pale parts it took
    pale_noise: float = 2.0  # ... that second flood's tolerance: this times the border's noise
    pale_floor: float = 2.0  # ... and at least this Delta E
    pale_erode: int = 2  # ... a pale part must survive an erosion of this many pixels
    pale_min_area: float = 0.01  # ... and keep this share of the image after it


def border_pixels(a: np.ndarray) -> np.ndarray:
    """The image frame's pixels (top, bottom, left, right rows; corners twice), [4 * side, ...]."""
    return np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])


def _border_flood(lab: np.ndarray, bg: np.ndarray, tol: float) -> np.ndarray:
    """Pixels within ``tol`` of ``bg`` connected (4-neighbour) to the image border."""
    near = np.linalg.norm(lab - bg, axis=-1) < tol
    n, cc = cv2.connectedComponents(near.astype(np.uint8), connectivity=4)
    touching = np.unique(border_pixels(cc))
    touching = touching[touching > 0]
    is_bg = np.zeros(n, bool)
    is_bg[touching] = True
    return is_bg[cc]


def foreground(rgb: np.ndarray, alpha: np.ndarray | None, lab: np.ndarray,
               options: ForegroundOptions | None = None) -> np.ndarray:
    """Foreground mask: alpha > 0.5, else everything not reachable from the border in bg colour.

    The tolerance is wide enough for a noisy, JPEG-ed or slightly shaded background, so the flood
    also runs into pale figure parts that sit on the background (a white lab coat: #f4f4f4 on
    white is Delta E 4). With ``pale_parts``, a second flood at the background's own noise level
    (see :func:`_border_noise`), on a 3 x 3 median so noise inside a part cannot let it leak in,
    finds them: regions the wide flood took and the narrow one did not, kept when they are solid
    (they survive an erosion, so anti-aliased rims, JPEG halos and noise stay background), large,
    and a step from the background rather than a slope of it. A pale part whose colour the image
    no longer tells from the background (both clipped to white) stays lost.
    """
    opt = options or ForegroundOptions()
    h, w = rgb.shape[:2]
    if alpha is not None:
        return alpha > 0.5
    tol = opt.bg_tolerance
    border = border_pixels(lab)
    bg = np.median(border, axis=0)
    d_border = np.linalg.norm(border - bg, axis=-1)
    if (d_border < tol).mean() < 0.5:
        return np.ones((h, w), bool)  # no uniform background around the figure
    wide = _border_flood(lab, bg, tol)
    if not opt.pale_parts:
        return ~wide
    sm = cv2.medianBlur(np.ascontiguousarray(lab, np.float32), 3)  # noise in a pale part cannot leak
    narrow = min(tol, max(opt.pale_floor, opt.pale_noise * _border_noise(sm, bg, tol)))
    if narrow >= tol:
        return ~wide
    cand = wide & ~_border_flood(sm, bg, narrow)
    k = np.ones((3, 3), np.uint8)
    core = cv2.erode(cand.astype(np.uint8), k, iterations=opt.pale_erode)
    n, cc = cv2.connectedComponents(core, connectivity=8)
    d = np.linalg.norm(sm - bg, axis=-1)
    plain = wide & ~cand  # background the narrow flood reached
    pale = np.zeros((h, w), bool)
    for i in np.flatnonzero(np.bincount(cc.ravel(), minlength=n) >= opt.pale_min_area * h * w):
        if i == 0:
            continue
        own = (cc == i).astype(np.uint8)
        part = cv2.dilate(own, k, iterations=opt.pale_erode).astype(bool) & cand
        # a part is a step from the background, not a slope of it (shading, a vignette): its own
        # edge stands apart from the background just outside
        rim = own.astype(bool) & ~cv2.erode(own, k).astype(bool)
        out = cv2.dilate(part.astype(np.uint8), k, iterations=2).astype(bool) & plain
        if out.any() and np.median(d[rim]) - np.percentile(d[out], 10) >= 0.5 * narrow:
            pale |= part
    return ~wide | pale


def _border_noise(lab: np.ndarray, bg: np.ndarray, tol: float) -> float:
    """The background's pixel-to-pixel noise along the image border (99th percentile of the Delta E
    between neighbours, both near ``bg``): a pale part on the border is a plateau there, two steps
    in hundreds of pairs, so it does not count as noise the way its distance from ``bg`` would."""
    steps = []
    for line in (lab[0], lab[-1], lab[:, 0], lab[:, -1]):
        near = np.linalg.norm(line - bg, axis=-1) < tol
        both = near[1:] & near[:-1]
        steps.append(np.linalg.norm(line[1:] - line[:-1], axis=-1)[both])
    s = np.concatenate(steps)
    return float(np.percentile(s, 99)) if s.size else 0.0
