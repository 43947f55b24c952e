"""AlignReport: what alignment matched, moved and traced, and a picture of the correspondences."""

from __future__ import annotations

import colorsys
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np


@dataclass
class Match:
    path_index: int  # index in the exemplar Scene
    path_id: str
    components: list[int]  # image components forming the target region
    score: float  # dual-softmax probability (max over its components)
    transform: list[list[float]]  # 3x3 affine in the exemplar's user units
    method: str  # registration that won (cpd-similarity, bbox, shift, ...) or why it stayed or moved
    # without one (kept, hidden-under:Q, with-container:Q, with-group)
    fit: float  # overlap score of the moved path with its region (1 is perfect)
    agree: float = 0.0  # share of its visible pixels that land on the image in their colour
    spill: float = 0.0  # share of the band around it where the image has its colour, the exemplar not
    edges: float = 1.0  # share of its outline on steady parts beneath that the image shows (in place)


@dataclass
class AlignReport:
    size: tuple[int, int]
    features: str
    temperature: float
    threshold: float
    backend: str
    matches: list[Match] = field(default_factory=list)
    traced: list[int] = field(default_factory=list)  # components traced into new paths
    unmatched_paths: list[int] = field(default_factory=list)  # exemplar paths left out
    left_out: dict[int, str] = field(default_factory=dict)  # ... and the test each one failed
    n_components: int = 0
    order: list[str] = field(default_factory=list)  # output path ids, bottom to top
    cycles_broken: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    agree_in_place: list[float] = field(default_factory=list)  # per exemplar path, unmoved
    pieces: dict[int, int] = field(default_factory=dict)  # components cut from a claimed one (residual.py),
    # each with the component it was cut from: the part a path kept in place leaves unexplained,
    # matched to a waiting path, or (split_leftovers) the part the placed paths leave, traced
    claimed: dict[int, list[int]] = field(default_factory=dict)  # components each path claimed once
    # matched (kept in place or by descriptor), before registration and acceptance: the census's
    # "which component did the match pick" (tools/eval_alignment.py --census)
    # arrays for the picture (not serialized)
    exemplar_image: np.ndarray | None = field(default=None, repr=False)
    exemplar_ids: np.ndarray | None = field(default=None, repr=False)
    image: np.ndarray | None = field(default=None, repr=False)
    labels: np.ndarray | None = field(default=None, repr=False)
    probability: np.ndarray | None = field(default=None, repr=False)  # [P, C] descriptor match

    def to_dict(self) -> dict:
        skip = {"exemplar_image", "exemplar_ids", "image", "labels", "probability"}
        out = {k: v for k, v in self.__dict__.items() if k not in skip}
        out["matches"] = [m.__dict__ for m in self.matches]
        return out

    def picture(self) -> np.ndarray:
        """exemplar | image, uint8 [H, 2W + 4, 3]: each match's path and components in one colour."""
        if self.exemplar_image is None or self.image is None:
            raise ValueError("the report holds no images")
        ex = self.exemplar_image.astype(np.float64).copy()
        im = self.image.astype(np.float64).copy()
        n = max(len(self.matches), 1)
        for k, m in enumerate(self.matches):
            c = np.array(colorsys.hsv_to_rgb((k * 0.618034) % 1.0, 0.85, 0.95))
            pm = self.exemplar_ids == m.path_index
            ex[pm] = 0.45 * ex[pm] + 0.55 * c
            cm = np.isin(self.labels, m.components)
            im[cm] = 0.45 * im[cm] + 0.55 * c
        del n
        tr = np.isin(self.labels, self.traced)
        im[tr] = 0.6 * im[tr] + 0.4 * 0.5  # traced: washed to grey
        # grey out unmatched exemplar paths too
        matched = [m.path_index for m in self.matches]
        um = (self.exemplar_ids >= 0) & ~np.isin(self.exemplar_ids, matched)
        ex[um] = 0.6 * ex[um] + 0.4 * 0.5
        h = ex.shape[0]
        sep = np.zeros((h, 4, 3))
        if im.shape[0] != h:
            import cv2  # noqa: PLC0415

            im = cv2.resize(im, (int(round(im.shape[1] * h / im.shape[0])), h))
        return (np.clip(np.concatenate([ex, sep, im], 1), 0, 1) * 255 + 0.5).astype(np.uint8)

    def save_picture(self, path: str | os.PathLike[str]) -> FsPath:
        """Write the correspondence picture as a PNG, atomically (temp file + rename)."""
        from PIL import Image  # noqa: PLC0415

        out = FsPath(path)
        fd, tmp = tempfile.mkstemp(prefix=".align-", suffix=".png", dir=out.parent or ".")
        os.close(fd)
        try:
            Image.fromarray(self.picture()).save(tmp, format="PNG")
            os.replace(tmp, out)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return out
