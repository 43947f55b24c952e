// Stage 2d, two passes (PASS 0 then PASS 1 over the same buffers).
//   PASS 0, per path-tile: sort its references ascending (shell sort, in place; makes the forward
//   deterministic and equal to the numpy twin's lists), then write into tile_backdrop the tile's
//   own contribution: dy(l, 16b + r) of every ref line whose last reach column c_max is this
//   column (it counts for every tile right of it).
//   PASS 1, per (item, tile row band): an exclusive prefix sum of those along the row, in place.
// Equal to the contract's delta + prefix sum, summed in another order. Strokes: backdrop 0.
//
// Why two passes: llvmpipe caps every loop nest of an invocation at LLVMPIPE_LOOP_LIMIT (65535)
// back-edges *in total* and silently leaves the loop past that (Mesa gallivm's loop limiter).
// One invocation walking a whole row, sorting each tile on the way, went past it on large files
// and left the rest of the row unsorted and without backdrop. Now one nest holds one tile's
// sort (lists over SORT_MAX stay in fill order: only the summation order, not the result, depends
// on it) and one tile's references; the host refuses tiles too dense for the cap (gl.py).
#include "common.glsl"

#define U16(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15)

layout(local_size_x = LOCAL_1D) in;

layout(std430, binding = 0) readonly buffer Lines { vec4 lines[]; };           // [L]
layout(std430, binding = 1) readonly buffer Items { ivec4 items[]; };          // [I]
layout(std430, binding = 2) readonly buffer ItemWidth { float item_width[]; }; // [I]
layout(std430, binding = 3) readonly buffer ItemBBox { ivec4 item_bbox[]; };   // [I]
layout(std430, binding = 4) readonly buffer ItemTileOffset { int item_tile_offset[]; };  // [I]
layout(std430, binding = 5) readonly buffer TileStart { int tile_start[]; };   // [PT + 1]
layout(std430, binding = 6) buffer TileRefs { int tile_refs[]; };              // [R]
layout(std430, binding = 7) writeonly buffer Backdrop { float tile_backdrop[]; };  // [PT, 16]
// PASS 0 → PASS 1 scratch: each tile's own contribution, in double so that the row's backdrop
// is the correctly rounded sum, as the twin's float64 one (a winding of 0.99999994 instead of 1
// flips the one-sided derivative the backward takes at the fill rule's kink).
layout(std430, binding = 8) buffer TileOwn { double tile_own[]; };  // [PT, 16]

uniform int n_items;
uniform int W;
uniform int H;

void sort_refs(int s, int e) {
    int n = e - s;
    if (n < 2 || n > SORT_MAX) return;
    // Ciura's gaps, then insertion sort (gap 1).
    const int gaps[8] = int[8](701, 301, 132, 57, 23, 10, 4, 1);
    // Lists come nearly sorted (lines of an item are contiguous; only the interleaving of
    // workgroups permutes them), so short lists use plain insertion sort (gap 1 only).
    for (int g = n > 64 ? 0 : 7; g < 8; ++g) {
        int gap = gaps[g];
        if (gap >= n) continue;
        for (int i = s + gap; i < e; ++i) {
            int v = tile_refs[i];
            int j = i;
            while (j - gap >= s && tile_refs[j - gap] > v) {
                tile_refs[j] = tile_refs[j - gap];
                j -= gap;
            }
            tile_refs[j] = v;
        }
    }
}

#ifndef PASS
#define PASS 0
#endif

#if PASS == 0
uniform int n_path_tiles;

void main() {
    int TX = (W + TILE - 1) / TILE, TY = (H + TILE - 1) / TILE;
    uint idx = GLOBAL_INDEX_1D;
    if (idx >= uint(n_path_tiles)) return;
    int pt = int(idx);
    int lo = 0, hi = n_items - 1;  // the item whose tiles hold pt: last offset <= pt
    while (lo < hi) {
        int mid = (lo + hi + 1) / 2;
        if (item_tile_offset[mid] <= pt) lo = mid; else hi = mid - 1;
    }
    int it = lo;
    ivec4 bb = item_bbox[it];
    int bw = max(bb.z - bb.x, 1);
    int c = bb.x + (pt - item_tile_offset[it]) % bw, b = bb.y + (pt - item_tile_offset[it]) / bw;
    int s = tile_start[pt], e = tile_start[pt + 1];
    sort_refs(s, e);
    double own[TILE];
#define ZERO_ROW(r) own[r] = 0.0lf;
    U16(ZERO_ROW)
    if (items[it].x != KIND_STROKE) {
        float wd = item_width[it];
        float y0 = float(b * TILE);
        for (int k = s; k < e; ++k) {
            vec4 ln = lines[tile_refs[k]];
            dvec4 dl = dvec4(ln);
            ivec4 reach = line_reach_tiles(ln, false, wd, float(W), float(H), TX, TY);
            if (min(reach.z, bb.z) - 1 != c) continue;
            float lo_y = max(min(ln.y, ln.w), y0), hi_y = min(max(ln.y, ln.w), y0 + float(TILE));
            if (!(hi_y > lo_y)) continue;
            // All 16 rows with constant indices (line_dy is 0 on rows the line misses): a dynamic
            // index would put own[] in scratch memory on llvmpipe.
#define ADD_ROW(r) own[r] += clamp(dl.w, double(y0 + float(r)), double(y0 + float(r + 1))) \
                             - clamp(dl.y, double(y0 + float(r)), double(y0 + float(r + 1)));
            U16(ADD_ROW)
        }
    }
#define PUT_ROW(r) tile_own[pt * TILE + r] = own[r];
    U16(PUT_ROW)
}

#else
void main() {
    int TY = (H + TILE - 1) / TILE;
    uint idx = GLOBAL_INDEX_1D;
    if (idx >= uint(n_items) * uint(TY)) return;
    int it = int(idx) / TY, b = int(idx) % TY;
    ivec4 bb = item_bbox[it];
    if (b < bb.y || b >= bb.w) return;
    int bw = bb.z - bb.x;
    int row = item_tile_offset[it] + (b - bb.y) * bw;
    double carry[TILE];
#define ZERO_CARRY(r) carry[r] = 0.0lf;
    U16(ZERO_CARRY)
    for (int c = 0; c < bw; ++c) {
        int pt = row + c;
#define SCAN_ROW(r) tile_backdrop[pt * TILE + r] = float(carry[r]); carry[r] += tile_own[pt * TILE + r];
        U16(SCAN_ROW)
    }
}
#endif
