"""Residual repair (svgshade/optimize/repair.py): a part the alignment missed comes back as a
traced path in the right layer slot; a target the scene already matches gets nothing. The repair
is on by default (``CustomizeConfig.repair.enabled``, ``svgshade customize --no-repair`` turns it off)."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import torch

import svgshade
from svgshade.config import CustomizeConfig
from svgshade.errors import InputError
from svgshade.evaluation.degrade import degrade
from svgshade.geometry import mask_iou, path_mask, pixel_affine
from svgshade.lab import to_lab
from svgshade.optimize.repair import RepairConfig, noise_threshold, repair
from svgshade.pipeline import customize

pytestmark = pytest.mark.usefixtures("one_thread")

FACE = '<circle id="face" cx="18" cy="18" r="16" fill="#FFCC4D"/>'
# the case: a near-white part on the coloured face, its lower edge the figure's outline
PALE = '<path id="pale" d="M 2.7 23 L 33.3 23 A 16 16 0 0 1 2.7 23 Z" fill="#F5F8FA"/>'
EYES = ('<ellipse id="e1" cx="12" cy="13" rx="2" ry="3" fill="#664500"/>'
        '<ellipse id="e2" cx="24" cy="13" rx="2" ry="3" fill="#664500"/>')
S = 224


def _svg(*parts: str) -> svgshade.Scene:
    return svgshade.load_svg(('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 36 36">'
                              + "".join(parts) + "</svg>").encode())


def _rgb(scene: svgshade.Scene, size: int = S) -> np.ndarray:
    return svgshade.render(scene, size, size, background=(1, 1, 1), backend="reference")[..., :3].numpy()


def _degraded(scene: svgshade.Scene, seed: int = 3) -> np.ndarray:
    """tools/eval.py's target: a 512 px render, blurred, jittered, noisy, JPEG-ed."""
    return degrade((_rgb(scene, 512) * 255 + 0.5).astype(np.uint8), seed).astype(np.float32) / 255.0


def _at(img: np.ndarray, size: int = S) -> np.ndarray:
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)


def _repaired(scene: svgshade.Scene) -> list[svgshade.Path]:
    return [p for p in scene.paths if (p.attrs or {}).get("data-repair")]


def test_pale_part_touching_the_outline_is_recovered_above_the_face() -> None:
    full, missing = _svg(FACE, PALE, EYES), _svg(FACE, EYES)
    out, entries = repair(missing, _rgb(missing), _at(_degraded(full)))
    assert len(entries) == 1 and [p.id for p in out.paths] == ["face", "repair0", "e1", "e2"]
    a = pixel_affine(full, S, S)
    (new,) = _repaired(out)
    assert mask_iou(path_mask(new, S, S, a), path_mask(full.paths[1], S, S, a)) >= 0.85
    # its colour is the pale part's as the degraded image shows it (not the face's)
    pale_px = cv2.erode(path_mask(full.paths[1], S, S, a).astype(np.uint8), np.ones((5, 5))).astype(bool)
    seen = np.median(to_lab(_at(_degraded(full)))[pale_px], axis=0)
    got = to_lab(new.fill[:3].numpy()[None, None])[0, 0]
    assert np.linalg.norm(got - seen) < 3.0
    assert entries[0]["above"] == "face" and "no path of its colour" in entries[0]["why"]


def _fitted(scene: svgshade.Scene, target: np.ndarray) -> svgshade.Scene:
    """``scene`` with each fill set to the image's median colour where the path shows (what the
    optimizer's colour steps reach): the image then differs from its render by noise only."""
    out = scene.clone()
    a = pixel_affine(out, S, S)
    top = np.full((S, S), -1)
    for k, p in enumerate(out.paths):
        top[path_mask(p, S, S, a)] = k
    for k, p in enumerate(out.paths):
        own = cv2.erode((top == k).astype(np.uint8), np.ones((3, 3))).astype(bool)
        p.fill = torch.tensor([*np.median(target[own], axis=0), 1.0], dtype=torch.float32)
    return out


def test_noise_only_target_gets_nothing_and_the_threshold_is_what_decides() -> None:
    target = _at(_degraded(_svg(FACE, PALE, EYES)))
    full = _fitted(_svg(FACE, PALE, EYES), target)
    out, entries = repair(full, _rgb(full), target)
    assert entries == [] and len(out.paths) == len(full.paths)
    # the same residual read with no noise allowance does add paths: the estimate decides
    _, loose = repair(full, _rgb(full), target, {"noise_k": 0.0, "floor": 0.5, "open_px": 0})
    assert loose


def test_noise_threshold_ignores_the_part_it_should_find() -> None:
    rng = np.random.default_rng(0)
    noise = np.abs(rng.normal(0, 1.0, 8000))
    part = np.full(2000, 40.0)  # a fifth of the figure is a missing part
    thr = noise_threshold(np.concatenate([noise, part]), floor=0.0, k=6.0)
    assert thr < 10.0 < 40.0
    assert noise_threshold(noise, floor=2.3, k=6.0) >= 2.3


def test_part_removed_from_the_alignment_comes_back(shared_data) -> None:
    """A real alignment (grinning -> big eyes, a built-part pair) with one reused path deleted
    on purpose: the repair traces its region back, above the face it sits on."""
    from svgshade.align.align import align

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ex = svgshade.load_svg(shared_data / "twemoji/1f600.svg")
        tg = svgshade.load_svg(shared_data / "twemoji/1f603.svg")
    target = _degraded(tg, seed=4)
    aligned, _ = align(ex, target, size=S, backend="reference")
    a = pixel_affine(aligned, S, S)
    areas = [int(path_mask(p, S, S, a).sum()) for p in aligned.paths]
    # the largest part that is not the bottom layer (the face)
    k = max(range(1, len(aligned.paths)), key=lambda i: areas[i])
    gone = path_mask(aligned.paths[k], S, S, a)
    cut = aligned.clone()
    del cut.paths[k]
    out, entries = repair(cut, _rgb(cut), _at(target))
    news = _repaired(out)
    assert news, "the removed part was not traced back"
    best = max(news, key=lambda p: mask_iou(path_mask(p, S, S, a), gone))
    assert mask_iou(path_mask(best, S, S, a), gone) >= 0.6
    assert next(i for i, p in enumerate(out.paths) if p is best) >= 1  # above the face, not under it


def test_customize_repairs_instead_of_repainting_the_face(glr, tmp_path) -> None:
    """End to end: the aligned Scene lacks the pale part; with the repair the face keeps its
    colour and the part is drawn; a resumed run takes the repair back from the work folder."""
    full, missing = _svg(FACE, PALE, EYES), _svg(FACE, EYES)
    img = _degraded(full)
    config = CustomizeConfig.from_options({"repair": True, "iterations": 80, "size": 128, "backend": "shader",
                                           "progress": False, "metrics": False, "checkpoint_every": 0,
                                           "work": tmp_path / "w"})
    res = customize(missing, img, config, initial=missing)
    assert [e["path_id"] for e in res.report["repaired"]] == ["repair0"]
    assert [p.id for p in res.scene.paths] == ["face", "repair0", "e1", "e2"]
    a = pixel_affine(full, 128, 128)
    face_only = path_mask(full.paths[0], 128, 128, a) & ~path_mask(full.paths[1], 128, 128, a)
    for e in full.paths[2:]:
        face_only &= ~path_mask(e, 128, 128, a)
    face_only = cv2.erode(face_only.astype(np.uint8), np.ones((5, 5))).astype(bool)
    want = np.median(to_lab(_at(img, 128))[face_only], axis=0)
    got = to_lab(res.scene.paths[0].fill[:3].detach().numpy()[None, None])[0, 0]
    assert np.linalg.norm(got - want) < 4.0  # without the repair it is repainted paler
    again = customize(missing, img, config, initial=missing)
    assert "repair" not in again.report["timings"] and again.report["repaired"] == res.report["repaired"]
    for p, q in zip(again.scene.paths, res.scene.paths, strict=True):
        assert p.id == q.id and torch.allclose(p.points, q.points, atol=1e-5)


def test_nothing_to_repair_ends_exactly_where_the_plain_run_ends() -> None:
    """Where the probe adds nothing the run goes on from its checkpoint: same result as without."""
    full = _svg(FACE, PALE, EYES)
    img = _degraded(full)
    kw = dict(iterations=12, size=48, backend="reference", progress=False, metrics=False)
    on = customize(full, img, CustomizeConfig(**kw, repair=RepairConfig(enabled=True)), initial=full)
    off = customize(full, img, CustomizeConfig(**kw, repair=RepairConfig(enabled=False)), initial=full)
    assert off.report["repaired"] == [] and "repair" not in off.report["timings"]
    assert on.report["repaired"] == [] and "repair" in on.report["timings"]
    # all 12 iterations ran; the loop's step timings cover the 12 - round(0.3 * 12) after the probe
    timed = on.report["timings"]["optimize"]
    assert timed["iterations_run"] == 12 and timed["iterations_timed"] == 8
    assert "iterations_timed" not in off.report["timings"]["optimize"]
    for p, q in zip(on.scene.paths, off.scene.paths, strict=True):
        assert torch.equal(p.points, q.points) and torch.equal(p.fill, q.fill)


def test_repair_options_by_name_and_unknown_ones_are_input_errors() -> None:
    assert CustomizeConfig().repair.enabled is True  # on by default (docs/repair.md, measured)
    assert CustomizeConfig.from_options({"repair": False}).repair.enabled is False
    cfg = CustomizeConfig.from_options({"repair": "true", "repair.at": "0.5", "repair.max_paths": "2"})
    assert cfg.repair == RepairConfig(enabled=True, at=0.5, max_paths=2)
    with pytest.raises(InputError, match="unknown repair option 'treshold'"):
        CustomizeConfig.from_options({"repair.treshold": 3})
    with pytest.raises(InputError, match="repair.rounds"):
        CustomizeConfig.from_options({"repair.rounds": "two"})


# a zigzag crack from the top of the face to its bottom, 2 units wide, in the background's white
CRACK = '<path d="M 17 0 L 21 10 L 15 20 L 20 36 L 22 36 L 17.5 20 L 23.5 10 L 19 0 Z" fill="#FFFFFF"/>'


def test_a_crack_through_a_path_is_cut_out_of_it() -> None:
    """The image shows background deep inside the face: the repair cuts it out of the face's
    outline (a closed path cannot be carved into a crack by the optimizer), and nothing else."""
    face, cracked = _svg(FACE), _svg(FACE, CRACK)
    out, entries = repair(face, _rgb(face), _at(_degraded(cracked)))
    assert len(entries) == 1 and entries[0]["cut"] and entries[0]["path_id"] == "face"
    assert [p.id for p in out.paths] == ["face"] and out.paths[0].attrs["data-repair"] == "cut"
    a = pixel_affine(face, S, S)
    want = (_rgb(cracked)[..., 2] < 0.6)  # the face's pixels (#FFCC4D's blue is low), not the crack
    got = path_mask(out.paths[0], S, S, a)
    assert mask_iou(got, want) >= 0.95
    crack = path_mask(cracked.paths[1], S, S, a) & path_mask(face.paths[0], S, S, a)
    crack = cv2.erode(crack.astype(np.uint8), np.ones((3, 3))).astype(bool)
    assert got[crack].mean() < 0.05
    assert face.paths[0].attrs.get("data-repair") is None  # the input Scene is left as it was


def test_a_path_only_too_large_is_not_cut() -> None:
    """A face 2 units too large leaves a band of background along its rim: as thick as it is
    deep, it is the optimizer's to shrink, and the repair cuts nothing."""
    big, small = _svg(FACE), _svg(FACE.replace('r="16"', 'r="14"'))
    out, entries = repair(big, _rgb(big), _at(_degraded(small)))
    assert entries == [] and out.paths[0].attrs.get("data-repair") is None
    off, none = repair(_svg(FACE), _rgb(_svg(FACE)), _at(_degraded(_svg(FACE, CRACK))), {"max_cuts": 0})
    assert none == [] and off.paths[0].attrs.get("data-repair") is None


def test_difference_takes_the_hole_out_of_the_outline() -> None:
    """A square minus a bar that crosses its edge: what is left is the square's area less the
    overlap, drawn as the square's pixels outside the bar (pixel masks of both, at 224²)."""
    from svgshade.optimize.repair import difference

    sq = _svg('<rect x="6" y="6" width="24" height="24" fill="#3366CC"/>')
    bar = _svg('<rect x="15" y="0" width="6" height="20" fill="#000000"/>')
    out = difference(sq.paths[0], bar.paths[0])
    assert out is not None and out.attrs["data-repair"] == "cut"
    assert torch.equal(out.fill, sq.paths[0].fill) and out.fill is not sq.paths[0].fill
    a = pixel_affine(sq, S, S)
    got = path_mask(out, S, S, a)
    want = path_mask(sq.paths[0], S, S, a) & ~path_mask(bar.paths[0], S, S, a)
    assert mask_iou(got, want) > 0.98
    assert difference(bar.paths[0], sq.paths[0]) is not None  # the bar's part above the square
    assert difference(sq.paths[0], _svg('<rect x="0" y="0" width="36" height="36"/>').paths[0]) is None


def test_a_crack_showing_the_path_beneath_is_cut_out_of_the_one_on_top() -> None:
    """The crack shows the colour of the path beneath the face (openmoji's broken heart: the
    outline's black under the fill): the face alone is cut, and the path beneath then shows."""
    under = '<circle id="under" cx="18" cy="18" r="16" fill="#222222"/>'
    scene = _svg(under, FACE)
    cracked = _svg(FACE, CRACK.replace("#FFFFFF", "#222222"))
    out, entries = repair(scene, _rgb(scene), _at(_degraded(cracked)))
    assert len(entries) == 1 and entries[0]["cut"] and entries[0]["path_id"] == "face"
    assert [p.attrs.get("data-repair") for p in out.paths] == [None, "cut"]
    a = pixel_affine(scene, S, S)
    crack = path_mask(cracked.paths[1], S, S, a) & path_mask(scene.paths[1], S, S, a)
    crack = cv2.erode(crack.astype(np.uint8), np.ones((3, 3))).astype(bool)
    assert path_mask(out.paths[1], S, S, a)[crack].mean() < 0.05
    assert np.abs(_rgb(out) - _rgb(cracked)).max(-1)[crack].mean() < 0.05
