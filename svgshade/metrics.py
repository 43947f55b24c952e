"""The paper's evaluation metrics, defined exactly in ``docs/metrics.md``.

Vector level: Sim_s (1 − Hausdorff distance between control points, unit canvas) and Smooth (the
inverse of the mean curvature variation along the paths). Image level: Sim_cus (1 − RGB MSE against
the customized image) and Sim_exp (CLIP image cosine with the exemplar). Text level: Sim_CLIP (CLIP
text-image cosine with the prompt). The CLIP metrics are ``None`` (absent, not 0) without weights.
The paper releases no metric code; the definitions here are svgshade's, chosen to be scale-free,
reproducible and bounded, and explained in the docs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from .backends import check_backend
from .errors import InputError
from .scene import Path, Scene

if TYPE_CHECKING:
    from .models.clip import ClipModel

SAMPLES_PER_SEGMENT = 16  # polyline vertices per cubic segment for the curvature estimate
_EDGE_EPS = 1e-9  # unit-canvas length under which consecutive samples are merged
_CLOSE_EPS = 1e-6  # an open subpath whose ends are this close (unit canvas) counts as closed

METRIC_KEYS = ("sim_s", "smoothness", "sim_cus", "sim_exp", "sim_clip", "paths")


# --------------------------------------------------------------------------------------------------
# Vector level
# --------------------------------------------------------------------------------------------------


def canvas_scale(scene: Scene) -> tuple[np.ndarray, float]:
    """(origin, size) mapping user units to the unit canvas: ``(p − origin) / size``.

    ``size`` is the longer viewBox side, so that distances stay isotropic (dividing x and y by
    different sides would turn circles into ellipses) and a square viewBox maps onto [0, 1]².
    """
    x, y, w, h = scene.canvas.view_box
    if not (w > 0 and h > 0):
        raise InputError(f"the scene's viewBox {scene.canvas.view_box} has no area")
    return np.array([x, y], dtype=np.float64), float(max(w, h))


def control_points(scene: Scene) -> np.ndarray:
    """Every control point of every path (handles included), unit canvas, [N, 2] float64."""
    origin, size = canvas_scale(scene)
    pts = [p.points.detach().cpu().double().numpy().reshape(-1, 2) for p in scene.paths]
    if not pts:
        return np.zeros((0, 2))
    return (np.concatenate(pts) - origin) / size


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two finite point sets (exact, all pairs).

    Brute force in blocks rather than scipy's k-d tree: emoji have hundreds to a few thousand
    control points (a few million pairs), and importing ``scipy.spatial`` alone took 0.5-0.9 s of
    every ``customize`` run; the values are the same (tests compare with scipy)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0 or len(b) == 0:
        raise InputError("the Hausdorff distance needs two non-empty point sets")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise InputError("control points are not finite")
    return float(np.sqrt(max(_directed_sq(a, b), _directed_sq(b, a))))


def _directed_sq(a: np.ndarray, b: np.ndarray, block_pairs: int = 1 << 20) -> float:
    """max over ``a`` of the squared distance to the nearest point of ``b`` (blocks of about 1M
    pairs: three float64 temporaries of 8 MB each)."""
    step = max(1, block_pairs // len(b))
    worst = 0.0
    for i in range(0, len(a), step):
        x = a[i:i + step]
        dx = x[:, None, 0] - b[None, :, 0]
        dy = x[:, None, 1] - b[None, :, 1]
        worst = max(worst, float((dx * dx + dy * dy).min(axis=1).max()))
    return worst


def shape_similarity(exemplar: Scene, result: Scene) -> float:
    """Sim_s = 1 − Hausdorff(control points of exemplar, control points of result), unit canvas."""
    for name, s in (("exemplar", exemplar), ("result", result)):
        if not s.paths:
            raise InputError(f"the {name} SVG has no paths")
    return 1.0 - hausdorff(control_points(exemplar), control_points(result))


_T = np.arange(SAMPLES_PER_SEGMENT, dtype=np.float64) / SAMPLES_PER_SEGMENT
_BERNSTEIN = np.stack([(1 - _T) ** 3, 3 * (1 - _T) ** 2 * _T, 3 * (1 - _T) * _T**2, _T**3], axis=1)  # [N, 4]


def _subpath_polylines(path: Path, origin: np.ndarray, size: float) -> list[tuple[np.ndarray, bool, int]]:
    """Each subpath sampled uniformly in t on every cubic segment: (vertices [M, 2], closed, segments)."""
    pts = (path.points.detach().cpu().double().numpy().reshape(-1, 2) - origin) / size
    if not np.isfinite(pts).all():
        name = f"path {path.id!r}" if path.id else "a path"
        raise InputError(f"{name} has non-finite control points")
    idx, spans = path.cubic_index(close_open=False)
    if idx.numel() == 0:
        return []
    cubics = pts[idx.numpy()]  # [S, 4, 2]
    out = []
    for (first, count, is_open), off in zip(spans, path.subpath_offsets(), strict=True):
        if count == 0:
            continue
        seg = cubics[first:first + count]
        verts = np.einsum("nk,skd->snd", _BERNSTEIN, seg).reshape(-1, 2)
        closed = not is_open
        if is_open:
            end = seg[-1, 3]
            if np.linalg.norm(end - pts[off]) <= _CLOSE_EPS:
                closed = True  # drawn back to its start without Z: the join is a real join
            else:
                verts = np.vstack([verts, end])
        out.append((verts, closed, count))
    return out


def curvature_variation_terms(verts: np.ndarray, closed: bool) -> np.ndarray:
    """|κ_{i+1} − κ_i| · e_i for consecutive polyline vertices (dimensionless).

    κ_i = 2 θ_i / (e_{i−1} + e_i) is the discrete curvature at vertex i (θ_i its signed turning
    angle, e the edge lengths); multiplying the change of κ across edge i by e_i makes every term
    invariant to scale, rotation and translation. A corner of angle φ between straight runs
    contributes 2|φ| in total; a circle contributes 0.
    """
    v = np.asarray(verts, dtype=np.float64)
    ring = np.vstack([v, v[:1]]) if closed else v
    d = np.diff(ring, axis=0)
    e = np.linalg.norm(d, axis=1)
    keep = e > _EDGE_EPS  # merge coincident samples (zero-length handles, degenerate segments)
    d, e = d[keep], e[keep]
    if closed:
        if len(e) < 3:
            return np.zeros(0)
        dp, ep = np.roll(d, 1, axis=0), np.roll(e, 1)
        theta = np.arctan2(dp[:, 0] * d[:, 1] - dp[:, 1] * d[:, 0], (dp * d).sum(axis=1))
        kappa = 2.0 * theta / (ep + e)  # at the vertex where edge i starts
        return np.abs(np.roll(kappa, -1) - kappa) * e
    if len(e) < 3:
        return np.zeros(0)
    dp, dn = d[:-1], d[1:]
    theta = np.arctan2(dp[:, 0] * dn[:, 1] - dp[:, 1] * dn[:, 0], (dp * dn).sum(axis=1))
    kappa = 2.0 * theta / (e[:-1] + e[1:])  # at interior vertices 1..M-2
    return np.abs(np.diff(kappa)) * e[1:-1]


def path_curvature_variation(path: Path, scene: Scene) -> float | None:
    """Curvature variation per cubic segment: the sum of the terms over the path's sampled outline
    divided by its number of segments (subpaths too short to have a curvature are left out of
    both). None when no subpath has one."""
    origin, size = canvas_scale(scene)
    total, segments = 0.0, 0
    for verts, closed, n in _subpath_polylines(path, origin, size):
        terms = curvature_variation_terms(verts, closed)
        if len(terms):
            total += float(terms.sum())
            segments += n
    return total / segments if segments else None


def smoothness(scene: Scene) -> float | None:
    """Smooth = 1 / (1 + mean over paths of their curvature variation per segment), in (0, 1].

    None when no path has an outline long enough to have a curvature (fewer than 3 distinct
    samples).
    """
    values = [path_curvature_variation(p, scene) for p in scene.paths]
    values = [v for v in values if v is not None]
    if not values:
        return None
    return 1.0 / (1.0 + float(np.mean(values)))


# --------------------------------------------------------------------------------------------------
# Image level
# --------------------------------------------------------------------------------------------------


def image_to_rgb(image: Any, name: str = "image") -> np.ndarray:
    """An image as float64 RGB [H, W, 3] in [0, 1], composited over white.

    Accepts uint8 (0-255) or float (0-1) arrays or tensors, [H, W], [H, W, 3] or [H, W, 4]
    (straight alpha: rgb·a + (1 − a)).
    """
    if isinstance(image, torch.Tensor):
        image = image.detach().cpu().numpy()
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[..., None].repeat(3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4) or a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError(f"{name} must be [H, W], [H, W, 3] or [H, W, 4], got shape {a.shape}")
    if a.dtype == np.uint8:
        a = a.astype(np.float64) / 255.0
    elif a.dtype == np.uint16:
        a = a.astype(np.float64) / 65535.0
    elif np.issubdtype(a.dtype, np.floating):
        a = a.astype(np.float64)
    else:
        raise InputError(f"{name} must be uint8, uint16 or float, got {a.dtype}")
    if not np.isfinite(a).all():
        raise InputError(f"{name} has non-finite values")
    a = np.clip(a, 0.0, 1.0)
    if a.shape[2] == 1:
        a = a.repeat(3, axis=2)
    if a.shape[2] == 4:
        alpha = a[..., 3:4]
        a = a[..., :3] * alpha + (1.0 - alpha)
    return a


def render_rgb(scene: Scene, width: int, height: int, backend: str = "shader") -> np.ndarray:
    """The scene rendered over white with ``svgshade.render``, float64 RGB [H, W, 3]."""
    from . import render

    with torch.no_grad():
        img = render(scene, int(width), int(height), background="white", backend=backend)
    return image_to_rgb(img, "the rendered image")


def customized_similarity(result: Scene, target: Any, backend: str = "shader") -> float:
    """Sim_cus = 1 − MSE over pixels and RGB channels, result rendered at the target's size."""
    tgt = image_to_rgb(target, "the target image")
    h, w = tgt.shape[:2]
    out = render_rgb(result, w, h, backend)
    return 1.0 - float(np.mean((out - tgt) ** 2))


def clip_render(scene: Scene, size: int, backend: str = "shader") -> torch.Tensor:
    """The scene at ``size`` on its longer side, letterboxed with white to size², [1, 3, S, S].

    Letterboxing keeps all of a non-square drawing in CLIP's centre crop.
    """
    _, _, vw, vh = scene.canvas.view_box
    m = max(vw, vh)
    w, h = max(1, round(size * vw / m)), max(1, round(size * vh / m))
    rgb = render_rgb(scene, w, h, backend)
    canvas = np.ones((size, size, 3))
    top, left = (size - h) // 2, (size - w) // 2
    canvas[top:top + h, left:left + w] = rgb
    return torch.from_numpy(canvas).float().permute(2, 0, 1).unsqueeze(0)


def clip_similarities(exemplar: Scene, result: Scene, clip: ClipModel, prompt: str | None = None,
                      size: int = 224, backend: str = "shader") -> tuple[float, float | None]:
    """(Sim_exp, Sim_CLIP): CLIP cosines exemplar↔result and prompt↔result (None without prompt)."""
    ex = clip_render(exemplar, size, backend)
    res = clip_render(result, size, backend)
    with torch.no_grad():
        sim_exp = float(clip.image_image_similarity(ex, res)[0, 0])
        sim_clip = None if not prompt else float(clip.image_text_similarity(res, [prompt])[0, 0])
    return sim_exp, sim_clip


def compute_metrics(exemplar: Scene, result: Scene, target: np.ndarray, *, prompt: str | None = None,
                    clip: ClipModel | None = None, size: int = 224, backend: str = "shader"
                    ) -> dict[str, float | None]:
    """All metrics of one result: sim_s, smoothness, sim_cus, sim_exp, sim_clip, paths.

    ``target`` is the customized image (uint8 or float, RGB or RGBA); ``size`` is the CLIP render
    size. ``sim_exp`` and ``sim_clip`` are None without ``clip`` (and ``sim_clip`` without a prompt).
    """
    if size < 16:
        raise InputError(f"size must be at least 16, got {size}")
    check_backend(backend)
    out: dict[str, float | None] = {
        "sim_s": shape_similarity(exemplar, result),
        "smoothness": smoothness(result),
        "sim_cus": customized_similarity(result, target, backend),
        "sim_exp": None,
        "sim_clip": None,
        "paths": float(len(result.paths)),
    }
    if clip is not None:
        out["sim_exp"], out["sim_clip"] = clip_similarities(exemplar, result, clip, prompt, size, backend)
    return out
