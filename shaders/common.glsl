// common.glsl: shared helpers, spliced in by svgshade.raster.gl_core (after #version, #extension,
// the contract's #defines and the caller's; a shader may #define switches before including it).
// Every formula is the one of docs/architecture.md, so that the numpy twin agrees. The constants
// (TILE, TESS_*, KIND_*, CAP_*, LINE_*_CAP, PAINT_*, EPS_SMALL, ALPHA_EPS, SNAP_LIMIT, LOCAL_1D)
// are not written here: the loader emits them from svgshade/raster/contract.py.
//
// Optional switch: PAINTS_BINDING (the SSBO binding of the [G, PAINT_STRIDE] gradient records) enables
// paint_color().

// The U16 unrolls of fine.comp, backward.comp and backdrop.comp spell out 16 rows and columns.
#if TILE != 16
#error "the U16 unrolls assume TILE == 16 (svgshade/raster/contract.py)"
#endif
// Flat invocation index of a 1D dispatch folded into y by gl.groups_1d (past 65535 workgroups).
#define GLOBAL_INDEX_1D (gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x + gl_GlobalInvocationID.x)

// ---------------------------------------------------------------------------------- tessellation

vec2 bezier(vec2 p0, vec2 p1, vec2 p2, vec2 p3, float t) {
    float s = 1.0 - t;
    return (s * s * s) * p0 + (3.0 * s * s * t) * p1 + (3.0 * s * t * t) * p2 + (t * t * t) * p3;
}

// Number of lines for one cubic (Wang's bound: chord error at most TESS_TOL), at least 2 for a
// chord >= TESS_MIN_SPLIT_CHORD px. No off-canvas shortcut: tessellate does not know stroke widths.
int cubic_line_count(vec2 p0, vec2 p1, vec2 p2, vec2 p3) {
    float m = max(length(p0 - 2.0 * p1 + p2), length(p1 - 2.0 * p2 + p3));
    if (isnan(m)) return 1;
    float n = ceil(sqrt(0.75 * m / TESS_TOL));
    // At least two lines when the chord is >= TESS_MIN_SPLIT_CHORD px: with one line the handles get no gradient.
    if (length(p3 - p0) >= TESS_MIN_SPLIT_CHORD) n = max(n, 2.0);
    if (!(n >= 1.0)) return 1;
    return int(min(n, float(TESS_MAX)));
}

// ---------------------------------------------------------------------------------- binning

// A line's reach in tile units, clipped to the grid: (tx0, ty0, tx1, ty1) half-open; empty
// (tx1 <= tx0 or ty1 <= ty0) when the line is dropped.
ivec4 line_reach_tiles(vec4 ln, bool stroke, float width, float W, float H, int TX, int TY) {
    float minx = min(ln.x, ln.z), maxx = max(ln.x, ln.z);
    float miny = min(ln.y, ln.w), maxy = max(ln.y, ln.w);
    if (stroke) {
        float e = 0.5 * width + 1.0;
        minx -= e; maxx += e; miny -= e; maxy += e;
    }
    bool finite = !(any(isnan(ln)) || any(isinf(ln)));
    if (!finite || maxy < 0.0 || miny >= H || minx >= W || (stroke && maxx < 0.0)) {
        return ivec4(0);
    }
    if (!stroke) {  // a ray to the left: lines left of the canvas count in column 0
        minx = max(minx, 0.0);
        maxx = max(maxx, 0.0);
    }
    // Clamp in float first so 1e6 coordinates do not overflow the int conversion.
    float fTX = float(TX), fTY = float(TY);
    int tx0 = int(clamp(floor(minx / float(TILE)), 0.0, fTX));
    int tx1 = int(clamp(floor(maxx / float(TILE)) + 1.0, 0.0, fTX));
    int ty0 = int(clamp(floor(miny / float(TILE)), 0.0, fTY));
    int ty1 = int(clamp(floor(maxy / float(TILE)) + 1.0, 0.0, fTY));
    if (tx1 <= tx0 || ty1 <= ty0) return ivec4(0);
    return ivec4(tx0, ty0, tx1, ty1);
}

// The tiles a line adds to its item's bbox: its reach; and for a FILL line right of the canvas
// (minx >= W, dropped from the references) that overlaps the canvas rows, the last column of
// those rows. Why: the interior between the item's on-canvas lines and an edge beyond the right
// border must lie inside the bbox (a background rect larger than the canvas on every side keeps
// only its left edge, which alone would give a bbox one column wide).
ivec4 line_bbox_tiles(vec4 ln, bool stroke, float width, float W, float H, int TX, int TY) {
    ivec4 r = line_reach_tiles(ln, stroke, width, W, H, TX, TY);
    if (stroke || r.z > r.x) return r;
    float minx = min(ln.x, ln.z), miny = min(ln.y, ln.w), maxy = max(ln.y, ln.w);
    bool finite = !(any(isnan(ln)) || any(isinf(ln)));
    if (!finite || !(minx >= W) || maxy < 0.0 || miny >= H || TX <= 0) return ivec4(0);
    int ty0 = int(clamp(floor(miny / float(TILE)), 0.0, float(TY)));
    int ty1 = int(clamp(floor(maxy / float(TILE)) + 1.0, 0.0, float(TY)));
    if (ty1 <= ty0) return ivec4(0);
    return ivec4(TX - 1, ty0, TX, ty1);
}

// Signed height the line covers inside the pixel row [y, y+1].
float line_dy(vec4 ln, float y) {
    return clamp(ln.w, y, y + 1.0) - clamp(ln.y, y, y + 1.0);
}

// ---------------------------------------------------------------------------------- coverage

// Antiderivative of f(u) = clamp(1 - u, 0, 1).
float area_F(float u) {
    return u <= 0.0 ? u : (u < 1.0 ? u - 0.5 * u * u : 0.5);
}

// Mean of f(u) = clamp(1 - u, 0, 1) over [ua, ub], without the cancellation of
// (F(ub) - F(ua)) / (ub - ua) in f32 (docs/architecture.md, "Fill coverage").
float mean_f(float ua, float ub) {
    float lo = min(ua, ub), hi = max(ua, ub), L = hi - lo;
    if (L <= EPS_SMALL) return clamp(1.0 - 0.5 * (ua + ub), 0.0, 1.0);
    float m0 = clamp(lo, 0.0, 1.0), m1 = clamp(hi, 0.0, 1.0);
    float I = (min(hi, 0.0) - min(lo, 0.0)) + (m1 - m0) * (1.0 - 0.5 * (m0 + m1));
    return I / L;
}

// Row-clamped piece of a fill line: ya, yb (the line's y clamped to [py, py+1]) and xa, xb, the
// line's x there, as lambda = (y - y0)/dy clamped to [0, 1], x = x0 + lambda dx. Returns false for
// a piece of zero height (horizontal lines, rows the line misses).
bool fill_piece(vec4 ln, float py, out float ya, out float yb, out float xa, out float xb) {
    ya = clamp(ln.y, py, py + 1.0);
    yb = clamp(ln.w, py, py + 1.0);
    if (ya == yb) return false;
    float dy = ln.w - ln.y, dx = ln.z - ln.x;
    float la = clamp((ya - ln.y) / dy, 0.0, 1.0), lb = clamp((yb - ln.y) / dy, 0.0, 1.0);
    xa = ln.x + la * dx;
    xb = ln.x + lb * dx;
    return true;
}

// contrib(line, px, py) of the fill coverage integral for pixel (px, py).
float fill_contrib(vec4 ln, float px, float py) {
    float ya, yb, xa, xb;
    if (!fill_piece(ln, py, ya, yb, xa, xb)) return 0.0;
    return (yb - ya) * mean_f(xa - px, xb - px);
}

float fill_rule_cov(float acc, bool evenodd) {
    if (!evenodd) return min(abs(acc), 1.0);
    float a = mod(abs(acc), 2.0);
    return a <= 1.0 ? a : 2.0 - a;
}

// A fill item's coverage: the fill rule's, or for ITEM_ALIASED items (shape-rendering
// crispEdges / optimizeSpeed) 1 where it reaches ALIAS_CUT, else 0 (contract.py).
float item_cov(float acc, bool evenodd, bool aliased) {
    float c = fill_rule_cov(acc, evenodd);
    return aliased ? (c >= ALIAS_CUT ? 1.0 : 0.0) : c;
}

// Stroke coverage of one line at pixel centre c; flags bit0/bit1 mark capped ends (else joins).
// Distance terms are the exact 1-D overlap clamp(min(h + 0.5 - dist, 2h), 0, 1); butt and square
// caps multiply the whole line by a ramp in the signed distance past that end (continuous).
float stroke_line_cov(vec4 ln, int flags, int cap, float h, vec2 c) {
    vec2 p0 = ln.xy, p1 = ln.zw, d = p1 - p0;
    float len = length(d);
    bool start_cap = (flags & LINE_START_CAP) != 0, end_cap = (flags & LINE_END_CAP) != 0;
    if (len < EPS_SMALL) {
        if ((start_cap || end_cap) && cap == CAP_BUTT) return 0.0;
        return clamp(min(h + 0.5 - length(c - p0), 2.0 * h), 0.0, 1.0);
    }
    vec2 u = d / len, w = c - p0;
    float along = dot(w, u);
    float t = along / len;
    float q = abs(u.x * w.y - u.y * w.x);
    bool flat_cap = cap != CAP_ROUND;
    float ext = cap == CAP_SQUARE ? h : 0.0;
    bool use_end = (t < 0.0 && !(start_cap && flat_cap)) || (t > 1.0 && !(end_cap && flat_cap));
    float dist = use_end ? length(c - (t > 1.0 ? p1 : p0)) : q;
    float cov = clamp(min(h + 0.5 - dist, 2.0 * h), 0.0, 1.0);
    if (end_cap && flat_cap) cov *= clamp(ext + 0.5 - (along - len), 0.0, 1.0);
    if (start_cap && flat_cap) cov *= clamp(ext + 0.5 + along, 0.0, 1.0);
    return cov;
}

// ---------------------------------------------------------------------------------- paints

#ifdef PAINTS_BINDING
layout(std430, binding = PAINTS_BINDING) readonly buffer PaintsBuf { float paints[]; };

// Gradient parameter of record g at pixel-space point p, spread applied (in [0, 1]).
float paint_t(int g, vec2 p) {
    int b = g * PAINT_STRIDE;
    float type = paints[b + 0], spread = paints[b + 1];
    vec2 q = vec2(paints[b + 4] * p.x + paints[b + 6] * p.y + paints[b + 8],
                  paints[b + 5] * p.x + paints[b + 7] * p.y + paints[b + 9]);
    float t;
    if (type < 1.5) {
        vec2 a = vec2(paints[b + 10], paints[b + 11]);
        vec2 v = vec2(paints[b + 12], paints[b + 13]) - a;
        float vv = dot(v, v);
        t = vv > 0.0 ? dot(q - a, v) / vv : 0.0;
    } else {
        vec2 cc = vec2(paints[b + 10], paints[b + 11]);
        float r = paints[b + 12];
        vec2 f = vec2(paints[b + 13], paints[b + 14]);
        float fr = paints[b + 15], dr = r - fr;
        // Point on the circle centred f + t (c - f) with radius fr + t (r - fr) (SVG 2's focal
        // radius fr): the larger t solving |q - f - t (c - f)| = fr + t (r - fr), in the
        // cancellation-free form C / (B + sqrt(B^2 - A C)); t < 0 inside the focal circle.
        vec2 d = cc - f, w = q - f;
        float A = dot(d, d) - dr * dr, B = dot(w, d) + fr * dr, C = dot(w, w) - fr * fr;
        float den = B + sqrt(max(B * B - A * C, 0.0));
        t = abs(den) > 1e-12 ? C / den : 0.0;
        if (r <= 0.0) t = 1.0;  // degenerate circle: the last stop
    }
    // pad: t stays as it is; below the first stop offset the first colour, from the last
    // offset on the last (so a stop repeated at offset 0 does not paint the pad region)
    if (spread < 0.5) {
    } else if (spread < 1.5) {
        t = mod(t, 2.0);
        t = t <= 1.0 ? t : 2.0 - t;
    } else {
        t = t - floor(t);
    }
    return t;
}

// paint_t with its partials (twin: svgshade/raster/paint_grad.py): dt/d(coords) in dc0 (record
// entries 10-13: linear x1 y1 x2 y2; radial cx cy r fx) and dc1 (14-15: radial fy fr), dt/dq at
// the gradient-space point q; the spread's slope (-1 on a reflected half) is folded in. Radial:
// the implicit derivative of |q - f - t (c - f)| = fr + t (r - fr), 0 where the root is degenerate.
float paint_t_grad(int g, vec2 p, out vec4 dc0, out vec2 dc1, out vec2 dq) {
    int b = g * PAINT_STRIDE;
    float type = paints[b + 0], spread = paints[b + 1];
    vec2 q = vec2(paints[b + 4] * p.x + paints[b + 6] * p.y + paints[b + 8],
                  paints[b + 5] * p.x + paints[b + 7] * p.y + paints[b + 9]);
    float t = 0.0;
    dc0 = vec4(0.0);
    dc1 = vec2(0.0);
    dq = vec2(0.0);
    if (type < 1.5) {
        vec2 a = vec2(paints[b + 10], paints[b + 11]);
        vec2 v = vec2(paints[b + 12], paints[b + 13]) - a;
        float vv = dot(v, v);
        if (vv > 0.0) {
            vec2 w = q - a;
            t = dot(w, v) / vv;
            vec2 dv = w / vv - 2.0 * t * v / vv;
            dc0 = vec4(-v / vv - dv, dv);
            dq = v / vv;
        }
    } else {
        vec2 cc = vec2(paints[b + 10], paints[b + 11]);
        float r = paints[b + 12];
        vec2 f = vec2(paints[b + 13], paints[b + 14]);
        float fr = paints[b + 15], dr = r - fr;
        vec2 d = cc - f, w = q - f;
        float A = dot(d, d) - dr * dr, B = dot(w, d) + fr * dr, C = dot(w, w) - fr * fr;
        float den = B + sqrt(max(B * B - A * C, 0.0));
        bool ok = abs(den) > 1e-12;
        t = ok ? C / den : 0.0;
        if (r <= 0.0) {
            t = 1.0;
        } else if (ok) {
            vec2 u = w - t * d;
            float rho = fr + t * dr;
            float ft = dot(u, d) + rho * dr;
            if (abs(ft) > 1e-12) {
                float inv = 1.0 / ft;
                dc0 = vec4(-t * u * inv, -rho * t * inv, -(1.0 - t) * u.x * inv);
                dc1 = vec2(-(1.0 - t) * u.y * inv, -rho * (1.0 - t) * inv);
                dq = u * inv;
            }
        }
    }
    float sg = 1.0;
    if (spread < 0.5) {
    } else if (spread < 1.5) {
        t = mod(t, 2.0);
        if (t > 1.0) {
            t = 2.0 - t;
            sg = -1.0;
        }
    } else {
        t = t - floor(t);
    }
    dc0 *= sg;
    dc1 *= sg;
    dq *= sg;
    return t;
}

vec4 paint_stop_color(int g, int k) {
    int o = g * PAINT_STRIDE + PAINT_STOP_COLORS + 4 * k;
    return vec4(paints[o], paints[o + 1], paints[o + 2], paints[o + 3]);
}

// Straight RGBA of record g at parameter t: the stops interpolated (alpha not yet times
// item_color.a). Stop offsets ascend; t below the first / from the last on takes its colour;
// between, the interval [o_k, o_k+1) that holds t (at a repeated offset the later stop wins).
vec4 paint_color_t(int g, float t) {
    int b = g * PAINT_STRIDE;
    int n = int(paints[b + 2]);
    if (n <= 0) return vec4(0.0);
    if (t < paints[b + PAINT_STOP_OFFSETS]) return paint_stop_color(g, 0);
    int last = n - 1;
    if (t >= paints[b + PAINT_STOP_OFFSETS + last]) return paint_stop_color(g, last);
    for (int k = 0; k < last; ++k) {
        float o0 = paints[b + PAINT_STOP_OFFSETS + k], o1 = paints[b + PAINT_STOP_OFFSETS + 1 + k];
        if (t < o1) {
            float s = o1 > o0 ? (t - o0) / (o1 - o0) : 1.0;
            return mix(paint_stop_color(g, k), paint_stop_color(g, k + 1), s);
        }
    }
    return paint_stop_color(g, last);
}

// Straight RGBA of gradient record g at pixel-space point p (alpha not yet times item alpha).
vec4 paint_color(int g, vec2 p) {
    return paint_color_t(g, paint_t(g, p));
}
#endif

// ---------------------------------------------------------------------------------- layers
// The blend stack's math (fine.comp, LAYER_DEPTH > 0): the formulas of svgshade/raster/blend.py
// (W3C Compositing and Blending 1, premultiplied colours), its numpy twin's and composite.py's.
#if defined(LAYER_DEPTH) && LAYER_DEPTH > 0
float bl_safe(float d) { return abs(d) > 1e-12 ? d : 1.0; }

vec3 bl_straight(vec3 c, float a) { return a > 0.0 ? clamp(c / a, 0.0, 1.0) : vec3(0.0); }

float bl_screen(float cb, float cs) { return cb + cs - cb * cs; }

float bl_hard_light(float cb, float cs) { return cs <= 0.5 ? cb * 2.0 * cs : bl_screen(cb, 2.0 * cs - 1.0); }

// B(Cb, Cs) of a separable mode on one straight channel.
float bl_separable(int mode, float cb, float cs) {
    if (mode == BLEND_MULTIPLY) return cb * cs;
    if (mode == BLEND_SCREEN) return bl_screen(cb, cs);
    if (mode == BLEND_OVERLAY) return bl_hard_light(cs, cb);
    if (mode == BLEND_DARKEN) return min(cb, cs);
    if (mode == BLEND_LIGHTEN) return max(cb, cs);
    if (mode == BLEND_COLOR_DODGE) return cb <= 0.0 ? 0.0 : (cs >= 1.0 ? 1.0 : min(cb / bl_safe(1.0 - cs), 1.0));
    if (mode == BLEND_COLOR_BURN) return cb >= 1.0 ? 1.0 : (cs <= 0.0 ? 0.0 : 1.0 - min((1.0 - cb) / bl_safe(cs), 1.0));
    if (mode == BLEND_HARD_LIGHT) return bl_hard_light(cb, cs);
    if (mode == BLEND_SOFT_LIGHT) {
        float d = cb <= 0.25 ? ((16.0 * cb - 12.0) * cb + 4.0) * cb : sqrt(max(cb, 0.25));
        return cs <= 0.5 ? cb - (1.0 - 2.0 * cs) * cb * (1.0 - cb) : cb + (2.0 * cs - 1.0) * (d - cb);
    }
    if (mode == BLEND_DIFFERENCE) return abs(cb - cs);
    if (mode == BLEND_EXCLUSION) return cb + cs - 2.0 * cb * cs;
    return cs;  // normal
}

float bl_lum(vec3 c) { return BLEND_LUM_R * c.r + BLEND_LUM_G * c.g + BLEND_LUM_B * c.b; }

float bl_max3(vec3 c) { return max(max(c.r, c.g), c.b); }

float bl_min3(vec3 c) { return min(min(c.r, c.g), c.b); }

vec3 bl_clip_color(vec3 c) {
    float l = bl_lum(c), n = bl_min3(c), x = bl_max3(c);
    if (n < 0.0) c = l + (c - l) * l / bl_safe(l - n);
    if (x > 1.0) c = l + (c - l) * (1.0 - l) / bl_safe(x - l);
    return c;
}

vec3 bl_set_lum(vec3 c, float l) { return bl_clip_color(c + (l - bl_lum(c))); }

vec3 bl_set_sat(vec3 c, float s) {
    float mx = bl_max3(c), mn = bl_min3(c);
    return mx > mn ? (c - mn) * s / bl_safe(mx - mn) : vec3(0.0);
}

// src composited onto dst (premultiplied) with blend mode `mode` and source-over.
vec4 blend_px(vec4 src, vec4 dst, int mode) {
    if (mode == BLEND_NORMAL) return src + (1.0 - src.a) * dst;
    float as_ = src.a, ab = dst.a;
    vec3 cs = bl_straight(src.rgb, as_), cb = bl_straight(dst.rgb, ab);
    vec3 b;
    if (mode == BLEND_HUE) b = bl_set_lum(bl_set_sat(cs, bl_max3(cb) - bl_min3(cb)), bl_lum(cb));
    else if (mode == BLEND_SATURATION) b = bl_set_lum(bl_set_sat(cb, bl_max3(cs) - bl_min3(cs)), bl_lum(cb));
    else if (mode == BLEND_COLOR) b = bl_set_lum(cs, bl_lum(cb));
    else if (mode == BLEND_LUMINOSITY) b = bl_set_lum(cb, bl_lum(cs));
    else b = vec3(bl_separable(mode, cb.r, cs.r), bl_separable(mode, cb.g, cs.g), bl_separable(mode, cb.b, cs.b));
    return vec4((1.0 - ab) * src.rgb + (1.0 - as_) * dst.rgb + as_ * ab * b, as_ + ab - as_ * ab);
}

// The coverage a mask's premultiplied content gives: luminance (MASK_LUMINANCE) or alpha.
float mask_px(vec4 c, int kind) {
    return kind == MASK_ALPHA ? c.a : MASK_LUMA_R * c.r + MASK_LUMA_G * c.g + MASK_LUMA_B * c.b;
}
#endif
