"""customize(reclaim=True) on a real pair: a face the alignment leaves out under a new hat comes
back as the exemplar's own path, on its counterpart, and a resumed run takes the reclaim back from
the work folder instead of repeating the free run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _pairs import shared_pair

import svgshade
from svgshade.config import CustomizeConfig
from svgshade.evaluation.degrade import degrade
from svgshade.geometry import mask_iou, path_mask, pixel_affine
from svgshade.optimize.reclaim import ReclaimConfig
from svgshade.pipeline import customize

EX, TG = "twemoji/1f642.svg", "twemoji/1f920.svg"  # slightly smiling -> cowboy hat, 1 listed counterpart
SEED = 1  # tools/eval.py's degradation seed of this pair (its row in pairs.tsv)


pytestmark = pytest.mark.usefixtures("one_thread")


def _face_iou(scene: svgshade.Scene, ex: svgshade.Scene, tg: svgshade.Scene) -> float | None:
    """IoU of the result's copy of exemplar path 0 (the face) with the target's face (path 0)."""
    key = ex.paths[0].id or "p0"
    mine = [p for p in scene.paths if (p.attrs or {}).get("data-source") == f"exemplar:{key}"]
    if not mine:
        return None
    a, b = pixel_affine(scene, 224, 224), pixel_affine(tg, 224, 224)
    return mask_iou(path_mask(mine[0], 224, 224, a), path_mask(tg.paths[0], 224, 224, b))


def test_reclaim_brings_back_the_face_under_the_hat(shared_data, glr, tmp_path) -> None:
    ex, tg, img = shared_pair(shared_data, EX, TG)
    img = degrade(img, SEED).astype(np.float32) / 255.0
    kw = dict(iterations=200, backend="shader", progress=False, metrics=False)
    plain = customize(ex, img, CustomizeConfig(**kw))
    assert _face_iou(plain.scene, ex, tg) is None  # the alignment traces the face instead
    with_reclaim = CustomizeConfig(**kw, reclaim=ReclaimConfig(enabled=True), work=tmp_path / "w",
                                   checkpoint_every=0)
    res = customize(ex, img, with_reclaim)
    got = res.report["reclaimed"]
    assert [r["exemplar_index"] for r in got if r["exemplar_index"] == 0] == [0]
    assert _face_iou(res.scene, ex, tg) >= 0.5
    # the reclaimed face stands where a traced path stood: the path count does not grow
    assert len(res.scene.paths) == len(plain.scene.paths)
    again = customize(ex, img, with_reclaim)
    assert "reclaim" not in again.report["timings"] and again.report["reclaimed"] == got
    for p, q in zip(again.scene.paths, res.scene.paths, strict=True):
        assert p.id == q.id and torch.allclose(p.points, q.points, atol=1e-5)
