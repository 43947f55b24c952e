"""The GLSL backward stage (``shaders/backward.comp`` + ``reduce.comp``) against the numpy twin,
finite differences of the shader forward, and itself (fast vs fallback reduction, cache on/off).

Why the comparisons are made on control points: a single line's endpoint gradient is not a
smooth function. Moving one endpoint of one line opens the outline, so for a fully covered pixel
right of that endpoint the winding number leaves 1 and the kink of cov = min(|acc|, 1) decides
the value; f32 (shader) and f64 (twin) rounding of acc = 1 ± 1e-7 then pick different sides. Those
contributions cancel exactly between the two lines that share the endpoint, so gradients w.r.t.
the path's points (lines → cubics by Bernstein weights at line_t → shared points) are well
defined, and that is what is compared.

Error measure (``rel_err``): ||a − b||₂ / (||b||₂ + 1e-6), the norm-based relative error with a
1e-6 absolute floor (so an all-zero reference does not divide by zero).
"""

from __future__ import annotations

import numpy as np
import pytest

from svgshade.raster import gl, gl_backward
from svgshade.raster.backward import backward as twin_backward
from svgshade.raster.binning import binning as twin_binning
from svgshade.raster.tessellate import tessellate as twin_tessellate


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    return float(np.linalg.norm(a - b) / (np.linalg.norm(b) + 1e-6))


class Scene:
    """Draw items built from shared control points (so gradients can be taken per point)."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self.points: list[np.ndarray] = []
        self.n_points = 0
        self.cubic_idx: list[np.ndarray] = []
        self.seg_item: list[int] = []
        self.seg_flags: list[int] = []
        self.items: list[list[int]] = []
        self.color: list[list[float]] = []
        self.width_: list[float] = []
        self.paints = np.zeros((0, 96), np.float32)

    def _add_points(self, pts: np.ndarray) -> int:
        base = self.n_points
        self.points.append(np.asarray(pts, np.float64).reshape(-1, 2))
        self.n_points += len(self.points[-1])
        return base

    def fill(self, pts: np.ndarray, color, evenodd: bool = False, paint: int = -1) -> None:
        """A closed path through 3k points (segment j = points 3j .. 3j+3, wrapping)."""
        k = len(pts) // 3
        base = self._add_points(pts)
        item = len(self.items)
        for j in range(k):
            self.cubic_idx.append(base + np.array([3 * j, 3 * j + 1, 3 * j + 2, (3 * j + 3) % (3 * k)]))
            self.seg_item.append(item)
            self.seg_flags.append(0)
        self.items.append([1 if evenodd else 0, paint, 0, item])
        self.color.append(list(color))
        self.width_.append(0.0)

    def stroke(self, pts: np.ndarray, color, width: float, cap: int, closed: bool = False) -> None:
        """An open (3k+1 points) or closed (3k points) stroked path; cap 0 butt, 1 round, 2 square."""
        n = len(pts)
        k = n // 3
        base = self._add_points(pts)
        item = len(self.items)
        for j in range(k):
            last = 3 * j + 3 if not closed else (3 * j + 3) % n
            self.cubic_idx.append(base + np.array([3 * j, 3 * j + 1, 3 * j + 2, last]))
            self.seg_item.append(item)
            flags = 0 if closed else (1 if j == 0 else 0) | (2 if j == k - 1 else 0)
            self.seg_flags.append(flags)
        self.items.append([2, -1, cap, item])
        self.color.append(list(color))
        self.width_.append(float(width))

    # ---- arrays
    def point_array(self) -> np.ndarray:
        return np.concatenate(self.points) if self.points else np.zeros((0, 2))

    def cubics(self, pts: np.ndarray | None = None) -> np.ndarray:
        p = self.point_array() if pts is None else pts
        if not self.cubic_idx:
            return np.zeros((0, 8))
        return p[np.array(self.cubic_idx)].reshape(-1, 8)

    def arrays(self, dtype=np.float32) -> dict[str, np.ndarray]:
        return {
            "seg_flags": np.array(self.seg_flags, np.int32).reshape(-1),
            "seg_item": np.array(self.seg_item, np.int32).reshape(-1),
            "items": np.array(self.items, np.int32).reshape(-1, 4),
            "item_color": np.array(self.color, dtype).reshape(-1, 4),
            "item_width": np.array(self.width_, dtype).reshape(-1),
            "paints": self.paints,
        }

    def stages(self, pts: np.ndarray | None = None, dtype=np.float32):
        """Twin tessellate + binning: (tess, binned, arrays) for this scene."""
        a = self.arrays(dtype)
        tess = twin_tessellate(self.cubics(pts).astype(dtype), a["seg_flags"], self.width, self.height)
        binned = twin_binning(tess["lines"], tess["line_seg"], tess["line_flags"], a["seg_item"],
                              a["items"], a["item_width"], self.width, self.height)
        return tess, binned, a

    def to_points(self, grad_lines: np.ndarray, tess: dict[str, np.ndarray]) -> np.ndarray:
        """Line endpoint gradients → control point gradients (Bernstein weights at line_t)."""
        n_seg = len(self.cubic_idx)
        g = np.zeros((n_seg, 4, 2))
        gl_ = np.asarray(grad_lines, np.float64)
        for end in (0, 1):
            t = np.asarray(tess["line_t"], np.float64)[:, end]
            b = np.stack([(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t ** 2, t ** 3], 1)
            np.add.at(g, np.asarray(tess["line_seg"]), b[:, :, None] * gl_[:, None, 2 * end:2 * end + 2])
        out = np.zeros((self.n_points, 2))
        if n_seg:
            np.add.at(out, np.array(self.cubic_idx).ravel(), g.reshape(-1, 2))
        return out


def blob(rng: np.random.Generator, cx: float, cy: float, r: float, k: int) -> np.ndarray:
    """3k points of a star-shaped closed curve around (cx, cy)."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, 3 * k))
    rad = r * rng.uniform(0.35, 1.0, 3 * k)
    return np.stack([cx + np.cos(ang) * rad, cy + np.sin(ang) * rad], 1)


def random_scene(seed: int, n: int, w: int, h: int, *, strokes: float = 0.0, evenodd: float = 0.3,
                 opaque: float = 0.25, wild: bool = False) -> Scene:
    """n paths: fills (nonzero / evenodd) and open strokes with every cap, some layers opaque."""
    rng = np.random.default_rng(seed)
    sc = Scene(w, h)
    for _ in range(n):
        k = int(rng.integers(3, 7))
        a = 1.0 if rng.random() < opaque else float(rng.uniform(0.3, 0.95))
        col = [*rng.uniform(0, 1, 3), a]
        if rng.random() < strokes:
            pts = rng.uniform([0, 0], [w, h], (3 * k + 1, 2))
            if not wild:
                c = rng.uniform([0, 0], [w, h])
                pts = c + rng.normal(0, w / 6, (3 * k + 1, 2))
            sc.stroke(pts, col, float(rng.uniform(0.4, 7.0)), int(rng.integers(0, 3)))
        else:
            if wild:
                pts = rng.uniform(-4, [w + 4, h + 4], (3 * k, 2))
            else:
                pts = blob(rng, *rng.uniform([0, 0], [w, h]), float(rng.uniform(5, w / 2.5)), k)
            sc.fill(pts, col, evenodd=bool(rng.random() < evenodd))
    return sc


def grad_image(seed: int, w: int, h: int) -> np.ndarray:
    return np.random.default_rng(1000 + seed).normal(size=(h, w, 4)).astype(np.float32)


def shader_and_twin(glr, sc: Scene, g: np.ndarray):
    tess, binned, a = sc.stages()
    args = (binned, tess["lines"], tess["line_flags"], a["items"], a["item_color"], a["item_width"],
            a["paints"], sc.width, sc.height)
    return tess, glr.backward(*args, g), twin_backward(*args, g), args


# ---------------------------------------------------------------------------------------------
# shader vs twin

CASES = [
    # (seed, paths, W, H, stroke fraction, evenodd fraction, wild)
    (0, 6, 64, 64, 0.0, 0.0, False),   # nonzero fills
    (1, 6, 64, 64, 0.0, 1.0, False),   # evenodd fills
    (2, 8, 50, 37, 0.6, 0.3, False),   # strokes with caps, partial tiles
    (3, 40, 64, 48, 0.3, 0.3, False),  # many layers
    (4, 12, 48, 48, 0.3, 0.5, True),   # self-intersecting, past the canvas edges
]


@pytest.mark.parametrize("case", CASES, ids=[f"seed{c[0]}" for c in CASES])
def test_backward_matches_twin(glr, monkeypatch, case):
    seed, n, w, h, strokes, evenodd, wild = case
    sc = random_scene(seed, n, w, h, strokes=strokes, evenodd=evenodd, wild=wild)
    g = grad_image(seed, w, h)
    for no_atomics in ("0", "1"):
        monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", str(1 - int(no_atomics)))
        tess, out, ref, _ = shader_and_twin(glr, sc, g)
        ep = rel_err(sc.to_points(out["grad_lines"], tess), sc.to_points(ref["grad_lines"], tess))
        ec = rel_err(out["grad_color"], ref["grad_color"])
        ew = rel_err(out["grad_width"], ref["grad_width"])
        assert ep < 1e-3 and ec < 1e-3 and ew < 1e-3, (no_atomics, ep, ec, ew)
        assert np.linalg.norm(ref["grad_color"]) > 1.0  # the scene does exercise the gradient
        if strokes:
            assert np.linalg.norm(ref["grad_width"]) > 1e-2


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """12 points of an axis-aligned rectangle as straight cubics (handles at 1/3, 2/3)."""
    c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    pts = []
    for i in range(4):
        a, b = np.array(c[i], float), np.array(c[(i + 1) % 4], float)
        pts += [a, a + (b - a) / 3, a + 2 * (b - a) / 3]
    return np.array(pts)


def test_backward_matches_twin_on_integer_rectangles(glr, monkeypatch):
    """Edges on pixel boundaries (the usual case in real SVGs) follow the twin, snap shift included."""
    sc = Scene(48, 48)
    sc.fill(rect(4, 16, 30, 32), [1, 0, 0, 0.7])
    sc.fill(rect(10, 8, 40, 20.5), [0, 1, 0, 0.6], evenodd=True)
    sc.fill(rect(20, 3, 44, 45), [0, 0, 1, 0.5])
    sc.stroke(rect(6, 6, 26, 40)[[0, 1, 2, 3, 4, 5, 6]], [0, 0, 0, 0.9], 2.0, 2)
    g = grad_image(3, 48, 48)
    for no_atomics in ("0", "1"):
        monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", str(1 - int(no_atomics)))
        tess, out, ref, _ = shader_and_twin(glr, sc, g)
        assert rel_err(sc.to_points(out["grad_lines"], tess), sc.to_points(ref["grad_lines"], tess)) < 1e-3
        assert rel_err(out["grad_color"], ref["grad_color"]) < 1e-3
        assert rel_err(out["grad_width"], ref["grad_width"]) < 1e-3
        # contract item 12 (snap shift): pixel-aligned edges get one-sided, non-zero gradients
        assert np.abs(sc.to_points(out["grad_lines"], tess)[:12]).max() > 1e-2


def test_fast_and_fallback_reductions_agree(glr, monkeypatch):
    """The portable slot reduction gives the float-atomics gradients within 1e-5 relative."""
    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", "1")
    if not gl.has_float_atomics():
        pytest.skip("no float atomics here: only the fallback path exists")
    sc = random_scene(7, 16, 80, 64, strokes=0.4, evenodd=0.4)
    g = grad_image(7, 80, 64)
    outs = {}
    for no_atomics in ("0", "1"):
        monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", str(1 - int(no_atomics)))
        _, outs[no_atomics], _, _ = shader_and_twin(glr, sc, g)
    for k in ("grad_lines", "grad_color", "grad_width"):
        assert rel_err(outs["1"][k], outs["0"][k]) < 1e-5, k
        assert np.linalg.norm(outs["0"][k]) > 0


def _shader_grads(glr, sc: Scene, g: np.ndarray) -> dict:
    tess, binned, a = sc.stages()
    return glr.backward(binned, tess["lines"], tess["line_flags"], a["items"], a["item_color"],
                        a["item_width"], a["paints"], sc.width, sc.height, g)


def test_reproducible_reduction_repeats_to_the_bit(glr, monkeypatch):
    """The optimizer's 200 Adam steps grow any last-bit difference into a visibly different result,
    so inside gl.reproducible() a backward must repeat exactly (float atomics, which add in the
    threads' order, never did in five tries on this scene)."""
    monkeypatch.delenv("SVGSHADE_FLOAT_ATOMICS", raising=False)
    sc = random_scene(11, 48, 192, 160, strokes=0.3, evenodd=0.3)
    g = grad_image(11, 192, 160)
    with gl.reproducible():
        first = _shader_grads(glr, sc, g)
        assert np.linalg.norm(first["grad_lines"]) > 0
        for _ in range(3):
            again = _shader_grads(glr, sc, g)
            for k in ("grad_lines", "grad_color", "grad_width"):
                assert np.array_equal(again[k], first[k]), k


def test_fallback_uses_no_vendor_extension(monkeypatch):
    """With SVGSHADE_FLOAT_ATOMICS=0 the program is compiled without any #extension line."""
    monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", "0")
    assert gl_backward._float_atomic_extension() is None
    src = (gl.shader_dir() / "backward.comp").read_text()
    assert "#extension" not in src.split("\n", 1)[1]
    assert "atomicAdd(out_" in src  # the fast path exists, behind BW_FLOAT_ATOMICS


def test_coverage_cache_off_gives_same_gradients(glr, monkeypatch):
    sc = random_scene(8, 10, 64, 64, strokes=0.4, evenodd=0.4)
    g = grad_image(8, 64, 64)
    monkeypatch.setattr(gl_backward, "COV_CACHE_BYTES", 1 << 28)  # the cache is off by default
    _, with_cache, _, _ = shader_and_twin(glr, sc, g)
    monkeypatch.setattr(gl_backward, "COV_CACHE_BYTES", 0)
    _, without, _, _ = shader_and_twin(glr, sc, g)
    for k in with_cache:
        assert rel_err(without[k], with_cache[k]) < 1e-6, k


def test_gradient_paint_items_get_no_colour_gradient(glr):
    """Gradient-painted items: α uses the paint's alpha; grad_color is 0 (contract item 5)."""
    sc = random_scene(9, 4, 48, 48, evenodd=0.0, opaque=0.0)
    rec = np.zeros(96, np.float32)
    rec[0], rec[1], rec[2] = 1, 0, 2  # linear, pad, 2 stops
    rec[4:10] = (1, 0, 0, 1, 0, 0)
    rec[10:14] = (0, 0, 48, 48)
    rec[16:18] = (0, 1)
    rec[32:40] = (1, 0, 0, 1, 0, 0, 1, 0.3)
    sc.paints = rec[None]
    sc.items[1][1] = 0
    g = grad_image(9, 48, 48)
    tess, out, ref, _ = shader_and_twin(glr, sc, g)
    assert np.all(out["grad_color"][1] == 0)
    assert rel_err(out["grad_color"], ref["grad_color"]) < 1e-3
    assert rel_err(sc.to_points(out["grad_lines"], tess), sc.to_points(ref["grad_lines"], tess)) < 1e-3


def test_backward_frame_matches_stage_backward(glr):
    """The fused path (buffers of GLRasterizer.forward) equals the numpy-input stage method."""
    sc = random_scene(10, 8, 64, 64, strokes=0.3)
    a = sc.arrays()
    img, frame = glr.forward(sc.cubics().astype(np.float32), a["seg_flags"], a["seg_item"], a["items"],
                             a["item_color"], a["item_width"], a["paints"], sc.width, sc.height)
    g = grad_image(10, 64, 64)
    fused = gl_backward.backward_frame(glr, frame, g)
    tess, staged, _, _ = shader_and_twin(glr, sc, g)
    assert frame.n_lines == len(tess["lines"])
    for k in fused:
        assert rel_err(fused[k], staged[k]) < 1e-5, k


# ---------------------------------------------------------------------------------------------
# finite differences of the shader forward


def _forward_loss(glr, sc: Scene, pts: np.ndarray, color: np.ndarray, width: np.ndarray, g: np.ndarray):
    a = sc.arrays()
    img, frame = glr.forward(sc.cubics(pts).astype(np.float32), a["seg_flags"], a["seg_item"], a["items"],
                             color.astype(np.float32), width.astype(np.float32), a["paints"],
                             sc.width, sc.height)
    return float(np.sum(img.astype(np.float64) * g)), frame


def test_gradients_match_finite_differences_of_shader_forward(glr):
    """Central differences (step 0.02 px for points, 0.01 for colours and widths) of the f32
    shader forward. The loss weights are smooth, so the f32 rounding of the image sums to ~1e-5
    and the step's error is dominated by the piecewise-quadratic coverage (kinks where a
    vertex crosses a pixel boundary); 3e-2 relative over all coordinates leaves room for that."""
    w = h = 48
    rng = np.random.default_rng(11)
    sc = Scene(w, h)
    sc.fill(blob(rng, 20, 22, 14, 4), [0.9, 0.3, 0.2, 0.7])
    sc.fill(blob(rng, 28, 26, 12, 4), [0.1, 0.5, 0.9, 0.6], evenodd=True)
    sc.stroke(np.array([[6, 40], [16, 30], [26, 44], [40, 34]], float), [0.2, 0.8, 0.3, 0.8], 3.0, 0)
    yy, xx = np.mgrid[0:h, 0:w] / w
    g = np.stack([np.sin(3 * xx + 1), np.cos(2 * yy), np.sin(2 * xx + 3 * yy), 0.5 + 0.0 * xx], -1)
    pts = sc.point_array()
    color = sc.arrays()["item_color"].astype(np.float64)
    width = sc.arrays()["item_width"].astype(np.float64)
    _, frame = _forward_loss(glr, sc, pts, color, width, g)
    out = gl_backward.backward_frame(glr, frame, g.astype(np.float32))
    tess = {"line_t": frame.read("line_t", np.float32, (frame.n_lines, 2)),
            "line_seg": frame.read("line_seg", np.int32, (frame.n_lines,))}
    gp = sc.to_points(out["grad_lines"], tess)
    seg_count = frame.host["seg_count"].copy()

    fd_p, an_p = [], []
    hstep = 0.02
    for i in range(len(pts)):
        for j in range(2):
            pp, pm = pts.copy(), pts.copy()
            pp[i, j] += hstep
            pm[i, j] -= hstep
            lp, fp = _forward_loss(glr, sc, pp, color, width, g)
            lm, fm = _forward_loss(glr, sc, pm, color, width, g)
            if not (np.array_equal(fp.host["seg_count"], seg_count)
                    and np.array_equal(fm.host["seg_count"], seg_count)):
                continue  # the tessellation changed: not a smooth function of this coordinate
            fd_p.append((lp - lm) / (2 * hstep))
            an_p.append(gp[i, j])
    assert len(fd_p) > len(pts)  # most coordinates kept
    assert rel_err(an_p, fd_p) < 3e-2, rel_err(an_p, fd_p)

    fd_c, an_c = [], []
    for k in range(len(color)):
        for j in range(4):
            cp, cm = color.copy(), color.copy()
            cp[k, j] += 0.01
            cm[k, j] -= 0.01
            fd_c.append((_forward_loss(glr, sc, pts, cp, width, g)[0]
                         - _forward_loss(glr, sc, pts, cm, width, g)[0]) / 0.02)
            an_c.append(out["grad_color"][k, j])
    assert rel_err(an_c, fd_c) < 1e-3

    wp, wm = width.copy(), width.copy()
    wp[2] += 0.01
    wm[2] -= 0.01
    fd_w = (_forward_loss(glr, sc, pts, color, wp, g)[0]
            - _forward_loss(glr, sc, pts, color, wm, g)[0]) / 0.02
    assert abs(out["grad_width"][2] - fd_w) < 2e-2 * abs(fd_w) + 1e-3
    assert abs(fd_w) > 1e-2


# ---------------------------------------------------------------------------------------------
# degenerate input


def test_degenerate_inputs_give_finite_gradients(glr, monkeypatch):
    w, h = 40, 33
    sc = Scene(w, h)
    p = np.array([20.0, 15.0])
    sc.fill(np.repeat(p[None], 6, 0), [1, 0, 0, 0.8])  # zero-length segments
    sc.stroke(np.repeat(p[None], 4, 0), [0, 1, 0, 0.9], 4.0, 1)  # a round dot
    sc.stroke(np.repeat(p[None], 4, 0), [0, 1, 0, 0.9], 4.0, 0)  # butt: nothing
    sc.fill(np.array([[5, 5], [5, 5], [30, 8], [30, 8], [30, 8], [12, 28]], float),
            [0, 0, 1, 0.7])  # coincident control points
    sc.fill(np.array([[-50, 3], [-40, 3], [-30, 30], [-60, 30], [-70, 20], [-55, 10]], float),
            [0.5, 0.5, 0, 1.0])  # left of the canvas: backdrop only
    sc.fill(np.array([[10, -60], [20, -60], [20, -30], [10, -30], [5, -40], [5, -50]], float), [1, 1, 0, 1])
    sc.fill(np.array([[1e6, 1e6], [-1e6, 1e6], [-1e6, -1e6], [1e6, -1e6], [2e6, 0], [1e6, 1e6]], float),
            [0.2, 0.2, 0.2, 0.5])  # 1e6 coordinates covering everything
    sc.stroke(np.array([[3, 3], [3, 3], [35, 30], [35, 30]], float), [1, 0, 1, 1.0], 0.3, 2)  # hairline
    sc.fill(np.array([[2, 2], [np.nan, 4], [8, 2], [8, 8], [5, 9], [2, 8]], float), [0, 1, 1, 0.5])  # NaN
    g = grad_image(12, w, h)
    for no_atomics in ("0", "1"):
        monkeypatch.setenv("SVGSHADE_FLOAT_ATOMICS", str(1 - int(no_atomics)))
        tess, out, ref, _ = shader_and_twin(glr, sc, g)
        for k, v in out.items():
            assert np.all(np.isfinite(v)), (no_atomics, k)
        assert rel_err(out["grad_color"], ref["grad_color"]) < 1e-3
        assert np.linalg.norm(out["grad_color"][6]) > 0, (no_atomics, out["grad_color"], ref["grad_color"])


def test_empty_scene_and_empty_canvas_regions(glr):
    def shader_only(sc: Scene) -> dict[str, np.ndarray]:
        tess, binned, a = sc.stages()
        return glr.backward(binned, tess["lines"], tess["line_flags"], a["items"], a["item_color"],
                            a["item_width"], a["paints"], 32, 32, grad_image(13, 32, 32))

    sc = Scene(32, 32)
    out = shader_only(sc)
    assert out["grad_lines"].shape == (0, 4) and out["grad_color"].shape == (0, 4)
    sc.fill(np.array([[100, 100], [110, 100], [110, 110], [100, 110], [95, 105], [100, 100]], float),
            [1, 0, 0, 1])  # wholly off-canvas (below / right): no tiles
    out = shader_only(sc)
    assert len(out["grad_lines"]) > 0
    assert np.all(out["grad_lines"] == 0) and np.all(out["grad_color"] == 0)


def test_bad_input_raises_render_error(glr):
    from svgshade.errors import RenderError

    sc = random_scene(14, 2, 32, 32)
    tess, binned, a = sc.stages()
    args = [binned, tess["lines"], tess["line_flags"], a["items"], a["item_color"], a["item_width"],
            a["paints"], 32, 32]
    with pytest.raises(RenderError, match="grad_image"):
        glr.backward(*args, np.zeros((16, 32, 4), np.float32))
    bad = dict(binned)
    del bad["tile_refs"]
    with pytest.raises(RenderError, match="tile_refs"):
        glr.backward(bad, *args[1:], np.zeros((32, 32, 4), np.float32))


def test_render_gradients_match_twin_on_real_files(glr, shared_data):
    """End to end through ``svgshade.render`` (pack → shader forward → backward_frame → control
    points, fills and stroke widths) against the reference backend, on real clipart."""
    import torch

    import svgshade

    files = []
    for sub in ("corpus/noto", "corpus/openmoji", "corpus/fluent-emoji-flat", "openclipart"):
        files += sorted((shared_data / sub).rglob("*.svg"))[:2]
    if not files:
        pytest.skip("no SVG files under the shared data")
    for f in files:
        grads = {}
        for be in ("shader", "reference"):
            sc = svgshade.load_svg(f)
            params = [p.points for p in sc.paths] + [p.fill for p in sc.paths if p.fill is not None]
            params += [p.stroke.width for p in sc.paths if p.stroke is not None]
            for t in params:
                t.requires_grad_(True)
            img = svgshade.render(sc, 96, 96, backend=be)
            w = torch.rand(img.shape, generator=torch.Generator().manual_seed(0))
            (img * w).sum().backward()
            grads[be] = torch.cat([t.grad.reshape(-1) if t.grad is not None else torch.zeros(t.numel())
                                   for t in params]).double().numpy()
        assert np.linalg.norm(grads["reference"]) > 0, f.name
        assert rel_err(grads["shader"], grads["reference"]) < 1e-3, f.name
