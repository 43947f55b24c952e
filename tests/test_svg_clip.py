"""pathops results read back into cubic subpaths (``svgshade/svg/clip.py``)."""

from __future__ import annotations

import numpy as np
import pathops

from svgshade.svg import clip


def test_offcurve_only_quadratic_contour_reads_back() -> None:
    # A TrueType-style closed contour with no on-curve point (the pen protocol's trailing None):
    # pathops hands these back for some clip results (a crash on an openclipart file before).
    p = pathops.Path()
    pen = p.getPen()
    pen.qCurveTo((0, 0), (10, 0), (10, 10), (0, 10), None)
    pen.closePath()
    subs, evenodd = clip.from_skia(p)
    assert not evenodd and len(subs) == 1
    pts, closed = subs[0]
    assert closed
    t = 2 / 3 * 5
    want = [(0, 5), (0, 5 - t), (5 - t, 0), (5, 0), (5 + t, 0), (10, 5 - t), (10, 5), (10, 5 + t),
            (5 + t, 10), (5, 10), (5 - t, 10), (0, 5 + t)]
    np.testing.assert_allclose(pts, np.array(want, float), atol=1e-12)


def test_quadratic_with_on_curve_end_is_unchanged() -> None:
    p = pathops.Path()
    p.moveTo(0, 0)
    p.quadTo(3, 6, 6, 0)
    p.close()
    pts, closed = clip.from_skia(p)[0][0]
    np.testing.assert_allclose(pts[:4], [(0, 0), (2, 4), (4, 4), (6, 0)], atol=1e-12)


def _circle(r: float) -> list:
    k = 0.5522847498307936 * r
    pts = np.array([(r, 0), (r, k), (k, r), (0, r), (-k, r), (-r, k), (-r, 0), (-r, -k), (-k, -r),
                    (0, -r), (k, -r), (r, -k)], float)
    return [(pts, True)]


def _radii(region: object) -> np.ndarray:
    """Distances from the origin of points sampled densely on the outline's cubics."""
    subs, _ = clip.from_skia(region)
    t = np.linspace(0.0, 1.0, 17)[:, None]
    out = []
    for pts, _closed in subs:
        ring = np.concatenate([pts, pts[:1]])
        for j in range(pts.shape[0] // 3):
            p0, p1, p2, p3 = ring[3 * j:3 * j + 4]
            q = (1 - t) ** 3 * p0 + 3 * t * (1 - t) ** 2 * p1 + 3 * t * t * (1 - t) * p2 + t ** 3 * p3
            out.append(np.hypot(q[:, 0], q[:, 1]))
    return np.concatenate(out)


def test_stroke_outline_is_exact_relative_to_the_path_not_to_one_unit() -> None:
    # Skia's stroker works to a fixed tolerance in path units: on a path a few units across (an
    # <image>'s SVG scaled up, where one unit is many pixels) its outline strayed by a good part
    # of the stroke width. The outline must stay within a small fraction of the path's size.
    for r, w in ((2.0, 0.16), (200.0, 16.0)):
        radii = _radii(clip.stroke_outline(_circle(r), w, "butt", "miter", 4.0))
        err = np.minimum(np.abs(radii - (r + w / 2)), np.abs(radii - (r - w / 2)))
        # the cubic quarter circle itself is off by 2.7e-4 r; Skia's offset curves add to that
        assert err.max() < 4e-4 * r, (r, err.max())
        assert radii.min() < r - w / 2 + 1e-3 * r and radii.max() > r + w / 2 - 1e-3 * r


def test_clipped_stroke_in_a_scaled_viewport_matches_the_unclipped_stroke() -> None:
    # A nested <svg> clips its content (overflow hidden), so its strokes go through the outline
    # + intersection path; with one unit = 10 px the outline must still match the renderer's own
    # stroker on the same stroke drawn unclipped (it was off by whole pixels: max difference 1.0).
    import svgshade

    inner = '<path d="M 2 6 C 2 1 9 1 9 6 S 16 11 16 6" fill="none" stroke="black" stroke-width="0.4"/>'
    head = '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 20 20">'
    clipped = f'{head}<svg x="1" y="1" width="18" height="18" viewBox="0 0 18 18">{inner}</svg></svg>'
    plain = f'{head}<g transform="translate(1 1)">{inner}</g></svg>'
    a = svgshade.render(svgshade.load_svg(clipped.encode()), 200, 200).double().numpy()[..., 3]
    b = svgshade.render(svgshade.load_svg(plain.encode()), 200, 200).double().numpy()[..., 3]
    assert b.sum() > 500.0  # the stroke is there (about 23 units long, 0.4 wide: 920 px)
    assert np.abs(a - b).max() < 0.06
