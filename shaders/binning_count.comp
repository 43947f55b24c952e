// Stage 2a/2b (docs/architecture.md, "Stage 2"), one invocation per line.
//   PASS 0: union of line reaches per item into item_bbox with integer atomics (line_bbox_tiles:
//           fill lines right of the canvas extend it to the last column)
//           (item_bbox preset to (INT_MAX, INT_MAX, INT_MIN, INT_MIN); empty items fixed on the CPU).
//   PASS 1: count the references of every path-tile into tile_count (atomicAdd, core GL 4.3).
#ifndef PASS
#define PASS 0
#endif
#include "common.glsl"

layout(local_size_x = LOCAL_1D) in;

layout(std430, binding = 0) readonly buffer Lines { vec4 lines[]; };           // [L]
layout(std430, binding = 1) readonly buffer LineSeg { int line_seg[]; };       // [L]
layout(std430, binding = 2) readonly buffer SegItem { int seg_item[]; };       // [S]
layout(std430, binding = 3) readonly buffer Items { ivec4 items[]; };          // [I]
layout(std430, binding = 4) readonly buffer ItemWidth { float item_width[]; }; // [I]
layout(std430, binding = 5) buffer ItemBBox { int item_bbox[]; };              // [I, 4]
#if PASS == 1
layout(std430, binding = 6) readonly buffer ItemTileOffset { int item_tile_offset[]; };  // [I]
layout(std430, binding = 7) buffer TileCount { int tile_count[]; };            // [PT]
#endif

uniform int n_lines;
uniform int W;
uniform int H;

void main() {
    uint l = GLOBAL_INDEX_1D;
    if (l >= uint(n_lines)) return;
    int it = seg_item[line_seg[l]];
    bool stroke = items[it].x == KIND_STROKE;
    int TX = (W + TILE - 1) / TILE, TY = (H + TILE - 1) / TILE;
#if PASS == 0
    ivec4 r = line_bbox_tiles(lines[l], stroke, item_width[it], float(W), float(H), TX, TY);
    if (r.z <= r.x) return;
    atomicMin(item_bbox[4 * it + 0], r.x);
    atomicMin(item_bbox[4 * it + 1], r.y);
    atomicMax(item_bbox[4 * it + 2], r.z);
    atomicMax(item_bbox[4 * it + 3], r.w);
#else
    ivec4 r = line_reach_tiles(lines[l], stroke, item_width[it], float(W), float(H), TX, TY);
    if (r.z <= r.x) return;
    int bx0 = item_bbox[4 * it + 0], by0 = item_bbox[4 * it + 1], bx1 = item_bbox[4 * it + 2];
    int bw = bx1 - bx0;
    int base = item_tile_offset[it];
    int c0 = max(r.x, bx0), c1 = min(r.z, bx1);
    for (int b = r.y; b < r.w; ++b) {
        int row = base + (b - by0) * bw - bx0;
        for (int c = c0; c < c1; ++c) atomicAdd(tile_count[row + c], 1);
    }
#endif
}
