// Stage 3: coverage and composite (docs/architecture.md, "Stage 3").
//
// One workgroup per 16x16 tile, one invocation per pixel ROW of the tile; an invocation keeps
// its 16 pixels in registers. Why rows: llvmpipe runs 8 invocations per SIMD instruction and
// executes both sides of every branch under a mask (only loops end early, when no lane is left),
// so the cost is the instructions executed per 8 lanes. With a lane per row, a reference line
// costs 2 SIMD passes per tile instead of 32 with a lane per pixel. The same layout is fine on
// real GPUs (16 invocations per workgroup, many workgroups).
//
// Items come from a per-tile list (tile_item_start / tile_items, built from item_bbox in draw
// order), so a tile only loops over the items whose bbox covers it: the cost grows with
// path-tiles and references, not paths x pixels.
//
// Switches (gl.py compiles the variants it needs): MODE 0 premultiplied RGBA image [H, W, 4],
// MODE 1 ids [H, W] (topmost item with cov > 0.5); HAS_STROKES, HAS_PAINTS leave out the
// stroke and gradient code (which would run, masked, for every item) when the scene has none;
// COV_OUT (MODE 0 only) also writes cov_image [H, W], the alpha of the same items drawn opaque
// white without paints (1 - prod(1 - cov)), the coverage diffvg's colour convention needs.
// Z_OUT (MODE 0, no paints) also writes z_out [H, W]: per pixel the backward's pass 1 (the topmost
// opaque item's index in the tile list and the log-transmittance above it; with COV_OUT the same
// for the opaque-white composite), so that backward.comp (BW_Z_IN) can skip that pass.
#ifndef COV_OUT
#define COV_OUT 0
#endif
#ifndef Z_OUT
#define Z_OUT 0
#endif
#ifndef MODE
#define MODE 0
#endif
#ifndef HAS_STROKES
#define HAS_STROKES 1
#endif
#ifndef HAS_PAINTS
#define HAS_PAINTS 1
#endif
// LAYER_DEPTH > 0 (MODE 0 only): the item list holds layer markers (tile_items[j].y == -1,
// contract.py KIND_BEGIN_LAYER ...); a blend stack of LAYER_DEPTH levels lives in shared memory,
// one more slot as scratch. Each invocation reads only its own row's slots: no barriers. The
// pixels stay in registers R[] between markers; a marker moves them with constant indices (U16)
// and blends in a loop over shared memory, so blend_px is not inlined 16 times.
#ifndef LAYER_DEPTH
#define LAYER_DEPTH 0
#endif
#if LAYER_DEPTH > 0 && MODE != 0
#error "layer markers are drawn in MODE 0 only"
#endif
#if HAS_PAINTS
#define PAINTS_BINDING 10
#endif
#include "common.glsl"

#define U16(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15)

layout(local_size_x = TILE) in;

layout(std430, binding = 0) readonly buffer Lines { vec4 lines[]; };           // [L]
layout(std430, binding = 1) readonly buffer LineFlags { int line_flags[]; };   // [L]
layout(std430, binding = 2) readonly buffer Items { ivec4 items[]; };          // [I] kind paint cap|flags path
layout(std430, binding = 3) readonly buffer ItemColor { vec4 item_color[]; };  // [I]
layout(std430, binding = 4) readonly buffer ItemWidth { float item_width[]; }; // [I]
layout(std430, binding = 5) readonly buffer TileItemStart { int tile_item_start[]; };  // [TX*TY + 1]
layout(std430, binding = 6) readonly buffer TileItems { ivec2 tile_items[]; }; // [PT] (item, pt)
layout(std430, binding = 7) readonly buffer TileStart { int tile_start[]; };   // [PT + 1]
layout(std430, binding = 8) readonly buffer TileRefs { int tile_refs[]; };     // [R]
layout(std430, binding = 9) readonly buffer Backdrop { float tile_backdrop[]; };  // [PT, 16]
#if MODE == 0
layout(std430, binding = 11) writeonly buffer Image { vec4 image[]; };         // [H, W]
#else
layout(std430, binding = 11) writeonly buffer Ids { int ids[]; };              // [H, W]
#endif
#if COV_OUT
layout(std430, binding = 12) writeonly buffer CovImage { float cov_image[]; };  // [H, W]
#endif
#if Z_OUT
// (z, log T above z, zq, log T' above zq); z, zq as int bits, -1: no opaque item
layout(std430, binding = 13) writeonly buffer ZOut { vec4 z_out[]; };          // [H, W]
#endif

#if LAYER_DEPTH > 0
shared vec4 layer_stack[(LAYER_DEPTH + 1) * TILE * TILE];  // [slot][row][pixel]
#endif

uniform int W;
uniform int ty_base;  // first tile row of this dispatch (big canvases run in bands of rows)
uniform int H;

void main() {
    int tx = int(gl_WorkGroupID.x), ty = int(gl_WorkGroupID.y) + ty_base;
    int TX = int(gl_NumWorkGroups.x);
    int row = int(gl_LocalInvocationID.x);
    float X0 = float(tx * TILE);
    int pyi = ty * TILE + row;
    float py = float(pyi);
    float pyc = py + 0.5;
#if MODE == 0
    vec4 R[TILE];
#define INIT_R(i) R[i] = vec4(0.0);
    U16(INIT_R)
#else
    int ID[TILE];
#define INIT_ID(i) ID[i] = -1;
    U16(INIT_ID)
#endif
    float cov[TILE];
#if COV_OUT
    float CQ[TILE];
#define INIT_CQ(i) CQ[i] = 0.0;
    U16(INIT_CQ)
#endif

    int tile = ty * TX + tx;
    int j1 = tile_item_start[tile + 1];
#if Z_OUT
    int ZZ[TILE], ZQZ[TILE];
    float ZL[TILE], ZQL[TILE];
#define INIT_Z(i) ZZ[i] = -1; ZQZ[i] = -1; ZL[i] = 0.0; ZQL[i] = 0.0;
    U16(INIT_Z)
#endif
    int j = tile_item_start[tile];
#if LAYER_DEPTH > 0
    // Runs of items between markers (the inner loop, today's, leaves at a marker: every lane at
    // once), then the marker: its code stays out of the per-item loop, which llvmpipe compiles
    // as without layers.
    int sp = 0;  // open markers
    while (j < j1) {
#endif
    for (; j < j1; ++j) {
        ivec2 ip = tile_items[j];
        int it = ip.x, pt = ip.y;
#if LAYER_DEPTH > 0
        if (pt < 0) break;
#endif
        int s = tile_start[pt], e = tile_start[pt + 1];
        ivec4 item = items[it];
        bool stroke = item.x == KIND_STROKE;
        // Fills: backdrop plus every reference's contribution. Full pixels right of a line get
        // its whole dy, partial ones (a short loop, usually 1-3 pixels) the exact contrib. cov[]
        // is only ever indexed by constants (the U16 unrolls, a select chain in the loop) so it
        // stays in registers: a dynamic index would move it to scratch memory on llvmpipe.
        float bd = stroke ? 0.0 : tile_backdrop[pt * TILE + row];
#define INIT_COV(i) cov[i] = bd;
        U16(INIT_COV)
        int fe = stroke ? s : e;
        for (int k = s; k < fe; ++k) {
            vec4 ln = lines[tile_refs[k]];
            float ya, yb, xa, xb;
            // (an if, not a continue: llvmpipe skips a branch no lane takes, not a continue's rest)
            if (fill_piece(ln, py, ya, yb, xa, xb)) {
                float D = yb - ya;
                float ilo = floor(min(xa, xb) - X0), ifull = ceil(max(xa, xb) - X0);
                int i0 = int(clamp(ilo, 0.0, 16.0)), i1 = int(clamp(ifull, 0.0, 16.0));
                for (int i = i0; i < i1; ++i) {
                    float fi = float(i);
                    float v = D * mean_f(xa - X0 - fi, xb - X0 - fi);
#define ADD_AT(j) cov[j] += (i == j) ? v : 0.0;
                    U16(ADD_AT)
                }
#define FULL_AT(j) cov[j] += (float(j) >= ifull) ? D : 0.0;
                U16(FULL_AT)
            }
        }
        if (!stroke) {
            bool evenodd = item.x == KIND_EVENODD;
            bool aliased = (item.z & ITEM_ALIASED) != 0;
#define RULE(i) cov[i] = item_cov(cov[i], evenodd, aliased);
            U16(RULE)
        }
#if HAS_STROKES
        // Strokes: max over reference lines of the line's coverage, at the pixels within reach.
        float h = 0.5 * item_width[it];
        float ext = (h + 0.5) * 1.41422 + 0.01;  // farthest reach of a square cap corner
        int se = stroke ? e : s;
        for (int k = s; k < se; ++k) {
            int l = tile_refs[k];
            vec4 ln = lines[l];
            int fl = line_flags[l];
            // x extent of the line within the band of centres this row can reach
            float dy = ln.w - ln.y;
            float ta = 0.0, tb = 1.0;
            if (abs(dy) > 1e-12) {
                float t0 = (pyc - ext - ln.y) / dy, t1 = (pyc + ext - ln.y) / dy;
                ta = max(min(t0, t1), 0.0);
                tb = min(max(t0, t1), 1.0);
            } else if (abs(ln.y - pyc) > ext) {
                ta = 1.0;
                tb = 0.0;
            }
            float xa = ln.x + ta * (ln.z - ln.x), xb = ln.x + tb * (ln.z - ln.x);
            float lo = min(xa, xb) - ext - X0 - 0.5, hi = max(xa, xb) + ext - X0 - 0.5;
            int i0 = int(clamp(ceil(lo), 0.0, 16.0)), i1 = int(clamp(floor(hi) + 1.0, 0.0, 16.0));
            if (ta > tb) i1 = i0;
            for (int i = i0; i < i1; ++i) {
                float v = stroke_line_cov(ln, fl, item.z, h, vec2(X0 + float(i) + 0.5, pyc));
#define MAX_AT(j) cov[j] = (i == j) ? max(cov[j], v) : cov[j];
                U16(MAX_AT)
            }
        }
#endif
#if COV_OUT
#define COVQ_PX(i) CQ[i] = cov[i] + (1.0 - cov[i]) * CQ[i];
        U16(COVQ_PX)
#endif
#if Z_OUT
        {  // the backward's pass 1 (PASS1_PX, PASS1Q_PX there), on the same alphas
            float za = item_color[it].a;
            int zn = j - tile_item_start[tile];
#define ZT_PX(i) { float a_ = za * cov[i]; \
            if (a_ >= 1.0 - ALPHA_EPS) { ZZ[i] = zn; ZL[i] = 0.0; } else { ZL[i] += log(1.0 - a_); } }
            U16(ZT_PX)
#if COV_OUT
#define ZTQ_PX(i) if (cov[i] >= 1.0 - ALPHA_EPS) { ZQZ[i] = zn; ZQL[i] = 0.0; } else { ZQL[i] += log(1.0 - cov[i]); }
            U16(ZTQ_PX)
#endif
        }
#endif
#if MODE == 0
        vec4 col = item_color[it];
#if HAS_PAINTS
        if (item.y >= 0) {
            // Gradient: t per pixel (unrolled), then one loop over the stops updating all 16
            // colours, so the stop search is not inlined 16 times (slow compiles: docs/architecture.md).
            int g = item.y, gb = item.y * PAINT_STRIDE;
            int n_stops = int(paints[gb + 2]);
            float tt[TILE];
            vec4 pc[TILE];
            vec4 c_first = n_stops > 0 ? paint_stop_color(g, 0) : vec4(0.0);
#define PAINT_T(i) tt[i] = paint_t(g, vec2(X0 + float(i) + 0.5, pyc)); pc[i] = c_first;
            U16(PAINT_T)
            for (int k = 0; k + 1 < n_stops; ++k) {
                float o0 = paints[gb + PAINT_STOP_OFFSETS + k], o1 = paints[gb + PAINT_STOP_OFFSETS + 1 + k];
                vec4 c0 = paint_stop_color(g, k), c1 = paint_stop_color(g, k + 1);
                float inv = o1 > o0 ? 1.0 / (o1 - o0) : 0.0;
#define PAINT_STOP(i) if (tt[i] >= o0 && tt[i] < o1) pc[i] = mix(c0, c1, o1 > o0 ? (tt[i] - o0) * inv : 1.0);
                U16(PAINT_STOP)
            }
            if (n_stops > 0) {
                float ol = paints[gb + PAINT_STOP_OFFSETS + n_stops - 1];
                vec4 cl = paint_stop_color(g, n_stops - 1);
#define PAINT_LAST(i) if (tt[i] >= ol) pc[i] = cl;
                U16(PAINT_LAST)
            }
#define PAINT_PX(i) { float a = pc[i].a * col.a * cov[i]; R[i] = a * vec4(pc[i].rgb, 1.0) + (1.0 - a) * R[i]; }
            U16(PAINT_PX)
        } else
#endif
        {
            vec4 cp = vec4(col.rgb, 1.0);
#define COMP_PX(i) { float a = col.a * cov[i]; R[i] = a * cp + (1.0 - a) * R[i]; }
            U16(COMP_PX)
        }
#else
#define ID_PX(i) if (cov[i] > 0.5) ID[i] = it;
        U16(ID_PX)
#endif
    }
#if LAYER_DEPTH > 0
    if (j < j1) {  // a marker
        int it = tile_items[j].x;
        int kind = items[it].x;
        if (kind == KIND_BEGIN_LAYER || kind == KIND_BEGIN_MASK) {
            int b = (sp * TILE + row) * TILE;
#define PUSH_PX(i) layer_stack[b + i] = R[i]; R[i] = vec4(0.0);
            U16(PUSH_PX)
            sp = min(sp + 1, LAYER_DEPTH);
        } else {
            sp = max(sp - 1, 0);
            int b = (sp * TILE + row) * TILE, t = (LAYER_DEPTH * TILE + row) * TILE;
#define TOP_PX(i) layer_stack[t + i] = R[i];
            U16(TOP_PX)
            int code = items[it].z;
            float op = item_color[it].x;
            bool masking = kind == KIND_END_MASK;
            for (int i = 0; i < TILE; ++i) {
                vec4 src = layer_stack[t + i], dst = layer_stack[b + i];
                layer_stack[b + i] = masking ? dst * mask_px(src, code) : blend_px(op * src, dst, code);
            }
#define POP_PX(i) R[i] = layer_stack[b + i];
            U16(POP_PX)
        }
        ++j;
    }
    }
#endif

    if (pyi >= H) return;
    int n = min(TILE, W - tx * TILE);
    int o = (pyi - ty_base * TILE) * W + tx * TILE;  // the output holds this band only
#if MODE == 0
#if COV_OUT
#define OUT_PX(i) if (i < n) { image[o + i] = R[i]; cov_image[o + i] = CQ[i]; }
#else
#define OUT_PX(i) if (i < n) image[o + i] = R[i];
#endif
#else
#define OUT_PX(i) if (i < n) ids[o + i] = ID[i];
#endif
    U16(OUT_PX)
#if Z_OUT
#define ZOUT_PX(i) if (i < n) z_out[o + i] = vec4(intBitsToFloat(ZZ[i]), ZL[i], intBitsToFloat(ZQZ[i]), ZQL[i]);
    U16(ZOUT_PX)
#endif
}
