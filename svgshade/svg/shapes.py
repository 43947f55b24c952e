"""Geometry: SVG path data and basic shapes turned into subpaths of cubic Béziers.

A subpath is ``(points [K, 2] float64, closed)`` in the layout of :class:`svgshade.scene.Path`:
an open subpath of n cubics has 3n + 1 points, a closed one 3n (the last segment ends on the
first point). Lines and quadratics become exact cubics (degree elevation); elliptical arcs are
split into pieces of at most 90° and each piece becomes the standard cubic (radial error below
2.7e-4 of the radius), after the endpoint-to-centre conversion of `arc_center`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import TypeVar

import numpy as np

from ..errors import SvgParseError
from .style import LengthContext, parse_length

Subpath = tuple[np.ndarray, bool]
_T = TypeVar("_T")

KAPPA = 4.0 * (math.sqrt(2.0) - 1.0) / 3.0  # quarter circle handle length

_ARGS = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7, "Z": 0}
_NUM_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


class _Builder:
    """Collects cubic segments into subpaths."""

    def __init__(self) -> None:
        self.subpaths: list[Subpath] = []
        self._pts: list[tuple[float, float]] = []
        self.start = (0.0, 0.0)
        self.cur = (0.0, 0.0)

    def move(self, p: tuple[float, float]) -> None:
        self.flush(False)
        self.start = self.cur = p
        self._pts = [p]

    def _ensure(self) -> None:
        if not self._pts:  # drawing after Z: a new subpath from the current point
            self._pts = [self.cur]
            self.start = self.cur

    def cubic(self, c1: tuple[float, float], c2: tuple[float, float], p: tuple[float, float]) -> None:
        self._ensure()
        self._pts.extend([c1, c2, p])
        self.cur = p

    def line(self, p: tuple[float, float]) -> None:
        x0, y0 = self.cur
        dx, dy = p[0] - x0, p[1] - y0
        self.cubic((x0 + dx / 3.0, y0 + dy / 3.0), (x0 + 2.0 * dx / 3.0, y0 + 2.0 * dy / 3.0), p)

    def quad(self, q: tuple[float, float], p: tuple[float, float]) -> None:
        x0, y0 = self.cur
        c1 = (x0 + 2.0 / 3.0 * (q[0] - x0), y0 + 2.0 / 3.0 * (q[1] - y0))
        c2 = (p[0] + 2.0 / 3.0 * (q[0] - p[0]), p[1] + 2.0 / 3.0 * (q[1] - p[1]))
        self.cubic(c1, c2, p)

    def arc(self, rx: float, ry: float, rot: float, large: bool, sweep: bool, p: tuple[float, float]) -> None:
        p0 = self.cur
        if p0 == p:
            return  # SVG: an arc to the current point is omitted
        rx, ry = abs(rx), abs(ry)
        if rx == 0.0 or ry == 0.0:
            self.line(p)
            return
        # Endpoint → centre conversion (SVG 1.1 implementation notes F.6.5, radii scaled up as
        # F.6.6); the pieces use the standard 4/3·tan(θ/4) handles (radial error ≤ 2.7e-4·r).
        c, arx, ary, theta, delta = arc_center(p0, p, rx, ry, rot, large, sweep)
        n = max(1, math.ceil(abs(delta) / 90.0 - 1e-9))
        d = math.radians(delta) / n
        k = 4.0 / 3.0 * math.tan(d / 4.0)
        cphi, sphi = math.cos(math.radians(rot)), math.sin(math.radians(rot))

        def at(theta: float) -> tuple[tuple[float, float], tuple[float, float]]:
            ct, st = math.cos(theta), math.sin(theta)
            x, y = arx * ct, ary * st
            dx, dy = -arx * st, ary * ct
            return ((c[0] + cphi * x - sphi * y, c[1] + sphi * x + cphi * y),
                    (cphi * dx - sphi * dy, sphi * dx + cphi * dy))

        t0 = math.radians(theta)
        a, da = at(t0)
        a = p0
        for i in range(n):
            b, db = at(t0 + (i + 1) * d)
            if i == n - 1:
                b = p
            self.cubic((a[0] + k * da[0], a[1] + k * da[1]), (b[0] - k * db[0], b[1] - k * db[1]), b)
            a, da = b, db
        self.cur = p  # exact end point

    def close(self) -> None:
        if len(self._pts) > 1:
            if self.cur != self.start:
                self.line(self.start)
            self.flush(True)
        else:
            self._pts = []
        self.cur = self.start

    def flush(self, closed: bool) -> None:
        if len(self._pts) > 1:
            pts = np.asarray(self._pts, dtype=np.float64)
            if closed:
                pts = pts[:-1]
            self.subpaths.append((pts, closed))
        self._pts = []


def arc_center(p0: tuple[float, float], p1: tuple[float, float], rx: float, ry: float, rot: float,
               large: bool, sweep: bool) -> tuple[tuple[float, float], float, float, float, float]:
    """An SVG arc's centre, radii (scaled up when too small), start angle and sweep in degrees.

    Hand-written (the spec's 20 lines) rather than svgpathtools' ``Arc``: importing svgpathtools
    imports scipy, which alone costs more than a whole ``svgshade render`` of a small file.
    """
    phi = math.radians(rot)
    cphi, sphi = math.cos(phi), math.sin(phi)
    hx, hy = (p0[0] - p1[0]) / 2.0, (p0[1] - p1[1]) / 2.0
    x1, y1 = cphi * hx + sphi * hy, -sphi * hx + cphi * hy
    lam = (x1 * x1) / (rx * rx) + (y1 * y1) / (ry * ry)
    if lam > 1:
        rx, ry = rx * math.sqrt(lam), ry * math.sqrt(lam)
    tmp = rx * rx * y1 * y1 + ry * ry * x1 * x1
    radicand = (rx * rx * ry * ry - tmp) / tmp if tmp > 0 else 0.0
    coef = 0.0 if abs(radicand) <= 1e-8 else math.sqrt(max(radicand, 0.0))
    if large == sweep:
        coef = -coef
    cx1, cy1 = coef * rx * y1 / ry, -coef * ry * x1 / rx
    centre = (cphi * cx1 - sphi * cy1 + (p0[0] + p1[0]) / 2.0,
              sphi * cx1 + cphi * cy1 + (p0[1] + p1[1]) / 2.0)
    ux, uy = (x1 - cx1) / rx, (y1 - cy1) / ry
    vx, vy = (-x1 - cx1) / rx, (-y1 - cy1) / ry
    theta = math.degrees(math.atan2(uy, ux))
    delta = math.degrees(math.atan2(ux * vy - uy * vx, ux * vx + uy * vy))
    if not sweep and delta > 0:
        delta -= 360.0
    elif sweep and delta < 0:
        delta += 360.0
    return centre, rx, ry, theta, delta


_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_TOK_RE = re.compile(r"([A-Za-z])|(" + _NUM + r")|[\s,]+|(.)")
# The same scan for data without a stray character: each step takes the first alternative that
# matches, as _TOK_RE's does (a lookahead is atomic; \1 consumes what it matched), and the
# tokens are then the letters and numbers in order. Both in C: 1.5x faster than _scan.
_CLEAN_RE = re.compile(r"(?:(?=([A-Za-z]|" + _NUM + r"|[\s,]+))\1)*")
_TOKENS_RE = re.compile(r"[A-Za-z]|" + _NUM)


class _PathDataError(Exception):
    """A path data error at some token: the data before it is still drawn (SVG 2)."""


def _tokenize(d: str) -> tuple[list[str], str | None]:
    """Split ``d`` into command letters and number strings, up to a stray character (then the
    error's message)."""
    if _CLEAN_RE.fullmatch(d):
        return _TOKENS_RE.findall(d), None
    return _scan(d)


def _scan(d: str) -> tuple[list[str], str | None]:
    """``_tokenize`` one match at a time: the reference, and the path for data in error."""
    toks: list[str] = []
    for m in _TOK_RE.finditer(d):
        if m.group(3) is not None:
            return toks, f"unexpected {m.group(3)!r} at offset {m.start()}"
        tok = m.group(1) or m.group(2)
        if tok:
            toks.append(tok)
    return toks, None


def _segment(
    b: _Builder,
    up: str,
    rel: bool,
    number: Callable[[], float],
    flag: Callable[[], bool],
    prev_ctrl: tuple[float, float] | None,
    prev_kind: str,
) -> tuple[tuple[float, float] | None, str]:
    """Read one drawing command's arguments into ``b``; returns the new (prev_ctrl, prev_kind) for S/T.
    All arguments are read before ``b`` changes, so a command in error leaves no trace."""
    x0, y0 = b.cur
    ox, oy = (x0, y0) if rel else (0.0, 0.0)
    if up == "M":
        p = (number() + ox, number() + oy)
        b.move(p)
        prev_kind = "M"
    elif up == "L":
        p = (number() + ox, number() + oy)
        b._ensure()
        b.line(p)
        prev_kind = "L"
    elif up == "H":
        p = (number() + ox, y0)
        b._ensure()
        b.line(p)
        prev_kind = "L"
    elif up == "V":
        p = (x0, number() + oy)
        b._ensure()
        b.line(p)
        prev_kind = "L"
    elif up == "C":
        c1 = (number() + ox, number() + oy)
        c2 = (number() + ox, number() + oy)
        p = (number() + ox, number() + oy)
        b.cubic(c1, c2, p)
        prev_ctrl, prev_kind = c2, "C"
    elif up == "S":
        c1 = (x0, y0)
        if prev_kind == "C" and prev_ctrl:
            c1 = (2 * x0 - prev_ctrl[0], 2 * y0 - prev_ctrl[1])
        c2 = (number() + ox, number() + oy)
        p = (number() + ox, number() + oy)
        b.cubic(c1, c2, p)
        prev_ctrl, prev_kind = c2, "C"
    elif up == "Q":
        q = (number() + ox, number() + oy)
        p = (number() + ox, number() + oy)
        b.quad(q, p)
        prev_ctrl, prev_kind = q, "Q"
    elif up == "T":
        q = (x0, y0)
        if prev_kind == "Q" and prev_ctrl:
            q = (2 * x0 - prev_ctrl[0], 2 * y0 - prev_ctrl[1])
        p = (number() + ox, number() + oy)
        b.quad(q, p)
        prev_ctrl, prev_kind = q, "Q"
    elif up == "A":
        rx, ry, rot = number(), number(), number()
        large, sweep = flag(), flag()
        p = (number() + ox, number() + oy)
        b._ensure()
        b.arc(rx, ry, rot, large, sweep, p)
        prev_kind = "A"
    return prev_ctrl, prev_kind


def parse_path_data(d: str) -> list[Subpath]:
    """Strictly parse an SVG ``d`` attribute; any error raises SvgParseError (one line)."""
    subpaths, err = parse_path_prefix(d)
    if err is not None:
        raise SvgParseError(err)
    return subpaths


def parse_path_prefix(d: str) -> tuple[list[Subpath], str | None]:
    """Parse an SVG ``d`` attribute up to its first error (SVG 2's error handling: render up to
    the last complete command before it, as resvg and browsers do). Returns the subpaths and the
    error's one-line message (None when the data is valid)."""
    toks, tok_err = _tokenize(d)
    n = len(toks)
    pos = 0
    snippet = d.strip()[:50].replace("\n", " ")

    def number() -> float:
        nonlocal pos
        if pos >= n or toks[pos][0].isalpha():
            raise _PathDataError(tok_err if pos >= n and tok_err else f"expected a number at token {pos}")
        v = float(toks[pos])
        pos += 1
        if not math.isfinite(v):
            raise _PathDataError("non-finite number")
        return v

    def flag() -> bool:
        nonlocal pos
        if pos >= n or toks[pos][0] not in "01":
            raise _PathDataError(tok_err if pos >= n and tok_err else f"expected an arc flag at token {pos}")
        t = toks[pos]
        if len(t) > 1:  # packed flags ("1010" = flag 1, flag 0, number 10)
            toks[pos] = t[1:]
        else:
            pos += 1
        return t[0] == "1"

    b = _Builder()
    cmd: str | None = None
    prev_ctrl: tuple[float, float] | None = None  # last cubic/quad control point for S/T
    prev_kind = ""
    first = True
    err = tok_err
    try:
        while pos < n:
            tok = toks[pos]
            if tok[0].isalpha():
                if tok.upper() not in _ARGS:
                    raise _PathDataError(f"unknown command {tok!r}")
                cmd = tok
                pos += 1
                if first and cmd not in "Mm":
                    raise _PathDataError("must start with a moveto")
            elif cmd is None:
                raise _PathDataError("data starts without a command")
            elif cmd in "Zz":
                raise _PathDataError("numbers after closepath")
            first = False
            up = cmd.upper()
            rel = cmd.islower()
            if up == "Z":
                b.close()
                prev_kind = "Z"
                continue
            prev_ctrl, prev_kind = _segment(b, up, rel, number, flag, prev_ctrl, prev_kind)
            if up == "M":
                cmd = "l" if rel else "L"  # further pairs are implicit linetos
    except _PathDataError as exc:
        err = str(exc)
    b.flush(False)
    return b.subpaths, None if err is None else f"bad path data ({err}) in d={snippet!r}"


def ellipse_subpath(cx: float, cy: float, rx: float, ry: float) -> Subpath:
    """Four quarter-arc cubics, starting at (cx + rx, cy), positive angle (clockwise on screen)."""
    kx, ky = KAPPA * rx, KAPPA * ry
    pts = [
        (cx + rx, cy), (cx + rx, cy + ky), (cx + kx, cy + ry),
        (cx, cy + ry), (cx - kx, cy + ry), (cx - rx, cy + ky),
        (cx - rx, cy), (cx - rx, cy - ky), (cx - kx, cy - ry),
        (cx, cy - ry), (cx + kx, cy - ry), (cx + rx, cy - ky),
    ]
    return np.asarray(pts, dtype=np.float64), True


def rect_subpath(x: float, y: float, w: float, h: float, rx: float, ry: float) -> Subpath:
    """A rectangle, rounded with elliptic corners when rx, ry > 0 (already clamped)."""
    b = _Builder()
    if rx <= 0.0 or ry <= 0.0:
        b.move((x, y))
        b.line((x + w, y))
        b.line((x + w, y + h))
        b.line((x, y + h))
        b.close()
        return b.subpaths[0]
    kx, ky = KAPPA * rx, KAPPA * ry
    b.move((x + rx, y))
    if x + w - rx > x + rx:
        b.line((x + w - rx, y))
    b.cubic((x + w - rx + kx, y), (x + w, y + ry - ky), (x + w, y + ry))
    if y + h - ry > y + ry:
        b.line((x + w, y + h - ry))
    b.cubic((x + w, y + h - ry + ky), (x + w - rx + kx, y + h), (x + w - rx, y + h))
    if x + rx < x + w - rx:
        b.line((x + rx, y + h))
    b.cubic((x + rx - kx, y + h), (x, y + h - ry + ky), (x, y + h - ry))
    if y + ry < y + h - ry:
        b.line((x, y + ry))
    b.cubic((x, y + ry - ky), (x + rx - kx, y), (x + rx, y))
    b.close()
    return b.subpaths[0]


_POINTS_RE = re.compile(r"[\s,]*(?:(" + _NUM_RE.pattern + r")|(\S))")


def polyline_prefix(points: str, closed: bool) -> tuple[Subpath | None, str | None]:
    """``points`` of polyline/polygon up to the first error (an invalid token, or the last of an
    odd count: SVG 2 draws the pairs before it, as for path data) and the error's message; the
    subpath is None when fewer than two points remain."""
    vals: list[float] = []
    err = None
    for m in _POINTS_RE.finditer(points):
        if m.group(2) is not None:
            err = f"bad points list {points.strip()[:50]!r}"
            break
        v = float(m.group(1))
        if not math.isfinite(v):
            err = "non-finite number in points"
            break
        vals.append(v)
    if len(vals) % 2:
        err = err or f"odd number of coordinates in points {points.strip()[:50]!r}"
        vals.pop()
    if len(vals) < 4:
        return None, err
    b = _Builder()
    b.move((vals[0], vals[1]))
    for i in range(2, len(vals), 2):
        b.line((vals[i], vals[i + 1]))
    if closed:
        b.close()
    else:
        b.flush(False)
    return (b.subpaths[0] if b.subpaths else None), err


def polyline_subpath(points: str, closed: bool) -> Subpath | None:
    """``points`` of polyline/polygon, strictly (an error raises SvgParseError); None when fewer
    than two points."""
    sp, err = polyline_prefix(points, closed)
    if err is not None:
        raise SvgParseError(err)
    return sp


def _auto_radii(attrs: dict[str, str], ln: Callable[[str, float], float], vp_w: float,
                vp_h: float) -> tuple[float, float]:
    """rx / ry with SVG 2's ``auto``: a radius given alone serves for both; a negative one is an
    error, read as ``auto`` (resvg's shapes/rect/negative-rx-attribute-resolving)."""
    rx, ry = ln("rx", vp_w), ln("ry", vp_h)
    has_rx = attrs.get("rx", "auto").strip() != "auto" and rx >= 0.0
    has_ry = attrs.get("ry", "auto").strip() != "auto" and ry >= 0.0
    if has_rx and not has_ry:
        ry = rx
    elif has_ry and not has_rx:
        rx = ry
    return rx, ry


def element_subpaths(
    tag: str, attrs: dict[str, str], vp_w: float, vp_h: float, font_size: float = 16.0,
    ctx: LengthContext | None = None, on_bad: Callable[[str], None] | None = None,
    on_error: Callable[[str], None] | None = None,
) -> list[Subpath]:
    """The geometry of one shape element in its own user space ([] when it renders nothing).

    A length that does not parse raises SvgParseError, or with ``on_bad`` is reported to it and
    read as unspecified (SVG 2: an invalid attribute value is as if not given). An error in
    path data or ``points`` raises SvgParseError, or with ``on_error`` is reported to it and the
    geometry before the error is returned (SVG 2's "render up to the error").
    """
    diag = math.sqrt((vp_w * vp_w + vp_h * vp_h) / 2.0)

    def ln(name: str, ref: float, default: float = 0.0) -> float:
        v = attrs.get(name)
        if v is None or v.strip() in ("", "auto"):
            return default
        out = parse_length(v, ref, font_size, ctx)
        if out is None:
            msg = f"bad length {name}={v.strip()[:30]!r} on <{tag}>"
            if on_bad is None:
                raise SvgParseError(msg)
            on_bad(msg)
            return default
        return out

    def checked(geom: _T, err: str | None) -> _T:
        if err is not None:
            if on_error is None:
                raise SvgParseError(err)
            on_error(err)
        return geom

    if tag == "path":
        return checked(*parse_path_prefix(attrs.get("d", "")))
    if tag == "rect":
        w, h = ln("width", vp_w), ln("height", vp_h)
        if w <= 0.0 or h <= 0.0:
            return []
        rx, ry = _auto_radii(attrs, ln, vp_w, vp_h)
        rx = min(max(rx, 0.0), w / 2.0)
        ry = min(max(ry, 0.0), h / 2.0)
        return [rect_subpath(ln("x", vp_w), ln("y", vp_h), w, h, rx, ry)]
    if tag == "circle":
        r = ln("r", diag)
        if r <= 0.0:
            return []
        return [ellipse_subpath(ln("cx", vp_w), ln("cy", vp_h), r, r)]
    if tag == "ellipse":
        rx, ry = _auto_radii(attrs, ln, vp_w, vp_h)
        if rx <= 0.0 or ry <= 0.0:
            return []
        return [ellipse_subpath(ln("cx", vp_w), ln("cy", vp_h), rx, ry)]
    if tag == "line":
        b = _Builder()
        b.move((ln("x1", vp_w), ln("y1", vp_h)))
        b.line((ln("x2", vp_w), ln("y2", vp_h)))
        b.flush(False)
        return b.subpaths
    if tag in ("polyline", "polygon"):
        sp = checked(*polyline_prefix(attrs.get("points", ""), tag == "polygon"))
        return [] if sp is None else [sp]
    raise ValueError(f"not a shape: {tag}")


def cubic_bbox(subpaths: list[Subpath]) -> tuple[float, float, float, float] | None:
    """The exact (tight) bounding box (x0, y0, x1, y1) of the curves, for objectBoundingBox."""
    segs = []
    for pts, _closed in subpaths:
        k = pts.shape[0]
        n = k // 3
        if n == 0:
            continue
        idx = np.arange(n)[:, None] * 3 + np.arange(4)[None, :]
        segs.append(pts[idx % k])
    if not segs:
        return None
    p = np.concatenate(segs)  # [S, 4, 2]
    a, b, c, d = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    # B'(t)/3 = qa t^2 + qb t + qc per axis
    qa = (b - a) - 2.0 * (c - b) + (d - c)
    qb = 2.0 * ((c - b) - (b - a))
    qc = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
        real = qb * qb - 4.0 * qa * qc >= 0.0
        quad = np.abs(qa) > 1e-12
        t1 = np.where(quad, (-qb + disc) / (2.0 * qa), np.where(np.abs(qb) > 1e-12, -qc / qb, 0.0))
        t2 = np.where(quad, (-qb - disc) / (2.0 * qa), 0.0)
    cands = [a, d]
    for t, ok in ((t1, real | ~quad), (t2, real & quad)):
        t = np.where(ok & (t > 0.0) & (t < 1.0), t, 0.0)
        u = 1.0 - t
        cands.append(u**3 * a + 3 * u * u * t * b + 3 * u * t * t * c + t**3 * d)
    allp = np.concatenate(cands)
    lo, hi = allp.min(0), allp.max(0)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _cubic_segments(pts: np.ndarray) -> np.ndarray:
    """[n, 4, 2] control points of a subpath's segments (closed ones wrap to the first point)."""
    k = pts.shape[0]
    n = k // 3
    idx = np.arange(n)[:, None] * 3 + np.arange(4)[None, :]
    return pts[idx % k]


def _split(seg: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """The exact piece of cubic ``seg`` [4, 2] between parameters t0 < t1 (de Casteljau)."""

    def left(p: np.ndarray, t: float) -> np.ndarray:
        a = p[:-1] + t * (p[1:] - p[:-1])
        b = a[:-1] + t * (a[1:] - a[:-1])
        c = b[:-1] + t * (b[1:] - b[:-1])
        return np.stack([p[0], a[0], b[0], c[0]])

    def right(p: np.ndarray, t: float) -> np.ndarray:
        return left(p[::-1], 1.0 - t)[::-1]

    piece = left(seg, t1) if t1 < 1.0 else seg
    if t0 > 0.0:
        piece = right(piece, t0 / t1 if t1 > 0.0 else 0.0)
    return piece


MAX_DASHES = 20_000


def dash_subpaths(subpaths: list[Subpath], dashes: list[float], offset: float) -> list[Subpath] | None:
    """Cut subpaths into the open dash pieces of ``stroke-dasharray`` (exact sub-curves).

    Arc length comes from 64 chords per cubic (relative error ~1e-4). Each subpath restarts the
    pattern, as SVG says. Returns None when the pattern would make more than MAX_DASHES pieces.
    """
    if len(dashes) % 2:
        dashes = dashes * 2
    period = sum(dashes)
    out: list[Subpath] = []
    samples = 64
    tt = np.linspace(0.0, 1.0, samples + 1)
    u = 1.0 - tt
    w = np.stack([u**3, 3 * u * u * tt, 3 * u * tt * tt, tt**3], axis=1)  # [S+1, 4]
    count = 0
    for pts, _closed in subpaths:
        segs = _cubic_segments(pts)
        if len(segs) == 0:
            continue
        curve = np.einsum("sk,nkd->nsd", w, segs)  # [n, S+1, 2]
        chord = np.linalg.norm(np.diff(curve, axis=1), axis=2)  # [n, S]
        cum = np.concatenate([[0.0], np.cumsum(chord.reshape(-1))])  # along the whole subpath
        total = float(cum[-1])
        if total <= 0.0:
            continue
        if total / period * len(dashes) > MAX_DASHES:
            return None

        def locate(s: float, segs: np.ndarray = segs, cum: np.ndarray = cum) -> tuple[int, float]:
            i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(cum) - 2))
            span = cum[i + 1] - cum[i]
            frac = 0.0 if span <= 0.0 else (s - cum[i]) / span
            j, k = divmod(i, samples)
            return min(j, len(segs) - 1), (k + frac) / samples

        s = -(offset % period)
        i = 0
        while s < total:
            e = s + dashes[i % len(dashes)]
            if i % 2 == 0 and e >= 0.0 and dashes[i % len(dashes)] >= 0.0:
                a, b = max(s, 0.0), min(e, total)
                ja, ta = locate(a)
                jb, tb = locate(b)
                pieces = []
                if ja == jb:
                    pieces.append(_split(segs[ja], ta, max(tb, ta)))
                else:
                    pieces.append(_split(segs[ja], ta, 1.0))
                    pieces.extend(segs[ja + 1 : jb])
                    if tb > 0.0:
                        pieces.append(_split(segs[jb], 0.0, tb))
                sub = [pieces[0][0]] + [q for p in pieces for q in p[1:]]
                out.append((np.asarray(sub, dtype=np.float64), False))
                count += 1
                if count > MAX_DASHES:
                    return None
            s = e
            i += 1
    return out


def _tangent(seg: np.ndarray, at_end: bool) -> np.ndarray | None:
    """Direction of a cubic at its start (or end), from the first distinct control point."""
    pts = seg[::-1] if at_end else seg
    for k in (1, 2, 3):
        d = pts[k] - pts[0]
        if abs(d[0]) + abs(d[1]) > 1e-12:
            return -d if at_end else d
    return None


def _angle(d: np.ndarray | None) -> float | None:
    return None if d is None else math.degrees(math.atan2(float(d[1]), float(d[0])))


def _bisect(a_in: float | None, a_out: float | None) -> float:
    if a_in is None:
        return a_out or 0.0
    if a_out is None:
        return a_in
    diff = (a_out - a_in + 180.0) % 360.0 - 180.0
    return a_in + diff / 2.0


def marker_vertices(subpaths: list[Subpath]) -> list[tuple[float, float, float]]:
    """The vertices markers sit on, in path order, as (x, y, auto angle in degrees).

    Every segment end is a vertex; a closed subpath ends on its start again. The ``auto``
    angle bisects the incoming and outgoing directions; at a closed subpath's start and end
    the closing segment is the incoming one (SVG 1.1 11.6.2). Zero-length segments take the
    direction of their neighbours.
    """
    out: list[tuple[float, float, float]] = []
    for pts, closed in subpaths:
        n = pts.shape[0] // 3
        if n == 0:
            continue
        ring = np.concatenate([pts, pts[:1]], axis=0) if closed else pts
        segs = [ring[3 * j:3 * j + 4] for j in range(n)]
        ins = [_angle(_tangent(s, True)) for s in segs]
        outs = [_angle(_tangent(s, False)) for s in segs]
        # carry directions over zero-length segments
        for arr in (ins, outs):
            last = next((a for a in arr if a is not None), None)
            for j in range(n):
                if arr[j] is None:
                    arr[j] = last
                else:
                    last = arr[j]
        if closed:
            start = _bisect(ins[-1], outs[0])
            out.append((float(ring[0, 0]), float(ring[0, 1]), start))
            for j in range(1, n):
                out.append((float(ring[3 * j, 0]), float(ring[3 * j, 1]), _bisect(ins[j - 1], outs[j])))
            out.append((float(ring[0, 0]), float(ring[0, 1]), start))
        else:
            out.append((float(ring[0, 0]), float(ring[0, 1]), outs[0] or 0.0))
            for j in range(1, n):
                out.append((float(ring[3 * j, 0]), float(ring[3 * j, 1]), _bisect(ins[j - 1], outs[j])))
            out.append((float(ring[3 * n, 0]), float(ring[3 * n, 1]), ins[-1] or 0.0))
    return out
