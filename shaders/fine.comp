// Stage 3: coverage and composite (docs/architecture.md, "Stage 3").
// One workgroup per 16x16 tile and one invocation per pixel ROW of the tile: each invocation
// keeps its 16 pixels in registers, so a reference line costs only the pixels it crosses in
// that row (a sparse scanline accumulation: partial pixels get the exact contrib, the pixels
// right of the line get its full dy through a prefix sum), not 256 evaluations. On llvmpipe this
// is what makes the fine pass cheap: SIMD lanes are rows, and a lane skips rows a line misses.
//   MODE 0: premultiplied RGBA image [H, W, 4]; MODE 1: ids [H, W] (topmost item with cov > 0.5).
#ifndef MODE
#define MODE 0
#endif
#define PAINTS_BINDING 10
#include "common.glsl"

layout(local_size_x = 16) in;

layout(std430, binding = 0) readonly buffer Lines { vec4 lines[]; };           // [L]
layout(std430, binding = 1) readonly buffer LineFlags { int line_flags[]; };   // [L]
layout(std430, binding = 2) readonly buffer Items { ivec4 items[]; };          // [I] kind paint cap path
layout(std430, binding = 3) readonly buffer ItemColor { vec4 item_color[]; };  // [I]
layout(std430, binding = 4) readonly buffer ItemWidth { float item_width[]; }; // [I]
layout(std430, binding = 5) readonly buffer ItemBBox { ivec4 item_bbox[]; };   // [I]
layout(std430, binding = 6) readonly buffer ItemTileOffset { int item_tile_offset[]; };  // [I]
layout(std430, binding = 7) readonly buffer TileStart { int tile_start[]; };   // [PT + 1]
layout(std430, binding = 8) readonly buffer TileRefs { int tile_refs[]; };     // [R]
layout(std430, binding = 9) readonly buffer Backdrop { float tile_backdrop[]; };  // [PT, 16]
#if MODE == 0
layout(std430, binding = 11) writeonly buffer Image { vec4 image[]; };         // [H, W]
#else
layout(std430, binding = 11) writeonly buffer Ids { int ids[]; };              // [H, W]
#endif

uniform int n_items;
uniform int W;
uniform int H;

void main() {
    int tx = int(gl_WorkGroupID.x), ty = int(gl_WorkGroupID.y);
    int row = int(gl_LocalInvocationID.x);
    float X0 = float(tx * TILE);
    int pyi = ty * TILE + row;
    float py = float(pyi);
    float pyc = py + 0.5;
#if MODE == 0
    vec4 R[TILE];
    for (int i = 0; i < TILE; ++i) R[i] = vec4(0.0);
#else
    int ID[TILE];
    for (int i = 0; i < TILE; ++i) ID[i] = -1;
#endif
    float cov[TILE];
    float cover[TILE];

    for (int it = 0; it < n_items; ++it) {
        ivec4 bb = item_bbox[it];
        if (tx < bb.x || tx >= bb.z || ty < bb.y || ty >= bb.w) continue;
        int pt = item_tile_offset[it] + (ty - bb.y) * (bb.z - bb.x) + (tx - bb.x);
        int s = tile_start[pt], e = tile_start[pt + 1];
        ivec4 item = items[it];
        if (item.x == KIND_STROKE) {
            if (s == e) continue;
            float h = 0.5 * item_width[it];
            float ext = (h + 0.5) * 1.41422 + 0.01;  // farthest reach of a square cap corner
            for (int i = 0; i < TILE; ++i) cov[i] = 0.0;
            for (int k = s; k < e; ++k) {
                int l = tile_refs[k];
                vec4 ln = lines[l];
                // x extent of the line within the band of centres this row can reach
                float ylo = pyc - ext, yhi = pyc + ext;
                float dy = ln.w - ln.y;
                float ta = 0.0, tb = 1.0;
                if (abs(dy) > 1e-12) {
                    float t0 = (ylo - ln.y) / dy, t1 = (yhi - ln.y) / dy;
                    ta = max(min(t0, t1), 0.0);
                    tb = min(max(t0, t1), 1.0);
                    if (ta > tb) continue;
                } else if (ln.y < ylo || ln.y > yhi) {
                    continue;
                }
                float xa = ln.x + ta * (ln.z - ln.x), xb = ln.x + tb * (ln.z - ln.x);
                float lo = min(xa, xb) - ext - X0 - 0.5, hi = max(xa, xb) + ext - X0 - 0.5;
                int i0 = int(clamp(ceil(lo), 0.0, float(TILE)));
                int i1 = int(clamp(floor(hi), -1.0, float(TILE - 1)));
                int fl = line_flags[l];
                for (int i = i0; i <= i1; ++i) {
                    float c = stroke_line_cov(ln, fl, item.z, h, vec2(X0 + float(i) + 0.5, pyc));
                    cov[i] = max(cov[i], c);
                }
            }
        } else {
            float bd = tile_backdrop[pt * TILE + row];
            if (s == e && bd == 0.0) continue;
            for (int i = 0; i < TILE; ++i) {
                cov[i] = bd;
                cover[i] = 0.0;
            }
            for (int k = s; k < e; ++k) {
                vec4 ln = lines[tile_refs[k]];
                float ya, yb, xa, xb;
                if (!fill_piece(ln, py, ya, yb, xa, xb)) continue;
                float D = yb - ya;
                float xl = min(xa, xb) - X0, xr = max(xa, xb) - X0;
                int ilo = int(clamp(floor(xl), 0.0, float(TILE)));
                int ifull = int(clamp(ceil(xr), 0.0, float(TILE)));
                for (int i = ilo; i < ifull; ++i) {
                    float px = X0 + float(i);
                    cov[i] += D * mean_f(xa - px, xb - px);
                }
                if (ifull < TILE) cover[ifull] += D;
            }
            bool evenodd = item.x == KIND_EVENODD;
            float run = 0.0;
            for (int i = 0; i < TILE; ++i) {
                run += cover[i];
                cov[i] = fill_rule_cov(cov[i] + run, evenodd);
            }
        }
#if MODE == 0
        vec4 col = item_color[it];
        for (int i = 0; i < TILE; ++i) {
            float cv = cov[i];
            if (cv <= 0.0) continue;
            vec4 cc = col;
            if (item.y >= 0) {
                cc = paint_color(item.y, vec2(X0 + float(i) + 0.5, pyc));
                cc.a *= col.a;
            }
            float a = cc.a * cv;
            R[i] = a * vec4(cc.rgb, 1.0) + (1.0 - a) * R[i];
        }
#else
        for (int i = 0; i < TILE; ++i) {
            if (cov[i] > 0.5) ID[i] = it;
        }
#endif
    }

    if (pyi >= H) return;
    int n = min(TILE, W - tx * TILE);
    int o = pyi * W + tx * TILE;
    for (int i = 0; i < n; ++i) {
#if MODE == 0
        image[o + i] = R[i];
#else
        ids[o + i] = ID[i];
#endif
    }
}
