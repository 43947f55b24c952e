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
