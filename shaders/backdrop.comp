// Stage 2d: per (item, tile row band), walk the item's path-tiles left to right: sort each
// tile's references ascending (shell sort, in place; makes the forward deterministic and equal
// to the numpy twin's lists), write the running backdrop, then add dy(l, 16b + r) of every ref
// line whose last reach column c_max is this column (it counts for every tile right of it).
// Equal to the contract's delta + prefix sum, summed in another order. Strokes: backdrop 0.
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

uniform int n_items;
uniform int W;
uniform int H;

void sort_refs(int s, int e) {
    int n = e - s;
    if (n < 2) return;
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

void main() {
    int TX = (W + TILE - 1) / TILE, TY = (H + TILE - 1) / TILE;
    uint idx = GLOBAL_INDEX_1D;
    if (idx >= uint(n_items) * uint(TY)) return;
    int it = int(idx) / TY, b = int(idx) % TY;
    ivec4 bb = item_bbox[it];
    if (b < bb.y || b >= bb.w) return;
    bool stroke = items[it].x == KIND_STROKE;
    float wd = item_width[it];
    int bw = bb.z - bb.x;
    int row = item_tile_offset[it] + (b - bb.y) * bw;
    float carry[TILE];
#define ZERO_ROW(r) carry[r] = 0.0;
    U16(ZERO_ROW)
    float y0 = float(b * TILE);
    for (int c = bb.x; c < bb.z; ++c) {
        int pt = row + (c - bb.x);
        int s = tile_start[pt], e = tile_start[pt + 1];
        sort_refs(s, e);
#define PUT_ROW(r) tile_backdrop[pt * TILE + r] = carry[r];
        U16(PUT_ROW)
        if (stroke) continue;
        for (int k = s; k < e; ++k) {
            vec4 ln = lines[tile_refs[k]];
            ivec4 reach = line_reach_tiles(ln, false, wd, float(W), float(H), TX, TY);
            if (min(reach.z, bb.z) - 1 != c) continue;
            float lo = max(min(ln.y, ln.w), y0), hi = min(max(ln.y, ln.w), y0 + float(TILE));
            if (!(hi > lo)) continue;
            // All 16 rows with constant indices (line_dy is 0 on rows the line misses): a dynamic
            // index would put carry[] in scratch memory on llvmpipe.
#define ADD_ROW(r) carry[r] += line_dy(ln, y0 + float(r));
            U16(ADD_ROW)
        }
    }
}
