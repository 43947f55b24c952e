"""Per-pixel colour evidence: does the image show a path's pixels where a placement puts them?

The exemplar's Lab render (calibrated to the image's palette shift) against the image's Lab,
pixel by pixel: agreement (the pixels land on their colour), occlusion (those that do not land on
other foreground), spill (the image's part reaches beyond the path's) and outline support (its
edges against steady parts beneath still show). Keep, accept and follow all decide on these.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..lab import to_lab


def colour_calibration(ex_rgb: np.ndarray, img_rgb: np.ndarray, mask: np.ndarray,
                       delta_e: float = 35.0, min_pixels: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel gain and offset taking the exemplar's colours to the image's (img ≈ g·ex + o).

    Generators (and the degraded evaluation targets) shift the whole palette a little; fitted on
    the pixels that already roughly agree where they stand (trimmed least squares), the map lets
    the colour tests stay tight without flagging every slightly shifted part. Identity when too
    few pixels agree; gains are clamped to [0.7, 1.3] and offsets to ±0.2.
    """
    ex_lab, img_lab = to_lab(ex_rgb), to_lab(img_rgb)
    sel = mask & (np.linalg.norm(ex_lab - img_lab, axis=-1) < delta_e)
    x, y = ex_rgb[sel].astype(np.float64), img_rgb[sel].astype(np.float64)
    g, o = np.ones(3), np.zeros(3)
    if len(x) < min_pixels:
        return g, o
    keep = np.ones(len(x), bool)
    for _ in range(3):
        for c in range(3):
            xc, yc = x[keep, c], y[keep, c]
            var = float(((xc - xc.mean()) ** 2).mean())
            g[c] = float(((xc - xc.mean()) * (yc - yc.mean())).mean()) / var if var > 1e-4 else 1.0
            g[c] = float(np.clip(g[c], 0.7, 1.3))
            o[c] = float(np.clip((yc - g[c] * xc).mean(), -0.2, 0.2))
        res = np.linalg.norm(y - (x * g + o), axis=1)
        keep = res <= np.quantile(res, 0.8)
    return g, o


def _landing(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
             delta_e: float, reach: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per visible pixel moved by ``m_px``: whether it agrees, whether it lands on the frame, and
    where it lands (x, y; valid where on the frame)."""
    ys, xs = np.nonzero(visible)
    h, w = visible.shape
    tx = np.rint(m_px[0, 0] * xs + m_px[0, 1] * ys + m_px[0, 2]).astype(np.int64)
    ty = np.rint(m_px[1, 0] * xs + m_px[1, 1] * ys + m_px[1, 2]).astype(np.int64)
    ok = (tx >= 0) & (tx < w) & (ty >= 0) & (ty < h)
    col = seg_lab[ys[ok], xs[ok]]
    hit = np.zeros(len(ys), bool)
    sub = np.zeros(int(ok.sum()), bool)
    r = int(reach)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            qx, qy = np.clip(tx[ok] + dx, 0, w - 1), np.clip(ty[ok] + dy, 0, h - 1)
            sub |= np.linalg.norm(col - img_lab[qy, qx], axis=-1) < delta_e
    hit[ok] = sub
    return hit, ok, tx, ty


def colour_agreement(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
                     delta_e: float, reach: int = 1) -> float:
    """Share of a path's visible pixels that, moved by ``m_px``, land on the image in their colour.

    Per pixel, so gradients and partial occlusion count for what they are; a pixel agrees when
    the image has its colour within ``reach`` px of where it lands (blur and resampling shift thin
    outlines by a pixel); pixels moved off the frame disagree. This is the evidence for "leave it
    where it is" against "move it".
    """
    if not visible.any():
        return 0.0
    hit, _, _, _ = _landing(visible, seg_lab, img_lab, m_px, delta_e, reach)
    return float(hit.mean())


def occluded_share(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
                   fg: np.ndarray, delta_e: float, reach: int = 1) -> float:
    """Share of a path's moved visible pixels that disagree but land on other foreground: what a
    part drawn over it (a hat over a face, a helmet over hair) would hide, as against pixels that
    land on background, where the image plainly says the path is not."""
    if not visible.any():
        return 0.0
    hit, ok, tx, ty = _landing(visible, seg_lab, img_lab, m_px, delta_e, reach)
    on_fg = np.zeros(len(hit), bool)
    on_fg[ok] = fg[ty[ok], tx[ok]]
    return float((~hit & on_fg).mean())


def colour_spill(visible: np.ndarray, seg_lab: np.ndarray, img_lab: np.ndarray, m_px: np.ndarray,
                 delta_e: float, full: np.ndarray | None = None, ring: int = 2) -> float:
    """Share of a ``ring``-px band around the moved visible segment where the image has the path's
    colour but the (equally moved) exemplar does not: the image's part is larger or shaped
    differently there, so the path is a reshaped relative rather than the same part."""
    if not visible.any():
        return 0.0
    h, w = visible.shape
    m2 = m_px[:2].astype(np.float64)
    mv = cv2.warpAffine(visible.astype(np.uint8), m2, (w, h), flags=cv2.INTER_NEAREST).astype(bool)
    if not mv.any():
        return 0.0
    ex = cv2.warpAffine(np.ascontiguousarray(seg_lab, np.float32), m2, (w, h), flags=cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_REPLICATE)
    k = np.ones((2 * ring + 1, 2 * ring + 1), np.uint8)
    band = cv2.dilate(mv.astype(np.uint8), k).astype(bool) & ~mv
    if full is not None:  # the path's own hidden part showing is no spill: only outside its shape
        band &= ~full
    if not band.any():
        return 0.0
    colour = seg_lab[visible].mean(0)
    img_like = np.linalg.norm(img_lab[band] - colour, axis=-1) < delta_e
    ex_like = np.linalg.norm(ex[band] - colour, axis=-1) < delta_e
    return float((img_like & ~ex_like).sum()) / float(band.sum())


def edge_support(ids: np.ndarray, p: int, seg_lab: np.ndarray, img_lab: np.ndarray, steady: np.ndarray,
                 min_contrast: float = 10.0, step: int = 2, min_step: float = 0.25) -> tuple[float, int]:
    """Share of path ``p``'s outline against unchanged parts beneath it that the image still shows
    where ``p`` stands, and the number of outline samples.

    Colour agreement cannot tell a part from what lies under it when the palette gives both one
    colour (a hand of skin colour over a face of that skin): the pixels agree either way. The
    outline can: at each visible pixel of ``p`` whose neighbour ``step`` px away is an earlier path
    that still shows where it stood (``steady``), of clearly other colour in the exemplar (Delta E
    > ``min_contrast``), the image must show at least ``min_step`` of that step, in its direction
    (a quarter: a translucent lens over an eye weakens its outline, a vanished part leaves none).
    Neighbours that changed (a body turned black under its black outlines) say nothing.
    """
    h, w = ids.shape
    num = den = 0
    for dy, dx in ((0, step), (step, 0), (0, -step), (-step, 0)):
        sl_here = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
        sl_there = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
        here, there = ids[sl_here], ids[sl_there]
        sel = (here == p) & (there >= 0) & (there < p)
        sel[sel] = steady[there[sel]]
        if not sel.any():
            continue
        e = seg_lab[sl_here][sel] - seg_lab[sl_there][sel]
        n2 = (e * e).sum(-1)
        strong = n2 > min_contrast ** 2
        i = img_lab[sl_here][sel][strong] - img_lab[sl_there][sel][strong]
        r = (i * e[strong]).sum(-1) / n2[strong]
        num += int((r > min_step).sum())
        den += int(strong.sum())
    return (num / den if den else 1.0), den
