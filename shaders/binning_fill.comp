// Stage 2c: write each line's index into the reference lists of the path-tiles it reaches,
// at tile_start[pt] + (a slot taken with atomicAdd on tile_cursor, preset to zero). The order
// within a tile is made ascending afterwards by backdrop.comp. One invocation per line.
#include "common.glsl"

layout(local_size_x = LOCAL_1D) in;

layout(std430, binding = 0) readonly buffer Lines { vec4 lines[]; };           // [L]
layout(std430, binding = 1) readonly buffer LineSeg { int line_seg[]; };       // [L]
layout(std430, binding = 2) readonly buffer SegItem { int seg_item[]; };       // [S]
layout(std430, binding = 3) readonly buffer Items { ivec4 items[]; };          // [I]
layout(std430, binding = 4) readonly buffer ItemWidth { float item_width[]; }; // [I]
layout(std430, binding = 5) readonly buffer ItemBBox { ivec4 item_bbox[]; };   // [I]
layout(std430, binding = 6) readonly buffer ItemTileOffset { int item_tile_offset[]; };  // [I]
layout(std430, binding = 7) buffer TileCursor { int tile_cursor[]; };          // [PT]
layout(std430, binding = 8) readonly buffer TileStart { int tile_start[]; };   // [PT + 1]
layout(std430, binding = 9) writeonly buffer TileRefs { int tile_refs[]; };    // [R]

uniform int n_lines;
uniform int W;
uniform int H;

void main() {
    uint l = GLOBAL_INDEX_1D;
    if (l >= uint(n_lines)) return;
    int it = seg_item[line_seg[l]];
    bool stroke = items[it].x == KIND_STROKE;
    int TX = (W + TILE - 1) / TILE, TY = (H + TILE - 1) / TILE;
    ivec4 r = line_reach_tiles(lines[l], stroke, item_width[it], float(W), float(H), TX, TY);
    if (r.z <= r.x) return;
    ivec4 bb = item_bbox[it];
    int bw = bb.z - bb.x;
    int base = item_tile_offset[it];
    int c0 = max(r.x, bb.x), c1 = min(r.z, bb.z);
    for (int b = r.y; b < r.w; ++b) {
        int row = base + (b - bb.y) * bw - bb.x;
        for (int c = c0; c < c1; ++c) {
            int pt = row + c;
            int slot = atomicAdd(tile_cursor[pt], 1);
            tile_refs[tile_start[pt] + slot] = int(l);
        }
    }
}
