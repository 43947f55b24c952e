"""The rasterizer's contract: every constant and code that GLSL and Python share, written once.

Why one module: the numpy twin and the shaders must agree bit for bit on the tile size, the item
kinds, the cap codes, the tolerances and the snap shift; a number written in two places drifts.
The shader loader (``gl_core``) prepends :func:`glsl_defines` to every shader, so the GLSL names
below (``TILE``, ``KIND_STROKE``, ...) come from here; Python imports the same names.

Buffer layouts (std430, tightly packed; ``docs/architecture.md`` describes each):
``items`` i32 [I, ITEM_FIELDS] = (kind, paint or -1, cap (strokes) or flags (fills), scene path index);
``lines`` f32 [L, 4] = (x0, y0, x1, y1) in pixels; ``line_flags`` i32 [L], bits LINE_START_CAP /
LINE_END_CAP mark capped ends (an unmarked end is a join); ``tile_backdrop`` f32 [PT, TILE];
``paints`` f32 [G, PAINT_STRIDE], one gradient record per paint laid out as PAINT_* below.
"""

from __future__ import annotations

# Tiles: binning, fine and backward all work on TILE × TILE pixel tiles.
TILE = 16

# Tessellation (Wang's bound): chord error at most TESS_TOL px, at most TESS_MAX lines per cubic,
# at least two lines for a chord of TESS_MIN_SPLIT_CHORD px or more (one line gives the handles
# no gradient at all).
TESS_TOL = 0.05
TESS_MAX = 64
TESS_MIN_SPLIT_CHORD = 2.0

# Item kinds (items[:, 0]).
KIND_NONZERO = 0
KIND_EVENODD = 1
KIND_STROKE = 2
ITEM_FIELDS = 4

# Layer markers (items with no segments, docs/rendering.md "Layers in the shaders"): fine's blend
# stack pushes the pixels drawn so far at a BEGIN and starts a transparent buffer; END_LAYER fades
# that buffer by its opacity (item_color[:, 0]) and blends it onto the popped one with blend mode
# items[:, 2] (an index of BLEND_MODES); END_MASK multiplies the popped buffer (the masked layer's
# content) by the luminance (MASK_LUMINANCE) or alpha (MASK_ALPHA, items[:, 2]) of the buffer
# (the mask's content). items[:, 3] is the scene path the marker precedes. At most LAYER_DEPTH_MAX
# markers open at once (the stack lives in fine's shared memory); deeper scenes are composited
# by composite.py.
KIND_BEGIN_LAYER = 3
KIND_END_LAYER = 4
KIND_BEGIN_MASK = 5
KIND_END_MASK = 6
MASK_LUMINANCE = 0
MASK_ALPHA = 1
LAYER_DEPTH_MAX = 7

# W3C Compositing 1's blend modes, by code (items[:, 2] of END_LAYER); BLEND_<NAME> for GLSL.
BLEND_MODES = ("normal", "multiply", "screen", "overlay", "darken", "lighten", "color-dodge",
               "color-burn", "hard-light", "soft-light", "difference", "exclusion", "hue",
               "saturation", "color", "luminosity")
BLEND_CODES = {m: i for i, m in enumerate(BLEND_MODES)}
_BLEND_NAMES = tuple("BLEND_" + m.upper().replace("-", "_") for m in BLEND_MODES)
globals().update(zip(_BLEND_NAMES, range(len(BLEND_MODES)), strict=True))
# Luminance of a mask's premultiplied content (resvg's, tiny-skia's coefficients) and Lum() of
# the non-separable blend modes (W3C Compositing 1).
MASK_LUMA_R, MASK_LUMA_G, MASK_LUMA_B = 0.2125, 0.7154, 0.0721
BLEND_LUM_R, BLEND_LUM_G, BLEND_LUM_B = 0.3, 0.59, 0.11

# Cap codes (items[:, 2] of stroke items) and the SVG names they stand for.
CAP_BUTT = 0
CAP_ROUND = 1
CAP_SQUARE = 2
CAPS = {"butt": CAP_BUTT, "round": CAP_ROUND, "square": CAP_SQUARE}

# Fill item flags (items[:, 2] of fill items). ITEM_ALIASED: ``shape-rendering`` crispEdges or
# optimizeSpeed (ALIASED_RENDERING): the fine stage draws the item without anti-aliasing, coverage
# 1 where the exact area coverage is at least ALIAS_CUT, else 0. For an edge straight across a
# pixel, area ≥ 1/2 exactly when the pixel centre lies inside or on it, so this is centre
# sampling as resvg's (tiny-skia's) aliased fill draws it; 1e-4 below 1/2 so that float32
# rounding of exact ties (a centre on the edge, which resvg fills) does not drop a row. Forward
# only: the backward takes the anti-aliased coverage's slope (a straight-through gradient).
ITEM_ALIASED = 8
ALIAS_CUT = 0.4999
ALIASED_RENDERING = ("crispEdges", "optimizeSpeed")


# A stroke under a non-uniform transform: the loader stores the transform's linear part scaled to
# |det| = 1 (a b c d, SVG order) in ``Path.attrs`` under this key (never written back to SVG);
# the stroker expands the stroke in that map's preimage (where the stroke has one width: the
# scene's sqrt(|det|)-scaled one) and maps the outline forward, so widths follow the transform.
STROKE_TRANSFORM_ATTR = "svgshade-stroke-transform"


def stroke_transform(path: object) -> tuple[float, float, float, float] | None:
    """The unit-determinant linear map (a, b, c, d) a Path's stroke is drawn under, or None."""
    attrs = getattr(path, "attrs", None) or {}
    v = attrs.get(STROKE_TRANSFORM_ATTR)
    if not v:
        return None
    try:
        a, b, c, d = (float(t) for t in str(v).split())
    except ValueError:
        return None
    return (a, b, c, d) if abs(a * d - b * c) > 1e-12 else None


def aliased(path: object) -> bool:
    """Whether a scene Path is drawn without anti-aliasing: its ``shape-rendering`` attribute
    (the loader stores the computed, inherited value in ``Path.attrs``) is one of ALIASED_RENDERING."""
    attrs = getattr(path, "attrs", None) or {}
    return str(attrs.get("shape-rendering", "")).strip() in ALIASED_RENDERING

# Stroke joins (stroke_expand.py); ``arcs`` is drawn as a miter.
JOIN_MITER = 0
JOIN_MITER_CLIP = 1
JOIN_ROUND = 2
JOIN_BEVEL = 3
JOINS = {"miter": JOIN_MITER, "miter-clip": JOIN_MITER_CLIP, "round": JOIN_ROUND, "bevel": JOIN_BEVEL,
         "arcs": JOIN_MITER}

# Line flags: the line starts / ends a capped (open) subpath; other ends are round joins.
LINE_START_CAP = 1
LINE_END_CAP = 2

# Segment flags (seg_flags) bit: a straight outline line of an expanded stroke (stroke_expand.py),
# tessellated as exactly one line.
SEG_STRAIGHT = 4

# Paint records (paints[g, :]): type, spread, stop count, 3 unused, the pixel → gradient affine
# (a b c d e f), the gradient's coordinates (linear x1 y1 x2 y2; radial cx cy r fx fy fr), then
# stop offsets and stop RGBA colours.
PAINT_STRIDE = 96
PAINT_LINEAR = 1
PAINT_RADIAL = 2
SPREAD_PAD = 0
SPREAD_REFLECT = 1
SPREAD_REPEAT = 2
SPREADS = {"pad": SPREAD_PAD, "reflect": SPREAD_REFLECT, "repeat": SPREAD_REPEAT}
PAINT_AFFINE = 4
PAINT_COORDS = 10
PAINT_STOP_OFFSETS = 16
PAINT_STOP_COLORS = 32
MAX_STOPS = 16

# Tolerances: a line or span shorter than EPS_SMALL px is degenerate; alpha at or above
# 1 - ALPHA_EPS is opaque (the transmittance below it is exactly zero).
EPS_SMALL = 1e-6
ALPHA_EPS = 1e-6
ALPHA_OPAQUE = 1.0 - ALPHA_EPS

# The backward's snap shift: coordinates on exact multiples of 1/2 px (|v| < SNAP_LIMIT) sit on
# kinks where only one-sided derivatives exist; the backward moves them by +SNAP_SHIFT px first.
SNAP_SHIFT = 2.0 ** -12
SNAP_LIMIT = 2.0 ** 20

# Dispatch: workgroup size of the one-invocation-per-element passes (cubics, lines, path-tiles).
LOCAL_1D = 64

# llvmpipe (Mesa's gallivm) leaves any loop nest of an invocation after 65535 back-edges in
# total, silently. backdrop.comp sorts a tile's list only up to SORT_MAX references (a shell
# sort of that many stays far under the cap); gl.py refuses a frame whose densest tile could
# pass the cap in the fine or backward stage (TILE_LOOP_FACTOR back-edges per reference at most:
# the reference, then one per pixel of its span in the row) instead of drawing it wrong.
LLVMPIPE_LOOP_LIMIT = 65535
SORT_MAX = 2048
TILE_LOOP_FACTOR = 1 + 16
# The layered backward (backward.comp BW_BLEND_MODES) steps each END of a non-normal blend mode
# through a 16-pixel x 8-derivative loop in pass M, and replays it in passes 1 and 2. Measured on
# llvmpipe: 265 multiply layers over one tile pass the cap, 270 do not (about 225 back-edges per
# END beyond the entries' own TILE_LOOP_FACTOR); charging 240 keeps a margin.
BLEND_END_LOOP_COST = 240

#: The names emitted as ``#define NAME VALUE`` into every shader, in this order.
GLSL_NAMES = (
    "TILE", "TESS_TOL", "TESS_MAX", "TESS_MIN_SPLIT_CHORD",
    "KIND_NONZERO", "KIND_EVENODD", "KIND_STROKE",
    "KIND_BEGIN_LAYER", "KIND_END_LAYER", "KIND_BEGIN_MASK", "KIND_END_MASK", "MASK_LUMINANCE",
    "MASK_ALPHA", *_BLEND_NAMES, "MASK_LUMA_R", "MASK_LUMA_G", "MASK_LUMA_B", "BLEND_LUM_R",
    "BLEND_LUM_G", "BLEND_LUM_B",
    "CAP_BUTT", "CAP_ROUND", "CAP_SQUARE", "LINE_START_CAP", "LINE_END_CAP", "SEG_STRAIGHT",
    "ITEM_ALIASED", "ALIAS_CUT",
    "PAINT_STRIDE", "PAINT_STOP_OFFSETS", "PAINT_STOP_COLORS",
    "EPS_SMALL", "ALPHA_EPS", "SNAP_LIMIT", "LOCAL_1D", "SORT_MAX",
)


def _glsl_literal(value: int | float) -> str:
    """A GLSL literal of ``value``: ints as ints, floats with a decimal point or exponent."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"contract value {value!r} is not a number")
    if isinstance(value, int):
        return str(value)
    text = repr(float(value))
    return text if ("." in text or "e" in text) else text + ".0"


def glsl_defines() -> list[str]:
    """``#define NAME VALUE`` lines of the contract, the block the loader prepends to shaders."""
    g = globals()
    return [f"#define {name} {_glsl_literal(g[name])}" for name in GLSL_NAMES]
