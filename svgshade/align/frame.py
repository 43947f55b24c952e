"""What every alignment phase reads (:class:`Frame`) and what the phases decide (:class:`Draft`).

The frame is fixed once the inputs are prepared: the working size and the user-to-pixel affine,
the image's components, the exemplar's segments, which paths can be matched, and both images in
Lab (the exemplar's calibrated to the image's palette shift). The draft is passed from phase to
phase: which components each path claims, which paths were kept in place, and the placed paths.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import path_mask, pixel_affine
from ..lab import to_lab
from ..scene import Scene
from .components import Components
from .evidence import colour_agreement, colour_calibration
from .options import AlignOptions
from .reuse import Placed
from .segments import Segments


@dataclass
class Frame:
    """The inputs every phase reads, at the working resolution."""

    exemplar: Scene
    opt: AlignOptions
    comps: Components
    segs: Segments
    a: np.ndarray  # 3x3 exemplar user units -> working pixels
    a_inv: np.ndarray  # ... and back
    vis: np.ndarray  # [P] visible pixels per exemplar path in the ID pass
    valid: np.ndarray  # [P] bool: paths that draw and show enough to be matched
    seg_lab: np.ndarray  # [H, W, 3] the exemplar's render in Lab, calibrated to the image
    img_lab: np.ndarray  # [H, W, 3] the image in Lab
    _full: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    _parent: dict[int, int | None] = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, exemplar: Scene, opt: AlignOptions, comps: Components, segs: Segments) -> Frame:
        h, w = segs.ids.shape
        n_paths = len(exemplar.paths)
        vis = np.bincount(segs.ids[segs.ids >= 0].ravel(), minlength=n_paths)[:n_paths]
        valid = np.zeros(n_paths, bool)
        valid[segs.filled] = True
        valid &= vis >= opt.min_visible
        seg_rgb = segs.image
        if opt.calibrate and valid.any():
            gain, offset = colour_calibration(segs.image, comps.image, (segs.ids >= 0) & comps.fg)
            seg_rgb = np.clip(segs.image * gain + offset, 0.0, 1.0).astype(np.float32)
        a = pixel_affine(exemplar, w, h)
        return cls(exemplar=exemplar, opt=opt, comps=comps, segs=segs, a=a, a_inv=np.linalg.inv(a),
                   vis=vis, valid=valid, seg_lab=to_lab(seg_rgb), img_lab=to_lab(comps.image))

    @property
    def width(self) -> int:
        return int(self.segs.ids.shape[1])

    @property
    def height(self) -> int:
        return int(self.segs.ids.shape[0])

    @property
    def n_paths(self) -> int:
        return len(self.exemplar.paths)

    @property
    def bg(self) -> np.ndarray:
        return ~self.comps.fg

    def user(self, m_px: np.ndarray) -> np.ndarray:
        """A pixel-space move in the exemplar's user units."""
        return self.a_inv @ m_px @ self.a

    def visible(self, p: int) -> np.ndarray:
        """Path ``p``'s visible segment in the exemplar's ID pass."""
        return self.segs.ids == p

    def full(self, p: int) -> np.ndarray:
        """Path ``p``'s whole shape where it stands, hidden parts included."""
        if p not in self._full:
            self._full[p] = path_mask(self.exemplar.paths[p], self.width, self.height, self.a)
        return self._full[p]

    def parent(self, p: int) -> int | None:
        """The path that holds path ``p`` (see :func:`container`)."""
        if p not in self._parent:
            self._parent[p] = container(p, self.full, min_cover=0.9)
        return self._parent[p]

    def agree_at(self, visible: np.ndarray, m_px: np.ndarray) -> float:
        """Colour agreement of a visible segment moved by ``m_px`` (see :func:`colour_agreement`)."""
        return colour_agreement(visible, seg_lab=self.seg_lab, img_lab=self.img_lab, m_px=m_px,
                                delta_e=self.opt.accept.agree_delta_e, reach=self.opt.accept.agree_reach)


def container(p: int, full, min_cover: float = 0.9) -> int | None:  # noqa: ANN001 - p -> mask
    """The smallest earlier path whose shape holds ``min_cover`` of path ``p``'s (a pupil's eye, an
    eye's face), or None."""
    mp = full(p)
    n = float(mp.sum())
    if n == 0:
        return None
    best, best_area = None, np.inf
    for j in range(p - 1, -1, -1):
        mj = full(j)
        area = float(mj.sum())
        if area < best_area and float((mj & mp).sum()) >= min_cover * n:
            best, best_area = j, area
    return best


@dataclass
class Draft:
    """What the phases decided so far, handed from one to the next."""

    regions: dict[int, list[int]]  # exemplar path -> the image components it claims
    shared: set[int] = field(default_factory=set)  # paths whose region others may claim too
    placed: set[int] = field(default_factory=set)  # paths kept in place (in colour or recoloured)
    recolored: set[int] = field(default_factory=set)  # ... of those, the recoloured ones
    prob: np.ndarray | None = None  # [P, C] dual-softmax probability of the descriptor match
    sim: np.ndarray | None = None  # [P, C] descriptor cosine similarity, every component
    items: list[Placed] = field(default_factory=list)  # the output paths, in the order placed
    agree_in_place: list[float] = field(default_factory=list)  # per path, unmoved
    why: dict[int, str] = field(default_factory=dict)  # why each path left out was left out
    traced: list[int] = field(default_factory=list)  # components traced into new paths
    pieces: dict[int, int] = field(default_factory=dict)  # components cut from a claimed one -> that one

    @classmethod
    def empty(cls, n_paths: int, n_components: int) -> Draft:
        return cls(regions={p: [] for p in range(n_paths)}, prob=np.zeros((n_paths, n_components)),
                   agree_in_place=[0.0] * n_paths)

    def reused(self) -> dict[int, Placed]:
        """Exemplar path -> its placed copy."""
        return {it.source: it for it in self.items if it.source is not None}
