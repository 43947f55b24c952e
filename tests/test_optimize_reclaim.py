"""Reclaiming left-out exemplar paths: which traced path a freely optimized path stands for."""

from __future__ import annotations

import numpy as np
import torch

import svgshade
from svgshade.optimize.reclaim import left_out, reclaim, similarity_onto

SVG = b"""<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 100">
<path id="body" d="M10 10 H90 V90 H10 Z" fill="#d08030"/>
<path id="eye" d="M30 30 C30 24 40 24 40 30 C40 36 30 36 30 30 Z" fill="#2060c0"/>
<path id="spot" d="M60 60 H70 V70 H60 Z" fill="#20a040"/>
</svg>"""


def _moved(scene: svgshade.Scene, i: int, m: np.ndarray) -> torch.Tensor:
    pts = scene.paths[i].points.detach().numpy().astype(np.float64)
    return torch.tensor(pts @ m[:2, :2].T + m[:2, 2], dtype=torch.float32)


def _scenes(traced_colour: str = "#2060c0", traced_at: float = 20.0):
    """Exemplar; an aligned Scene that reused the body and traced an eye-like blob 20 units right
    of the eye (plus the spot's region); the exemplar freely optimized, its eye moved onto the blob
    and bent a little."""
    ex = svgshade.load_svg(SVG)
    aligned = ex.clone()
    for p in aligned.paths:
        p.attrs = dict(p.attrs or {})
    aligned.paths[0].attrs["data-source"] = "exemplar:body"
    blob = aligned.paths[1]
    blob.id = "traced0"
    blob.attrs = {"data-source": "traced"}
    blob.points = _moved(ex, 1, np.array([[1, 0, traced_at], [0, 1, 0], [0, 0, 1]], float))
    blob.fill = torch.tensor([*[int(traced_colour[k:k + 2], 16) / 255 for k in (1, 3, 5)], 1.0])
    spot = aligned.paths[2]
    spot.id = "traced1"
    spot.attrs = {"data-source": "traced"}
    free = ex.clone()
    bent = _moved(ex, 1, np.array([[1, 0, 20.0], [0, 1, 0], [0, 0, 1]], float))
    bent[0] += torch.tensor([0.8, -0.5])  # what a free run's image gradient does to a point
    free.paths[1].points = bent
    off = np.array([[1, 0, 25.0], [0, 1, 0], [0, 0, 1]], float)
    free.paths[2].points = _moved(ex, 2, off)  # off its region
    return ex, aligned, free


def test_similarity_onto_recovers_a_known_similarity() -> None:
    rng = np.random.default_rng(3)
    src = rng.normal(size=(12, 2)) * 10
    th, k = 0.7, 1.6
    r = k * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    dst = src @ r.T + np.array([5.0, -2.0])
    assert np.allclose(similarity_onto(src, dst), dst, atol=1e-9)
    mirrored = src * np.array([-1.0, 1.0])  # a mirror is not a similarity: the fit is a compromise
    assert np.abs(similarity_onto(src, mirrored) - mirrored).max() > 1.0


def test_a_left_out_path_that_lands_on_a_traced_region_replaces_it() -> None:
    ex, aligned, free = _scenes()
    assert left_out(aligned, ex) == [1, 2]
    merged, found = reclaim(aligned, free, ex, width=100, height=100)
    assert [(r.path_id, r.replaced) for r in found] == [("eye", "traced0")]
    assert found[0].iou > 0.9
    q = merged.paths[1]  # the traced blob's place in the layer order
    assert q.id == "eye" and q.attrs["data-source"] == "exemplar:eye"
    assert q.attrs["data-reclaimed"] == "traced0"
    # the exemplar shape, rigidly where the free run took it (the bend is not kept)
    want = _moved(ex, 1, np.array([[1, 0, 20.0], [0, 1, 0], [0, 0, 1]], float))
    assert torch.allclose(q.points, want, atol=0.4)
    assert merged.paths[2].id == "traced1" and [p.id for p in aligned.paths] == ["body", "traced0", "traced1"]


def test_nothing_is_reclaimed_in_another_colour_or_off_the_region() -> None:
    ex, aligned, free = _scenes(traced_colour="#c02020")
    assert reclaim(aligned, free, ex, width=100, height=100)[1] == []
    ex, aligned, free = _scenes(traced_at=35.0)  # the blob is elsewhere: the moved eye misses it
    merged, found = reclaim(aligned, free, ex, width=100, height=100)
    assert found == [] and [p.id for p in merged.paths] == ["body", "traced0", "traced1"]


def test_an_unknown_reclaim_option_is_a_clear_error() -> None:
    import pytest

    from svgshade.config import CustomizeConfig
    from svgshade.errors import InputError

    with pytest.raises(InputError, match="unknown reclaim option 'min_iuo'"):
        CustomizeConfig.from_options({"reclaim": True, "reclaim.min_iuo": 0.5})
