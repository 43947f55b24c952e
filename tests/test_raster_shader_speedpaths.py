"""The speed paths of the shader backward give the same gradients as the paths they replace.

Why: ``gl_backward`` picks, per call, between variants that must agree: pass 2 recomputing
coverage (default) or reading pass 1's cache (``COV_CACHE_BYTES``), and running without the
snap shift when no line moves (``SKIP_UNMOVED_SNAP``). Each test runs both variants on the same
fused frame and compares line / colour / width gradients; a variant that drifts fails.
"""

from __future__ import annotations

import numpy as np
import pytest

from svgshade.raster import gl, gl_backward


def scene(seed: int, n: int, size: int, *, integer: bool = False, strokes: bool = True):
    """Closed random cubic paths (every other one stroked, some evenodd), as packed arrays."""
    rng = np.random.default_rng(seed)
    cubics, seg_item, seg_flags, items, color, width = [], [], [], [], [], []
    for p in range(n):
        k = int(rng.integers(3, 7))
        pts = rng.uniform(-4, size + 4, (3 * k, 2))
        if integer:
            pts = np.round(pts * 2) / 2  # every coordinate on a multiple of 1/2 px
        fill = len(items)
        items.append([int(rng.integers(0, 2)), -1, 0, p])  # nonzero / evenodd fill
        color.append([*rng.uniform(0, 1, 3), rng.uniform(0.4, 1.0)])
        width.append(0.0)
        stroked = strokes and p % 2 == 0
        if stroked:
            items.append([2, -1, int(rng.integers(0, 3)), p])
            color.append([*rng.uniform(0, 1, 3), rng.uniform(0.4, 1.0)])
            width.append(float(rng.uniform(0.5, 5)))
        for j in range(k):
            q = np.concatenate([pts[3 * j:3 * j + 3], pts[(3 * j + 3) % (3 * k)][None]]).ravel()
            for it in ([fill, fill + 1] if stroked else [fill]):
                cubics.append(q)
                seg_item.append(it)
                seg_flags.append(0)
    return (np.array(cubics, np.float32), np.array(seg_flags, np.int32), np.array(seg_item, np.int32),
            np.array(items, np.int32), np.array(color, np.float32), np.array(width, np.float32),
            np.zeros((0, 96), np.float32), size, size)


def both(glr: gl.GLRasterizer, args, monkeypatch, name: str, a, b) -> tuple[dict, dict]:
    img, frame = glr.forward(*args)
    g = np.random.default_rng(7).standard_normal(img.shape).astype(np.float32)
    monkeypatch.setattr(gl_backward, name, a)
    out_a = gl_backward.backward_frame(glr, frame, g)
    monkeypatch.setattr(gl_backward, name, b)
    out_b = gl_backward.backward_frame(glr, frame, g)
    return out_a, out_b


def close(a: dict, b: dict, tol: float) -> None:
    for k in ("grad_lines", "grad_color", "grad_width"):
        x, y = np.asarray(a[k], np.float64), np.asarray(b[k], np.float64)
        assert np.all(np.isfinite(x)), k
        err = np.linalg.norm(x - y) / (np.linalg.norm(y) + 1e-9)
        assert err < tol, (k, err)


@pytest.mark.parametrize("no_atomics", ["0", "1"])
def test_recomputed_coverage_equals_cached(glr, monkeypatch, no_atomics):
    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", str(1 - int(no_atomics)))
    args = scene(1, 12, 80)
    recomputed, cached = both(glr, args, monkeypatch, "COV_CACHE_BYTES", 0, 1 << 30)
    assert np.abs(cached["grad_lines"]).max() > 0
    close(recomputed, cached, 1e-6)


@pytest.mark.parametrize("integer", [False, True])
def test_skipping_the_identity_snap_changes_nothing(glr, monkeypatch, integer):
    """Random coordinates: no line moves, the skipped snap gives the same gradients as running it.
    Half-pixel coordinates: lines move, so the skip must not engage (same gradients again, and
    different from a backward that never snaps, which the twin's contract forbids)."""
    if gl_backward.snap_shift() is None:
        pytest.skip("the twin defines no snap shift")
    args = scene(2, 10, 64, integer=integer)
    skipped, full = both(glr, args, monkeypatch, "SKIP_UNMOVED_SNAP", True, False)
    close(skipped, full, 1e-6)
    if integer:
        img, frame = glr.forward(*args)
        g = np.random.default_rng(7).standard_normal(img.shape).astype(np.float32)
        monkeypatch.setattr(gl_backward, "snap_shift", lambda: None)
        unsnapped = gl_backward.backward_frame(glr, frame, g)
        diff = np.abs(np.asarray(unsnapped["grad_lines"]) - np.asarray(full["grad_lines"])).max()
        assert diff > 1e-4  # the snap really ran on this scene
