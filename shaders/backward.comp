// @float-atomics-extension@ (gl_backward.py puts the #extension line here for the fast path)
// backward.comp: per-pixel gradients of the composite, reduced to lines, colours and widths
// (docs/architecture.md, "Stage 4: backward"). The numpy twin is svgshade/raster/backward.py.
//
// One workgroup per 16x16 tile, one invocation per pixel ROW, the row's 16 pixels in registers
// (the layout of fine.comp: llvmpipe runs 8 lanes per SIMD instruction, so a lane per row makes a
// reference line cost 2 SIMD passes per tile instead of 32). Items come from the tile's item list
// (tile_item_start / tile_items, as fine.comp), in draw order.
//   pass 1 (bottom-up): coverage of every item; per pixel z = topmost item with
//           alpha >= 1 - ALPHA_EPS and sum_{j>z} log(1 - alpha_j);
//   pass 2 (bottom-up): coverage again, composite R, and from z on dL/dalpha_k =
//           T_k g.(c_k - R_{k-1}) with T_k = exp(sum_{j>k} log(1 - alpha_j)) (the contract's
//           passes 2 and 3 in one loop; items below every pixel's z skip the gradient work).
// Per item and row: dL/dacc (fills) or the arg-max line's partials (strokes) per pixel; then per
// reference the row sum of that line's partials. Fast path (BW_FLOAT_ATOMICS, with
// GL_NV/EXT_shader_atomic_float, extension line added by gl_backward.py): every non-zero row sum
// is atomicAdd-ed into grad_lines, the colour / width row sums into grad_color / grad_width.
// Fallback (no extension): the 16 row sums of up to 16 references are added in shared memory and
// written to one slot per (path-tile, reference); colour / width row sums go to one slot per
// (path-tile, row); reduce.comp sums the slots. Backdrop gradients G[path-tile][row] are stored
// plainly (one writer each); reduce.comp turns them into line gradients.
//
// Defines from gl_backward.py: PAINTS_BINDING 5, HAS_STROKES, HAS_PAINTS, optional BW_FLOAT_ATOMICS,
// PAINT_GRAD 1 (dL/d(paint records) of the gradient paints, only when some Gradient holds tensors),
// BW_COV_OUT 1 for fine's mode 2: grad_cov [H, W] is dL/dC of C = 1 - prod(1 - cov), the items drawn
// opaque white without paints, composited and differentiated beside the image in the same passes
// (its own z and log-transmittance, ZQ / LQ), adding dL/dC T'_k (1 - C_{k-1}) to dL/dcov_k.
#ifndef HAS_STROKES
#define HAS_STROKES 1
#endif
#ifndef HAS_PAINTS
#define HAS_PAINTS 1
#endif
// BW_LAYERS D > 0: the item list holds layer markers (tile_items[j].y == -1, contract.py
// KIND_BEGIN_LAYER ...), at most D open at once; END_LAYERs of other blend modes than
// source-over need BW_BLEND_MODES as well. The twin is backward.py's layer_step_grad. Per tile, in global
// scratch (binding 15, layer_buf, where grad_cov sits otherwise: mode 0 only):
//   pass 1 replays the forward with its blend stack (D stack units) and keeps, per marker m, the
//          buffer its END closes and the one it pops (units D + 2m, D + 2m + 1), and per segment
//          s (the items between two markers) its z and log-transmittance above z (unit D+2M+2s+1);
//   pass M walks the markers top-down with the adjoint of the current buffer: per segment it
//          stores that adjoint (unit D + 2M + 2s), folds in the segment's transmittance, and steps
//          it through the END (source-over's or the mask's vector-Jacobian product; the adjoint
//          of the buffer below waits in the stack units until its BEGIN); the opacity's row sums
//          go to layer_buf[u_opg_base + (marker ordinal) * 16 + row] (gl_backward.py adds them);
//   pass 2 is today's, with G, z and the log-transmittance reloaded at every segment and R
//          rebuilt at every marker from the saved buffer below.
// A unit is 256 vec4 (one per pixel of the tile, pixel-major: i * 16 + row). A segment without
// items stores nothing (z = -1, log T = 0; every reader checks the list the same way). Tiles
// without markers have no units and run today's code.
#ifndef BW_LAYERS
#define BW_LAYERS 0
#endif
#ifndef BW_BLEND_MODES
#define BW_BLEND_MODES 0
#endif
#if BW_LAYERS > 0
#define LAYER_DEPTH BW_LAYERS
#endif
#include "common.glsl"

#define U16(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15)

layout(local_size_x = TILE, local_size_y = 1, local_size_z = 1) in;

layout(std430, binding = 0) readonly buffer LinesBuf { vec4 lines[]; };
layout(std430, binding = 1) readonly buffer LineFlagsBuf { int line_flags[]; };
layout(std430, binding = 2) readonly buffer ItemsBuf { ivec4 items[]; };
layout(std430, binding = 3) readonly buffer ItemColorBuf { vec4 item_color[]; };
layout(std430, binding = 4) readonly buffer ItemWidthBuf { float item_width[]; };
// binding 5: paints (common.glsl, PAINTS_BINDING)
layout(std430, binding = 6) readonly buffer TileItemStartBuf { int tile_item_start[]; };  // [TX*TY+1]
layout(std430, binding = 7) readonly buffer TileItemsBuf { ivec2 tile_items[]; };  // [PT] (item, pt)
layout(std430, binding = 8) readonly buffer TileStartBuf { int tile_start[]; };
layout(std430, binding = 9) readonly buffer TileRefsBuf { int tile_refs[]; };
layout(std430, binding = 10) readonly buffer TileBackdropBuf { float tile_backdrop[]; };
layout(std430, binding = 11) readonly buffer GradImageBuf { vec4 grad_image[]; };
// fast path: grad_lines [L*4]; fallback: per-reference slots [R*4]
layout(std430, binding = 12) buffer OutLinesBuf { float out_lines[]; };
// fast path: grad_color [I*4], then grad_width [I] from u_width_base;
// fallback: per (path-tile, row) colour slots [PT*16*4], then width slots [PT*16] from u_width_base;
// both: the backdrop gradients G [PT*16] from u_row_base
layout(std430, binding = 13) buffer OutItemsBuf { float out_items[]; };
// per-pixel coverage cache of the path-tiles that have references, written by pass 1, read by
// pass 2 (BW_COV_CACHE 1): [0, PT) the cache slot of each path-tile (int bits, -1 none), from
// u_fix_base the BW_SNAP backdrop counts [PT*16] (int bits, backward_prep.comp), then from
// u_cache_base per slot 256 floats (fills acc, strokes cov, at slot*256 + row*16 + i), then from
// +u_arg_base (relative) the strokes' arg-max reference (int bits) at the same offsets
layout(std430, binding = 14) buffer CovCacheBuf { float cov_cache[]; };
#ifndef BW_COV_OUT
#define BW_COV_OUT 0
#endif
#if BW_COV_OUT && BW_LAYERS > 0
#error "layer markers are differentiated in mode 0 only"
#endif
#if BW_COV_OUT
layout(std430, binding = 15) readonly buffer GradCovBuf { float grad_cov[]; };  // [H, W]
#endif
#if BW_LAYERS > 0
// [0, TX*TY): each tile's first unit (int bits, -1: no markers); [TX*TY, 2*TX*TY + 1): the
// marker ordinal of each tile's first marker (int bits, a prefix sum); opacity row sums from
// u_opg_base; units from u_unit_base.
// (as vec4: one 16-byte access per pixel; u_opg_base and u_unit_base are multiples of 4 floats)
layout(std430, binding = 15) buffer LayerBuf { vec4 layer_buf[]; };
#define LB_FLOAT(k) layer_buf[(k) >> 2][(k) & 3]
uniform int u_opg_base;
uniform int u_unit_base;
int ls_u0;  // this tile's first unit
vec4 ls_get(int u, int p) {
    return layer_buf[(u_unit_base >> 2) + (ls_u0 + u) * 256 + p];
}
void ls_set(int u, int p, vec4 v) {
    layer_buf[(u_unit_base >> 2) + (ls_u0 + u) * 256 + p] = v;
}
// the segment statistics (z, log T above z) of the segment that ends, and a fresh start
#define LS_STAT_PX(i) ls_set(u_, i * TILE + row, vec4(intBitsToFloat(ZI[i]), LS[i], 0.0, 0.0)); ZI[i] = -1; LS[i] = 0.0;
#define LS_PUSH_PX(i) ls_set(sp, i * TILE + row, R[i]); R[i] = vec4(0.0);
// pass M: store a segment's adjoint, fold in its transmittance
#define LS_ADJ_PX(i) { ls_set(u_, i * TILE + row, G[i]); vec4 st_ = ls_get(u_ + 1, i * TILE + row); \
        G[i] *= floatBitsToInt(st_.x) >= 0 ? 0.0 : exp(st_.y); }
#define LS_GTAKE_PX(i) G[i] = ls_get(u_, i * TILE + row);
// pass 2: a segment's adjoint and statistics
#define LS_STATLOAD_PX(i) { vec4 st_ = ls_get(u_ + 1, i * TILE + row); ZI[i] = floatBitsToInt(st_.x); LS[i] = st_.y; }
#define LS_SEG_PX(i) { G[i] = ls_get(u_, i * TILE + row); vec4 st_ = ls_get(u_ + 1, i * TILE + row); \
        ZI[i] = floatBitsToInt(st_.x); LS[i] = st_.y; }

// One END of the forward on one pixel: source-over of the faded layer, or the mask's product.
vec4 ls_blend(bool masking, int code, float op, vec4 top, vec4 below) {
    return masking ? below * mask_px(top, code) : op * top + (1.0 - op * top.a) * below;
}
// pass 1: the END on R, saving the buffer it closes (unit u_) and the one below (u_ + 1, from
// stack unit sp)
#define LS_END1_PX(i) { int p_ = i * TILE + row; vec4 b_ = ls_get(sp, p_); ls_set(u_, p_, R[i]); \
        ls_set(u_ + 1, p_, b_); R[i] = ls_blend(masking, code, op, R[i], b_); }
// pass M: the adjoint G through the END (G: dL/d(its output) in, dL/d(the buffer it closed) out;
// dL/d(the buffer below) to stack unit sp). Source-over: out = s + (1 - s.a) d with s = op * top;
// mask: out = d * m(top).
#define LS_ENDM_PX(i) { int p_ = i * TILE + row; vec4 t_ = ls_get(u_, p_), b_ = ls_get(u_ + 1, p_); \
        float dd_ = dot(G[i], b_); \
        if (masking) { ls_set(sp, p_, mask_px(t_, code) * G[i]); G[i] = dd_ * dmask; } \
        else { vec4 ds_ = G[i] - vec4(0.0, 0.0, 0.0, dd_); dop += dot(ds_, t_); \
               ls_set(sp, p_, (1.0 - op * t_.a) * G[i]); G[i] = op * ds_; } }
// pass 2: R after the END, from the saved buffer below
#define LS_END2_PX(i) R[i] = ls_blend(masking, code, op, R[i], ls_get(u_ + 1, i * TILE + row));
#if BW_BLEND_MODES
// ---- blend modes other than source-over (BW_BLEND_MODES): blend_px's vector-Jacobian product
// from 8 forward-mode derivatives (one per input channel) of the formulas of common.glsl's
// blend_px, with torch's conventions at the kinks, as the twin's autograd over blend.py takes
// them: clamp passes the derivative at its bounds, min / max of two split it at a tie, the
// channel max / min of the non-separable modes share it among tied channels, abs has 0 at 0, a
// where() takes the branch it picks, _safe's substitute 1 is a constant.
float jv_safe(float d, float dd, out float ds) {
    bool ok = abs(d) > 1e-12;
    ds = ok ? dd : 0.0;
    return ok ? d : 1.0;
}

vec3 jv_straight(vec3 c, float a, vec3 dc, float da, out vec3 dv) {
    if (!(a > 0.0)) {
        dv = vec3(0.0);
        return vec3(0.0);
    }
    vec3 q = c / a;
    dv = (dc - q * da) / a * vec3(greaterThanEqual(q, vec3(0.0))) * vec3(lessThanEqual(q, vec3(1.0)));
    return clamp(q, 0.0, 1.0);
}

// hard_light(b, s) = s <= 0.5 ? 2 b s : screen(b, 2 s - 1)
float jv_hard(float b, float db, float s, float ds, out float dB) {
    if (s <= 0.5) {
        dB = 2.0 * (db * s + b * ds);
        return 2.0 * b * s;
    }
    float t = 2.0 * s - 1.0, dt = 2.0 * ds;
    dB = db * (1.0 - t) + dt * (1.0 - b);
    return b + t - b * t;
}

float jv_separable(int mode, float cb, float db, float cs, float ds, out float dB) {
    if (mode == BLEND_MULTIPLY) { dB = db * cs + cb * ds; return cb * cs; }
    if (mode == BLEND_SCREEN) { dB = db * (1.0 - cs) + ds * (1.0 - cb); return cb + cs - cb * cs; }
    if (mode == BLEND_OVERLAY) return jv_hard(cs, ds, cb, db, dB);
    if (mode == BLEND_DARKEN) { dB = cb < cs ? db : (cs < cb ? ds : 0.5 * (db + ds)); return min(cb, cs); }
    if (mode == BLEND_LIGHTEN) { dB = cb > cs ? db : (cs > cb ? ds : 0.5 * (db + ds)); return max(cb, cs); }
    if (mode == BLEND_COLOR_DODGE) {
        dB = 0.0;
        if (cb <= 0.0) return 0.0;
        if (cs >= 1.0) return 1.0;
        float dden, den = jv_safe(1.0 - cs, -ds, dden);
        float q = cb / den;
        if (q > 1.0) return 1.0;
        dB = (db - q * dden) / den;
        return q;
    }
    if (mode == BLEND_COLOR_BURN) {
        dB = 0.0;
        if (cb >= 1.0) return 1.0;
        if (cs <= 0.0) return 0.0;
        float dden, den = jv_safe(cs, ds, dden);
        float q = (1.0 - cb) / den;
        if (q > 1.0) return 0.0;
        dB = -(-db - q * dden) / den;
        return 1.0 - q;
    }
    if (mode == BLEND_HARD_LIGHT) return jv_hard(cb, db, cs, ds, dB);
    if (mode == BLEND_SOFT_LIGHT) {
        float d, dd;
        if (cb <= 0.25) {
            d = ((16.0 * cb - 12.0) * cb + 4.0) * cb;
            dd = ((48.0 * cb - 24.0) * cb + 4.0) * db;
        } else {
            d = sqrt(cb);
            dd = 0.5 / d * db;
        }
        if (cs <= 0.5) {
            dB = db + 2.0 * ds * cb * (1.0 - cb) - (1.0 - 2.0 * cs) * (1.0 - 2.0 * cb) * db;
            return cb - (1.0 - 2.0 * cs) * cb * (1.0 - cb);
        }
        dB = db + 2.0 * ds * (d - cb) + (2.0 * cs - 1.0) * (dd - db);
        return cb + (2.0 * cs - 1.0) * (d - cb);
    }
    if (mode == BLEND_DIFFERENCE) { dB = sign(cb - cs) * (db - ds); return abs(cb - cs); }
    if (mode == BLEND_EXCLUSION) { dB = db + ds - 2.0 * (db * cs + cb * ds); return cb + cs - 2.0 * cb * cs; }
    dB = ds;
    return cs;
}

float jv_max3(vec3 c, vec3 dc, out float dm) {
    float m = bl_max3(c);
    vec3 e = vec3(equal(c, vec3(m)));
    dm = dot(e, dc) / (e.r + e.g + e.b);
    return m;
}

float jv_min3(vec3 c, vec3 dc, out float dm) {
    float m = bl_min3(c);
    vec3 e = vec3(equal(c, vec3(m)));
    dm = dot(e, dc) / (e.r + e.g + e.b);
    return m;
}

vec3 jv_clip_color(vec3 c, vec3 dc, out vec3 dv) {
    float l = bl_lum(c), dl = bl_lum(dc), dn, dx;
    float n = jv_min3(c, dc, dn), x = jv_max3(c, dc, dx);
    if (n < 0.0) {
        float dden, den = jv_safe(l - n, dl - dn, dden);
        vec3 w = (c - l) * l, dw = (dc - dl) * l + (c - l) * dl;
        dc = dl + (dw - w / den * dden) / den;
        c = l + w / den;
    }
    if (x > 1.0) {
        float dden, den = jv_safe(x - l, dx - dl, dden);
        vec3 w = (c - l) * (1.0 - l), dw = (dc - dl) * (1.0 - l) - (c - l) * dl;
        dc = dl + (dw - w / den * dden) / den;
        c = l + w / den;
    }
    dv = dc;
    return c;
}

vec3 jv_set_lum(vec3 c, vec3 dc, float l, float dl, out vec3 dv) {
    return jv_clip_color(c + (l - bl_lum(c)), dc + (dl - bl_lum(dc)), dv);
}

vec3 jv_set_sat(vec3 c, vec3 dc, float s, float ds, out vec3 dv) {
    float dmx, dmn;
    float mx = jv_max3(c, dc, dmx), mn = jv_min3(c, dc, dmn);
    if (!(mx > mn)) {
        dv = vec3(0.0);
        return vec3(0.0);
    }
    float dden, den = jv_safe(mx - mn, dmx - dmn, dden);
    vec3 w = (c - mn) * s, dw = (dc - dmn) * s + (c - mn) * ds;
    dv = (dw - w / den * dden) / den;
    return w / den;
}

float jv_sat(vec3 c, vec3 dc, out float ds) {
    float dmx, dmn;
    float s = jv_max3(c, dc, dmx) - jv_min3(c, dc, dmn);
    ds = dmx - dmn;
    return s;
}

// d blend_px(src, dst, mode) in the direction (dsrc, ddst)
vec4 jv_blend(vec4 src, vec4 dst, vec4 dsrc, vec4 ddst, int mode) {
    float as_ = src.a, ab = dst.a, das = dsrc.a, dab = ddst.a;
    vec3 dcs, dcb;
    vec3 cs = jv_straight(src.rgb, as_, dsrc.rgb, das, dcs), cb = jv_straight(dst.rgb, ab, ddst.rgb, dab, dcb);
    vec3 b, db;
    if (mode == BLEND_HUE || mode == BLEND_SATURATION) {
        bool hue = mode == BLEND_HUE;
        float dsat, sat = jv_sat(hue ? cb : cs, hue ? dcb : dcs, dsat);
        vec3 dt, t = jv_set_sat(hue ? cs : cb, hue ? dcs : dcb, sat, dsat, dt);
        b = jv_set_lum(t, dt, bl_lum(cb), bl_lum(dcb), db);
    } else if (mode == BLEND_COLOR) {
        b = jv_set_lum(cs, dcs, bl_lum(cb), bl_lum(dcb), db);
    } else if (mode == BLEND_LUMINOSITY) {
        b = jv_set_lum(cb, dcb, bl_lum(cs), bl_lum(dcs), db);
    } else {
        b.r = jv_separable(mode, cb.r, dcb.r, cs.r, dcs.r, db.r);
        b.g = jv_separable(mode, cb.g, dcb.g, cs.g, dcs.g, db.g);
        b.b = jv_separable(mode, cb.b, dcb.b, cs.b, dcs.b, db.b);
    }
    vec3 drgb = -dab * src.rgb + (1.0 - ab) * dsrc.rgb - das * dst.rgb + (1.0 - as_) * ddst.rgb
        + (das * ab + as_ * dab) * b + as_ * ab * db;
    return vec4(drgb, das + dab - das * ab - as_ * dab);
}

// The END of a blend mode on this row, forward (pass 1: R in unit ut, the buffer below in
// below_u, saved to ut + 1 when save; the result to out_u), in a loop so that blend_px is not
// inlined 16 times.
void ls_mode_end(int code, float op, int ut, int below_u, int out_u, bool save, int row) {
    for (int q = 0; q < TILE; ++q) {
        int p = q * TILE + row;
        vec4 top = ls_get(ut, p), below = ls_get(below_u, p);
        if (save) ls_set(ut + 1, p, below);
        ls_set(out_u, p, blend_px(op * top, below, code));
    }
}

// Its adjoint: unit us holds dL/d(its output) on entry and dL/d(the buffer below) on exit;
// dL/d(the buffer it closed) replaces that buffer in unit ut. Returns the row's dL/d(opacity).
float ls_mode_end_grad(int code, float op, int ut, int us, int row) {
    float dop = 0.0;
    for (int q = 0; q < TILE; ++q) {
        int p = q * TILE + row;
        vec4 B = ls_get(us, p), top = ls_get(ut, p), below = ls_get(ut + 1, p);
        vec4 src = op * top, gs = vec4(0.0), gd = vec4(0.0);
        for (int k = 0; k < 8; ++k) {
            vec4 e = vec4(equal(ivec4(k & 3), ivec4(0, 1, 2, 3)));
            float v = dot(B, jv_blend(src, below, k < 4 ? e : vec4(0.0), k < 4 ? vec4(0.0) : e, code));
            gs += k < 4 ? v * e : vec4(0.0);
            gd += k < 4 ? vec4(0.0) : v * e;
        }
        dop += dot(gs, top);
        ls_set(us, p, gd);
        ls_set(ut, p, op * gs);
    }
    return dop;
}
#define LS_RPUT_PX(i) ls_set(u_, i * TILE + row, R[i]);
#define LS_RTAKE_PX(i) R[i] = ls_get(u_, i * TILE + row);
#define LS_GSET_PX(i) ls_set(sp, i * TILE + row, G[i]);
#endif
#endif
// BW_Z_IN: pass 1's results per pixel, fine.comp's z_out [H, W] of the forward of this very
// frame (same items, colours and coverage: gl_backward.py only sets it without the snap shift,
// without paints and without the coverage cache, so cov_cache is free: z_out is bound there, 4
// floats per pixel, as a 17th block would pass the 16 storage blocks GL guarantees); the pass is
// then skipped.
#ifndef BW_Z_IN
#define BW_Z_IN 0
#endif

// Contract (twin's snap_shift): line coordinates that are exact multiples of 1/2 px (|v| < 2^20)
// are moved by +BW_SNAP before the backward evaluates anything, so pixel-aligned geometry gets
// the (+x, +y) one-sided derivative instead of the zero the strict rules give on the kinks.
vec4 bw_snap(vec4 v) {
#ifdef BW_SNAP
    vec4 t = 2.0 * v;
    vec4 on = vec4(equal(floor(t), t)) * vec4(lessThan(abs(v), vec4(SNAP_LIMIT)));
    return v + on * BW_SNAP;
#else
    return v;
#endif
}

uniform int u_width;
uniform int u_height;
uniform int u_width_base;
uniform int u_row_base;
uniform int u_arg_base;
uniform int u_cache_base;
uniform int u_fix_base;  // BW_SNAP: backdrop change of the moved lines, in BW_SNAP units
#ifndef BW_COV_CACHE
#define BW_COV_CACHE 1
#endif

// PAINT_GRAD: dL/d(paint records) in out_items: from u_pg_base the slot of each path-tile [PT]
// (int bits, -1: not a paint item's), from u_pg_base + u_pg_slots one PAINT_STRIDE record per
// (slot, row); gl_backward.py sums the slots per paint
uniform int u_pg_base;
uniform int u_pg_slots;
#ifndef PAINT_GRAD
#define PAINT_GRAD 0
#endif

#if PAINT_GRAD
void bw_add4(int o, vec4 v) {
    out_items[o] += v.x;
    out_items[o + 1] += v.y;
    out_items[o + 2] += v.z;
    out_items[o + 3] += v.w;
}

// dL/d(record g) of one pixel from dL/d(its straight paint colour) dpc, added to this row's slot
// out_items[ob, ob + PAINT_STRIDE) (one writer per slot, the row's invocation: no atomics, and
// the same sums on both reduction paths). Twin: paint_grad.py's paint_record_grad; the stop
// interval is paint_color_t's.
void bw_paint_grad(int g, vec2 p, vec4 dpc, int ob) {
    int b = g * PAINT_STRIDE;
    int n = int(paints[b + 2]);
    if (n <= 0) return;
    vec4 dc0;
    vec2 dc1, dq;
    float t = paint_t_grad(g, p, dc0, dc1, dq);
    int last = n - 1;
    int oc = ob + PAINT_STOP_COLORS;
    if (t < paints[b + PAINT_STOP_OFFSETS]) {
        bw_add4(oc, dpc);
        return;
    }
    if (t >= paints[b + PAINT_STOP_OFFSETS + last]) {
        bw_add4(oc + 4 * last, dpc);
        return;
    }
    int k = 0;
    for (; k < last - 1; ++k) {
        if (t < paints[b + PAINT_STOP_OFFSETS + 1 + k]) break;
    }
    float o0 = paints[b + PAINT_STOP_OFFSETS + k], o1 = paints[b + PAINT_STOP_OFFSETS + 1 + k];
    float span = o1 - o0;
    float s = span > 0.0 ? (t - o0) / span : 1.0;
    float inv = span > 0.0 ? 1.0 / span : 0.0;
    bw_add4(oc + 4 * k, (1.0 - s) * dpc);
    bw_add4(oc + 4 * k + 4, s * dpc);
    float dls = dot(dpc, paint_stop_color(g, k + 1) - paint_stop_color(g, k));
    out_items[ob + PAINT_STOP_OFFSETS + k] += dls * (s - 1.0) * inv;
    out_items[ob + PAINT_STOP_OFFSETS + k + 1] -= dls * s * inv;
    float dlt = dls * inv;
    bw_add4(ob + 10, dlt * dc0);  // coords (record entries 10-15)
    out_items[ob + 14] += dlt * dc1.x;
    out_items[ob + 15] += dlt * dc1.y;
    vec2 gq = dlt * dq;  // the pixel -> gradient affine (entries 4-9: a b c d e f)
    bw_add4(ob + 4, vec4(gq.x * p.x, gq.y * p.x, gq.x * p.y, gq.y * p.y));
    out_items[ob + 8] += gq.x;
    out_items[ob + 9] += gq.y;
}
#define PG_ZERO(i) if (paint >= 0) sh_paint[row][i] = vec4(0.0);
#define PG_SET(i) if (paint >= 0) sh_paint[row][i] = vec4(T_ * a_ * G[i].rgb, dA_ * COV[i] * col.a);
#else
#define PG_ZERO(i)
#define PG_SET(i)
#endif

#ifndef BW_FLOAT_ATOMICS
shared int sh_zmin;
shared vec4 sh_red[16][16];  // [reference in batch][row]
#endif

// Stroke coverage of one line (contract items 7 and 8 of docs/architecture-changes.md: butt and
// square cap factors along the whole line, distance terms clamp(min(h + 0.5 - dist, 2h), 0, 1)).
// With want, gp = d cov / d(x0, y0, x1, y1) and gh = d cov / d h (d/dwidth = gh / 2).
float bw_stroke(vec4 ln, int flags, int cap, float h, vec2 c, bool want, out vec4 gp, out float gh) {
    gp = vec4(0.0);
    gh = 0.0;
    vec2 p0 = ln.xy, p1 = ln.zw, d = p1 - p0;
    float len = sqrt(dot(d, d));
    bool scap = (flags & LINE_START_CAP) != 0, ecap = (flags & LINE_END_CAP) != 0;
    if (len < EPS_SMALL) {
        if ((scap || ecap) && cap == CAP_BUTT) return 0.0;
        vec2 r = c - p0;
        float e0 = length(r);
        float v = h + 0.5 - e0;
        bool thin = 2.0 * h < v;
        float m = min(v, 2.0 * h);
        if (want && m > 0.0 && m < 1.0) {
            gh = thin ? 2.0 : 1.0;
            if (!thin && e0 > 0.0) gp.xy = r / e0;
        }
        return clamp(m, 0.0, 1.0);
    }
    vec2 u = d / len;
    vec2 w = c - p0;
    float along = dot(w, u);
    float t = along / len;
    float cr = u.x * w.y - u.y * w.x;
    float q = abs(cr);
    float sg = cr > 0.0 ? 1.0 : (cr < 0.0 ? -1.0 : 0.0);
    vec2 nh = vec2(-u.y, u.x) * sg;  // unit normal from the line towards c (0 on the line)
    bool flat_ = cap != CAP_ROUND;
    float ext = cap == CAP_SQUARE ? h : 0.0;
    bool before = t < 0.0, after = t > 1.0;
    bool use_e = (before && !(scap && flat_)) || (after && !(ecap && flat_));
    vec2 ep = after ? p1 : p0;
    vec2 re = c - ep;
    float e = length(re);
    float bv = h + 0.5 - (use_e ? e : q);
    bool thin = 2.0 * h < bv;
    float bm = min(bv, 2.0 * h);
    float base = clamp(bm, 0.0, 1.0);
    bool bon = bm > 0.0 && bm < 1.0;
    float fe = 1.0, fs = 1.0;
    bool fe_act = false, fs_act = false;
    if (ecap && flat_) {
        float fv = ext + 0.5 - (along - len);
        fe = clamp(fv, 0.0, 1.0);
        fe_act = fv > 0.0 && fv < 1.0;
    }
    if (scap && flat_) {
        float fv = ext + 0.5 + along;
        fs = clamp(fv, 0.0, 1.0);
        fs_act = fv > 0.0 && fv < 1.0;
    }
    float cov = base * fe * fs;
    if (!want) return cov;
    vec4 gb = vec4(0.0);
    float hb = 0.0;
    if (bon) {
        hb = thin ? 2.0 : 1.0;
        if (!thin) {
            if (use_e) {
                vec2 ge = e > 0.0 ? re / e : vec2(0.0);
                if (after) gb.zw = ge; else gb.xy = ge;
            } else {
                gb = vec4((1.0 - t) * nh, t * nh);
            }
        }
    }
    float hf = cap == CAP_SQUARE ? 1.0 : 0.0;
    float r = q / len;
    gp = gb * (fe * fs);
    gh = hb * fe * fs;
    if (fe_act) {
        gp += vec4(r * nh, u - r * nh) * (base * fs);
        gh += hf * base * fs;
    }
    if (fs_act) {
        gp += vec4(-u - r * nh, r * nh) * (base * fe);
        gh += hf * base * fe;
    }
    return cov;
}


// Fill partials ("Fill partials" of the doc): A = mean of f over [ua, ub = ua + w] and its
// partials Aa = dA/dua, Ab = dA/dub, written as integrals over the line's parameter s in [0, 1]
// restricted to S = {s: 0 < ua + s w < 1}: A = |u <= 0| + int_S f, Ab = -int_S s ds,
// Aa = -int_S (1 - s) ds. Same values as the doc's closed form, but without its f32 cancellation
// for nearly vertical lines (w small); iw = 1/w.
void bw_mean_partials(float ua, float w, float iw, bool small, out float A, out float Aa, out float Ab) {
    if (small) {
        float m = ua + 0.5 * w;
        A = clamp(1.0 - m, 0.0, 1.0);
        float fp = (m > 0.0 && m < 1.0) ? -0.5 : 0.0;
        Aa = fp;
        Ab = fp;
        return;
    }
    float p = -ua * iw, q = (1.0 - ua) * iw;
    float s0, s1, m0;
    if (w > 0.0) {
        s0 = clamp(p, 0.0, 1.0);
        s1 = clamp(q, 0.0, 1.0);
        m0 = s0;
    } else {
        s0 = clamp(q, 0.0, 1.0);
        s1 = clamp(p, 0.0, 1.0);
        m0 = 1.0 - s1;
    }
    float J = max(s1 - s0, 0.0);
    float I = s1 > s0 ? 0.5 * (s1 - s0) * (s1 + s0) : 0.0;
    A = m0 + (1.0 - ua) * J - w * I;
    Ab = -I;
    Aa = -(J - I);
}

// d cov / d acc of the fill rules (the twin's fill_cov_slope).
float bw_rule_slope(float acc, bool evenodd) {
    float s = acc > 0.0 ? 1.0 : (acc < 0.0 ? -1.0 : 0.0);
    float a = abs(acc);
    if (!evenodd) return a < 1.0 ? s : 0.0;
    return mod(a, 2.0) < 1.0 ? s : -s;
}

// Row sum of one reference's partials: atomicAdd (fast path) or into the batch's shared slot.
void bw_emit(int l, int b, int row, vec4 s) {
#ifdef BW_FLOAT_ATOMICS
    uint o = uint(l) * 4u;
    if (s.x != 0.0) atomicAdd(out_lines[o], s.x);
    if (s.y != 0.0) atomicAdd(out_lines[o + 1u], s.y);
    if (s.z != 0.0) atomicAdd(out_lines[o + 2u], s.z);
    if (s.w != 0.0) atomicAdd(out_lines[o + 3u], s.w);
#else
    sh_red[b][row] = s;
#endif
}

#ifndef BW_FLOAT_ATOMICS
// Fallback: after a batch of up to 16 references, invocation q sums reference q's 16 rows into
// its (path-tile, reference) slot. Called by the whole workgroup.
void bw_flush(int k0, int cnt, int row) {
    barrier();
    if (row < cnt) {
        vec4 t = vec4(0.0);
        for (int r = 0; r < 16; ++r) t += sh_red[row][r];
        int o = (k0 + row) * 4;
        out_lines[o] = t.x;
        out_lines[o + 1] = t.y;
        out_lines[o + 2] = t.z;
        out_lines[o + 3] = t.w;
    }
    barrier();
}
#endif

#ifdef BW_SNAP
#define BW_BACKDROP(pt) (tile_backdrop[(pt) * TILE + row] \
    + BW_SNAP * float(floatBitsToInt(cov_cache[u_fix_base + (pt) * TILE + row])))
#else
#define BW_BACKDROP(pt) tile_backdrop[(pt) * TILE + row]
#endif

// Coverage of item (it, pt) on this row: fills leave acc in ACC; strokes the arg-max reference
// offset in ARG (ties to the lowest line index, so the order of tile_refs does not matter).
#define FILL_COV_ROW \
    { \
        float bd = BW_BACKDROP(pt); \
        U16(INIT_ACC) \
        for (int k = s; k < e; ++k) { \
            vec4 ln = bw_snap(lines[tile_refs[k]]); \
            float ya, yb, xa, xb; \
            if (fill_piece(ln, py, ya, yb, xa, xb)) { \
                float D = yb - ya; \
                float ilo = floor(min(xa, xb) - X0), ifull = ceil(max(xa, xb) - X0); \
                int i0_ = int(clamp(ilo, 0.0, 16.0)), i1_ = int(clamp(ifull, 0.0, 16.0)); \
                for (int q_ = i0_; q_ < i1_; ++q_) { \
                    float v_ = D * mean_f(xa - X0 - float(q_), xb - X0 - float(q_)); \
                    U16(FILL_PX) \
                } \
                U16(FILL_FULL) \
            } \
        } \
        U16(RULE_PX) \
    }
#define INIT_ACC(i) ACC[i] = bd;
#define FILL_PX(i) ACC[i] += (i == q_) ? v_ : 0.0;
#define FILL_FULL(i) ACC[i] += (float(i) >= ifull) ? D : 0.0;
#define RULE_PX(i) COV[i] = item_cov(ACC[i], evenodd, aliased);

#define STROKE_COV_ROW \
    { \
        float ext = (h + 0.5) * 1.41422 + 0.01; \
        U16(INIT_STROKE) \
        for (int k = s; k < e; ++k) { \
            int l = tile_refs[k]; \
            vec4 ln = bw_snap(lines[l]); \
            int fl = line_flags[l]; \
            float dy = ln.w - ln.y; \
            float ta = 0.0, tb = 1.0; \
            if (abs(dy) > 1e-12) { \
                float t0 = (pyc - ext - ln.y) / dy, t1 = (pyc + ext - ln.y) / dy; \
                ta = max(min(t0, t1), 0.0); \
                tb = min(max(t0, t1), 1.0); \
            } else if (abs(ln.y - pyc) > ext) { \
                ta = 1.0; \
                tb = 0.0; \
            } \
            float xa = ln.x + ta * (ln.z - ln.x), xb = ln.x + tb * (ln.z - ln.x); \
            float lo = min(xa, xb) - ext - X0 - 0.5, hi = max(xa, xb) + ext - X0 - 0.5; \
            if (ta <= tb && hi >= 0.0 && lo <= 15.0) { \
                U16(STROKE_PX) \
            } \
        } \
    }
#define INIT_STROKE(i) COV[i] = 0.0; ARG[i] = -1; BL[i] = 0x7fffffff;
#define STROKE_PX(i) { float fi = float(i); if (fi >= lo && fi <= hi) { \
        vec4 gp_; float gh_; \
        float c_ = bw_stroke(ln, fl, cap, h, vec2(X0 + fi + 0.5, pyc), false, gp_, gh_); \
        if (c_ > 0.0 && (c_ > COV[i] || (c_ == COV[i] && l < BL[i]))) { \
            COV[i] = c_; ARG[i] = k - s; BL[i] = l; } } }

#if HAS_PAINTS
// Paint colours of the row go through shared memory (a loop, not 16 inlined copies of
// paint_color: those are slow to JIT on llvmpipe; docs/architecture.md has the compile times).
shared vec4 sh_paint[16][16];
#define PAINT_ROW if (paint >= 0) { \
        for (int q_ = 0; q_ < TILE; ++q_) sh_paint[row][q_] = paint_color(paint, vec2(X0 + float(q_) + 0.5, pyc)); }
#define PAINT_PX(i) CA[i] = col.a; CRGB[i] = col.rgb; \
    if (paint >= 0) { vec4 pc_ = sh_paint[row][i]; CA[i] = pc_.a * col.a; CRGB[i] = pc_.rgb; }
#else
#define PAINT_ROW
#define PAINT_PX(i) CA[i] = col.a; CRGB[i] = col.rgb;
#endif

#if HAS_STROKES
#define ITEM_COV \
    if (stroke) STROKE_COV_ROW else FILL_COV_ROW
#else
#define ITEM_COV FILL_COV_ROW
#endif

#define STORE_FC(i) cov_cache[oc + i] = ACC[i];
#define STORE_SC(i) cov_cache[oc + i] = COV[i]; cov_cache[u_arg_base + oc + i] = intBitsToFloat(ARG[i]);
#define LOAD_FC(i) ACC[i] = cov_cache[oc + i]; COV[i] = item_cov(ACC[i], evenodd, aliased);
#define LOAD_SC(i) COV[i] = cov_cache[oc + i]; ARG[i] = floatBitsToInt(cov_cache[u_arg_base + oc + i]);
#define EMPTY_SC(i) COV[i] = 0.0; ARG[i] = -1;
#define LIVE_FC(i) live = live || ACC[i] != 0.0;
#define LIVE_SC(i) live = live || COV[i] != 0.0;

#define PASS1_PX(i) { float a_ = CA[i] * COV[i]; \
    if (a_ >= 1.0 - ALPHA_EPS) { ZI[i] = n; LS[i] = 0.0; } else { LS[i] += log(1.0 - a_); } }
#define ZMIN_PX(i) if (i < nx) zrow = min(zrow, max(ZI[i], 0));

#define BW_LOGT(i) if (idx > ZI[i]) LS[i] -= log(1.0 - a_); float T_ = exp(LS[i]);
#define GRAD_PX(i) { float a_ = CA[i] * COV[i]; DA[i] = 0.0; PG_ZERO(i) \
    if (idx >= max(ZI[i], 0)) { \
        BW_LOGT(i) \
        float dA_ = T_ * dot(G[i], vec4(CRGB[i], 1.0) - R[i]); \
        csum += vec4(T_ * a_ * G[i].rgb, dA_ * COV[i]); \
        PG_SET(i) \
        DA[i] = dA_ * CA[i]; } }
#define SLOPE_PX(i) DA[i] *= bw_rule_slope(ACC[i], evenodd); gsum += DA[i];
#define COMP_PX(i) { float a_ = CA[i] * COV[i]; R[i] = a_ * vec4(CRGB[i], 1.0) + (1.0 - a_) * R[i]; }
#if BW_COV_OUT
#define PASS1Q_PX(i) if (COV[i] >= 1.0 - ALPHA_EPS) { ZQ[i] = n; LQ[i] = 0.0; } else { LQ[i] += log(1.0 - COV[i]); }
#define GRADQ_PX(i) if (idx >= max(ZQ[i], 0)) { if (idx > ZQ[i]) LQ[i] -= log(1.0 - COV[i]); \
        DA[i] += GQ[i] * exp(LQ[i]) * (1.0 - RQ[i]); }
#define COMPQ_PX(i) RQ[i] = COV[i] + (1.0 - COV[i]) * RQ[i];
#else
#define PASS1Q_PX(i)
#define GRADQ_PX(i)
#define COMPQ_PX(i)
#endif

// Fill partials of one reference on this row, weighted by dL/dacc: pixels left of the line get
// nothing, pixels wholly right of it only the dy terms (A = 1, A' = 0).
#define FPICK_PX(i) d_ = (i == q_) ? DA[i] : d_;
#define FFULL_PX(i) sA += (float(i) >= ifull) ? DA[i] : 0.0;
#define SPART_PX(i) if (ARG[i] >= 0 && DA[i] != 0.0) { \
        int l_ = tile_refs[s + ARG[i]]; vec4 gp_; float gh_; \
        bw_stroke(bw_snap(lines[l_]), line_flags[l_], cap, h, vec2(X0 + float(i) + 0.5, pyc), true, gp_, gh_); \
        PG[i] = DA[i] * gp_; wsum += 0.5 * DA[i] * gh_; } else { PG[i] = vec4(0.0); }
#define SSUM_PX(i) if (ARG[i] == j) sum += PG[i];

void main() {
    int tx = int(gl_WorkGroupID.x), ty = int(gl_WorkGroupID.y);
    int TX = int(gl_NumWorkGroups.x);
    int row = int(gl_LocalInvocationID.x);
    float X0 = float(tx * TILE);
    int pyi = ty * TILE + row;
    float py = float(pyi);
    float pyc = py + 0.5;
    int nx = pyi < u_height ? clamp(u_width - tx * TILE, 0, TILE) : 0;
    int o = pyi * u_width + tx * TILE;
    vec4 G[TILE];
#define LOAD_G(i) G[i] = i < nx ? grad_image[o + i] : vec4(0.0);
    U16(LOAD_G)
    float LS[TILE], COV[TILE], ACC[TILE], CA[TILE], DA[TILE];
    vec3 CRGB[TILE];
    int ZI[TILE], ARG[TILE], BL[TILE];
#define INIT_P1(i) LS[i] = 0.0; ZI[i] = -1; ARG[i] = -1;
    U16(INIT_P1)
#if BW_COV_OUT
    float GQ[TILE], LQ[TILE], RQ[TILE];
    int ZQ[TILE];
#define INIT_Q(i) GQ[i] = i < nx ? grad_cov[o + i] : 0.0; LQ[i] = 0.0; RQ[i] = 0.0; ZQ[i] = -1;
    U16(INIT_Q)
#endif
#ifndef BW_FLOAT_ATOMICS
    if (row == 0) sh_zmin = 0x7fffffff;
#endif

    int tile = ty * TX + tx;
    int j0 = tile_item_start[tile], j1 = tile_item_start[tile + 1];
    vec4 R[TILE];
#define INIT_R(i) R[i] = vec4(0.0);
    U16(INIT_R)
#if BW_LAYERS > 0
    int TT = TX * int(gl_NumWorkGroups.y);
    ls_u0 = floatBitsToInt(LB_FLOAT(tile));
    int lmb = floatBitsToInt(LB_FLOAT(TT + tile));
    int lm = ls_u0 >= 0 ? floatBitsToInt(LB_FLOAT(TT + tile + 1)) - lmb : 0;  // markers in the tile
    int mi = 0, sp = 0;
#endif

    // ---- pass 1: z and the log-transmittance above z, per pixel
    int n = 0;
#if BW_Z_IN
#if BW_COV_OUT
#define LOAD_ZQ(i) ZQ[i] = floatBitsToInt(z_.z); LQ[i] = z_.w;
#define NO_ZQ(i) ZQ[i] = 0x7fffffff;
#else
#define LOAD_ZQ(i)
#define NO_ZQ(i)
#endif
    // off the canvas (G = 0) no item takes a gradient: z past every item, so no log(0) is undone
#define LOAD_Z(i) if (i < nx) { int zo_ = 4 * (o + i); \
        vec4 z_ = vec4(cov_cache[zo_], cov_cache[zo_ + 1], cov_cache[zo_ + 2], cov_cache[zo_ + 3]); ZI[i] = floatBitsToInt(z_.x); LS[i] = z_.y; LOAD_ZQ(i) } \
    else { ZI[i] = 0x7fffffff; NO_ZQ(i) }
    U16(LOAD_Z)
#else
    for (int jj = j0; jj < j1; ++jj) {
        ivec2 ip = tile_items[jj];
        int it = ip.x, pt = ip.y;
#if BW_LAYERS > 0
        if (pt < 0) {  // a marker: the forward's blend stack step, saving what pass M needs
            int kind = items[it].x;
            int u_ = BW_LAYERS + 2 * lm + 2 * mi + 1;
            // (a segment without items has z = -1, log T = 0 and no adjoint anyone reads: a
            // reader checks the list as this does)
            if (jj > j0 && tile_items[jj - 1].y >= 0) {
                U16(LS_STAT_PX)
            }
            if (kind == KIND_BEGIN_LAYER || kind == KIND_BEGIN_MASK) {
                U16(LS_PUSH_PX)
                sp = min(sp + 1, BW_LAYERS);
            } else {
                sp = max(sp - 1, 0);
                u_ = BW_LAYERS + 2 * mi;
                bool masking = kind == KIND_END_MASK;
                int code = items[it].z;
                float op = item_color[it].x;
#if BW_BLEND_MODES
                if (!masking && code != BLEND_NORMAL) {
                    U16(LS_RPUT_PX)
                    ls_mode_end(code, op, u_, sp, sp, true, row);
                    u_ = sp;
                    U16(LS_RTAKE_PX)
                } else
#endif
                {
                    U16(LS_END1_PX)
                }
            }
            ++mi;
            continue;
        }
#endif
        int s = tile_start[pt], e = tile_start[pt + 1];
        ivec4 item = items[it];
        bool stroke = item.x == KIND_STROKE;
        bool evenodd = item.x == KIND_EVENODD;
        bool aliased = !stroke && (item.z & ITEM_ALIASED) != 0;
        int cap = item.z, paint = item.y;
        float h = 0.5 * item_width[it];
        vec4 col = item_color[it];
        ITEM_COV
#if BW_COV_CACHE
        if (e > s) {
            int oc = u_cache_base + floatBitsToInt(cov_cache[pt]) * 256 + row * TILE;
            if (stroke) {
                U16(STORE_SC)
            } else {
                U16(STORE_FC)
            }
        }
#endif
        // A row the item does not touch (acc, or a stroke's coverage, 0 at every pixel) changes
        // nothing: alpha 0 leaves z and the log-sum as they are (log(1) = 0).
        bool live = false;
        if (stroke) {
            U16(LIVE_SC)
        } else {
            U16(LIVE_FC)
        }
        if (live) {
            PAINT_ROW
            U16(PAINT_PX)
            U16(PASS1_PX)
            U16(PASS1Q_PX)
#if BW_LAYERS > 0
            U16(COMP_PX)
#endif
        }
        ++n;
    }
#endif
    int zrow = 0x7fffffff;
    U16(ZMIN_PX)
#ifdef BW_FLOAT_ATOMICS
    // No barrier on the fast path: llvmpipe skips a branch only when all 8 lanes of a SIMD group
    // skip it, so a per-row bound skips the same work as the tile's, and a shader without
    // barriers runs without llvmpipe's coroutines (faster: docs/architecture.md, "Backward speed paths").
    int zmin = zrow;
#else
    barrier();  // sh_zmin initialised (the fallback's barriers need a tile-uniform bound)
    atomicMin(sh_zmin, zrow);
    barrier();
    int zmin = sh_zmin;
#endif
#if BW_LAYERS > 0
    if (lm > 0) {
        zmin = 0;  // z and the log-transmittance are per segment now
        int u_ = BW_LAYERS + 2 * lm + 2 * lm + 1;
        if (tile_items[j1 - 1].y >= 0) {
            U16(LS_STAT_PX)  // the last segment's
        }
        // ---- pass M: the adjoint top-down through the markers
        mi = lm - 1;
        sp = 0;
        for (int jj = j1 - 1; jj >= j0; --jj) {
            ivec2 ip = tile_items[jj];
            if (ip.y >= 0) continue;
            int it = ip.x;
            int kind = items[it].x;
            u_ = BW_LAYERS + 2 * lm + 2 * (mi + 1);
            if (jj + 1 < j1 && tile_items[jj + 1].y >= 0) {
                U16(LS_ADJ_PX)
            }
            if (kind == KIND_BEGIN_LAYER || kind == KIND_BEGIN_MASK) {
                sp = max(sp - 1, 0);
                u_ = sp;
                U16(LS_GTAKE_PX)
            } else {
                u_ = BW_LAYERS + 2 * mi;
                bool masking = kind == KIND_END_MASK;
                int code = items[it].z;
                float op = item_color[it].x;
                vec4 dmask = code == MASK_ALPHA ? vec4(0.0, 0.0, 0.0, 1.0)
                                                : vec4(MASK_LUMA_R, MASK_LUMA_G, MASK_LUMA_B, 0.0);
                float dop = 0.0;
#if BW_BLEND_MODES
                if (!masking && code != BLEND_NORMAL) {
                    U16(LS_GSET_PX)
                    dop = ls_mode_end_grad(code, op, u_, sp, row);
                    U16(LS_GTAKE_PX)
                } else
#endif
                {
                    U16(LS_ENDM_PX)
                }
                if (!masking) LB_FLOAT(u_opg_base + (lmb + mi) * TILE + row) = dop;
                sp = min(sp + 1, BW_LAYERS);
            }
            --mi;
        }
        u_ = BW_LAYERS + 2 * lm;
        if (tile_items[j0].y >= 0) {  // pass 2 starts with segment 0: its adjoint is G
            U16(LS_STATLOAD_PX)
        }
    }
    mi = 0;
#endif

    // ---- pass 2: composite and gradients
    vec4 PG[TILE];
    U16(INIT_R)
    int idx = 0;
    for (int jj = j0; jj < j1; ++jj) {
        ivec2 ip = tile_items[jj];
        int it = ip.x, pt = ip.y;
#if BW_LAYERS > 0
        if (pt < 0) {  // a marker: R as the forward's, then the next segment's adjoint and z
            int kind = items[it].x;
            int u_ = BW_LAYERS + 2 * mi;
            if (kind == KIND_BEGIN_LAYER || kind == KIND_BEGIN_MASK) {
                U16(INIT_R)
            } else {
                bool masking = kind == KIND_END_MASK;
                int code = items[it].z;
                float op = item_color[it].x;
#if BW_BLEND_MODES
                if (!masking && code != BLEND_NORMAL) {
                    U16(LS_RPUT_PX)
                    ls_mode_end(code, op, u_, u_ + 1, u_, false, row);
                    U16(LS_RTAKE_PX)
                } else
#endif
                {
                    U16(LS_END2_PX)
                }
            }
            ++mi;
            u_ = BW_LAYERS + 2 * lm + 2 * mi;
            if (jj + 1 < j1 && tile_items[jj + 1].y >= 0) {
                U16(LS_SEG_PX)
            }
            continue;
        }
#endif
        int s = tile_start[pt], e = tile_start[pt + 1];
        ivec4 item = items[it];
        bool stroke = item.x == KIND_STROKE;
        bool evenodd = item.x == KIND_EVENODD;
        bool aliased = !stroke && (item.z & ITEM_ALIASED) != 0;
        int cap = item.z, paint = item.y;
        float h = 0.5 * item_width[it];
        vec4 col = item_color[it];
#if BW_COV_CACHE
        if (e > s) {
            int oc = u_cache_base + floatBitsToInt(cov_cache[pt]) * 256 + row * TILE;
            if (stroke) {
                U16(LOAD_SC)
            } else {
                U16(LOAD_FC)
            }
        } else if (stroke) {
            U16(EMPTY_SC)
        } else {
            float bd = BW_BACKDROP(pt);
            U16(INIT_ACC)
            U16(RULE_PX)
        }
#else
        ITEM_COV
#endif
#ifdef BW_FLOAT_ATOMICS
        // As in pass 1: a row with zero coverage has zero gradients (dL/dacc is multiplied by
        // the rule's slope, 0 at acc = 0; the stroke has no arg-max line) and leaves R as it is.
        bool live = false;
        if (stroke) {
            U16(LIVE_SC)
        } else {
            U16(LIVE_FC)
        }
#else
        bool live = true;  // the fallback's barriers need tile-uniform control flow
#endif
        if (live) {
        PAINT_ROW
        U16(PAINT_PX)
        if (idx >= zmin) {  // uniform: some pixel of the tile takes this item's gradient
            vec4 csum = vec4(0.0);
            float gsum = 0.0, wsum = 0.0;
            U16(GRAD_PX)
            U16(GRADQ_PX)
            if (paint >= 0) csum = vec4(0.0);  // gradient paints: no colour gradient
#if PAINT_GRAD
            // ... but their records get one (sh_paint holds dL/d(paint colour) per pixel now)
            if (paint >= 0) {
                int sl_ = floatBitsToInt(out_items[u_pg_base + pt]);
                if (sl_ >= 0) {
                    int ob_ = u_pg_base + u_pg_slots + (sl_ * TILE + row) * PAINT_STRIDE;
                    for (int q_ = 0; q_ < nx; ++q_) {
                        vec4 d_ = sh_paint[row][q_];
                        if (d_ != vec4(0.0)) bw_paint_grad(paint, vec2(X0 + float(q_) + 0.5, pyc), d_, ob_);
                    }
                }
            }
#endif
            if (!stroke) {
                U16(SLOPE_PX)
                out_items[u_row_base + pt * TILE + row] = gsum;
            }
#if HAS_STROKES
            else {
                U16(SPART_PX)
            }
#endif
            // per reference: the row sum of its partials (one loop, so the fallback's barriers
            // appear once in the code)
            for (int k0 = s; k0 < e; k0 += 16) {
                int cnt = min(16, e - k0);
                for (int b = 0; b < cnt; ++b) {
                    int l = tile_refs[k0 + b];
                    vec4 sum = vec4(0.0);
#if HAS_STROKES
                    if (stroke) {
                        int j = k0 + b - s;
                        U16(SSUM_PX)
                    } else
#endif
                    {
                        vec4 ln = bw_snap(lines[l]);
                        bool horiz = ln.y == ln.w;
                        bool hit = horiz ? floor(ln.y) == py
                                         : !(min(ln.y, ln.w) >= py + 1.0 || max(ln.y, ln.w) <= py);
                        if (hit) {
                            // Everything but A, dA/dua, dA/dub is constant along the row:
                            // partials = Aa * VA + Ab * VB + A * VC ("Fill partials").
                            float dx = ln.z - ln.x;
                            float ya = clamp(ln.y, py, py + 1.0), yb = clamp(ln.w, py, py + 1.0);
                            float la = 0.0, lb = 1.0;
                            if (!horiz) {
                                la = clamp((ya - ln.y) / (ln.w - ln.y), 0.0, 1.0);
                                lb = clamp((yb - ln.y) / (ln.w - ln.y), 0.0, 1.0);
                            }
                            float D = yb - ya, Ds = (lb - la) * dx;
                            float ia = (py < ln.y && ln.y < py + 1.0) ? 1.0 : 0.0;
                            float ib = (py < ln.w && ln.w < py + 1.0) ? 1.0 : 0.0;
                            float xa = ln.x + la * dx, xb = ln.x + lb * dx;
                            float w = xb - xa;
                            bool small = abs(w) <= EPS_SMALL;
                            float iw = small ? 0.0 : 1.0 / w;
                            float ilo = floor(min(xa, xb) - X0), ifull = ceil(max(xa, xb) - X0);
                            float sA = 0.0, sAa = 0.0, sAb = 0.0;
                            // the pixels the line crosses (a short loop, usually 1-3), then
                            // the ones right of it (A = 1), in pixel order as one sum
                            int i0_ = int(clamp(ilo, 0.0, 16.0)), i1_ = int(clamp(ifull, 0.0, 16.0));
                            for (int q_ = i0_; q_ < i1_; ++q_) {
                                float d_ = 0.0;
                                U16(FPICK_PX)
                                if (d_ != 0.0) {
                                    float A_, Aa_, Ab_;
                                    bw_mean_partials(xa - X0 - float(q_), w, iw, small, A_, Aa_, Ab_);
                                    sA += d_ * A_; sAa += d_ * Aa_; sAb += d_ * Ab_;
                                }
                            }
                            U16(FFULL_PX)
                            vec4 VA = vec4(D * (1.0 - la), Ds * (ia - 1.0 + la), D * la, -Ds * la);
                            vec4 VB = vec4(D * (1.0 - lb), Ds * (lb - 1.0), D * lb, Ds * (ib - lb));
                            sum = sAa * VA + sAb * VB + sA * vec4(0.0, -ia, 0.0, ib);
                        }
                    }
                    bw_emit(l, b, row, sum);
                }
#ifndef BW_FLOAT_ATOMICS
                bw_flush(k0, cnt, row);
#endif
            }
#ifdef BW_FLOAT_ATOMICS
            uint oc = uint(it) * 4u;
            if (csum.x != 0.0) atomicAdd(out_items[oc], csum.x);
            if (csum.y != 0.0) atomicAdd(out_items[oc + 1u], csum.y);
            if (csum.z != 0.0) atomicAdd(out_items[oc + 2u], csum.z);
            if (csum.w != 0.0) atomicAdd(out_items[oc + 3u], csum.w);
            if (wsum != 0.0) atomicAdd(out_items[uint(u_width_base + it)], wsum);
#else
            int os = (pt * TILE + row) * 4;
            out_items[os] = csum.x;
            out_items[os + 1] = csum.y;
            out_items[os + 2] = csum.z;
            out_items[os + 3] = csum.w;
            out_items[u_width_base + pt * TILE + row] = wsum;
#endif
        }
        U16(COMP_PX)
        U16(COMPQ_PX)
        }
        ++idx;
    }
}
