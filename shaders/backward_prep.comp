// backward_prep.comp, mode 0 (always, before backward.comp): per line its item and c_max, the
// largest tile column among its references (line_info[2l], line_info[2l + 1]; the twin reads
// them from the references too, so this follows whatever binning kept).
// Mode 1 (BW_SNAP only, after mode 0): how the twin's snap_shift changes the backdrops (docs/architecture.md,
// "Stage 4: backward"; svgshade/raster/backward.py, shifted_backdrop). Moving an endpoint y by
// +BW_SNAP changes dy(l, row) by +-BW_SNAP in the one row that holds the moved endpoint (and the
// tile structure, c_max included, stays the forward's), so each path-tile row right of the line's
// c_max gets a count of +-1 per moved endpoint; backward.comp adds BW_SNAP * count to the backdrop.
// Mode 0 also flags (line_info[u_flag_index]) whether any referenced line moves at all.
// One invocation per (item, path-tile) of tile_items; integer atomics only (core GLSL).

layout(local_size_x = LOCAL_1D, local_size_y = 1, local_size_z = 1) in;

layout(std430, binding = 0) readonly buffer LinesBuf { vec4 lines[]; };
layout(std430, binding = 1) readonly buffer ItemsBuf { ivec4 items[]; };
layout(std430, binding = 2) readonly buffer ItemBboxBuf { ivec4 item_bbox[]; };
layout(std430, binding = 3) readonly buffer ItemTileOffsetBuf { int item_tile_offset[]; };
layout(std430, binding = 4) readonly buffer TileItemsBuf { ivec2 tile_items[]; };
layout(std430, binding = 5) readonly buffer TileStartBuf { int tile_start[]; };
layout(std430, binding = 6) readonly buffer TileRefsBuf { int tile_refs[]; };
layout(std430, binding = 7) buffer FixBuf { int fix[]; };  // counts from u_fix_base, [PT*16]
layout(std430, binding = 8) buffer LineInfoBuf { int line_info[]; };  // [L, 2] item, c_max; -1

uniform int u_path_tiles;
uniform int u_flag_index;  // line_info[u_flag_index]: set to 1 (mode 0) when some line moves
uniform int u_mode;
uniform int u_fix_base;
uniform int u_tiles_y;

#ifdef BW_SNAP
vec4 bw_snap(vec4 v) {  // as in backward.comp
    vec4 t = 2.0 * v;
    vec4 on = vec4(equal(floor(t), t)) * vec4(lessThan(abs(v), vec4(SNAP_LIMIT)));
    return v + on * BW_SNAP;
}
#endif

void main() {
    int g = int(GLOBAL_INDEX_1D);
    if (g >= u_path_tiles) return;
    ivec2 ip = tile_items[g];
    int it = ip.x, pt = ip.y;
    ivec4 bb = item_bbox[it];
    int w = bb.z - bb.x;
    int local = pt - item_tile_offset[it];
    int tx = bb.x + local % w, ty = bb.y + local / w;
    if (u_mode == 0) {
        bool moved = false;
        for (int p = tile_start[pt]; p < tile_start[pt + 1]; ++p) {
            int l = tile_refs[p];
            line_info[2 * l] = it;
            atomicMax(line_info[2 * l + 1], tx);
#ifdef BW_SNAP
            vec4 ln = lines[l];
            moved = moved || any(notEqual(bw_snap(ln), ln));
#endif
        }
        // Whether any referenced line moves: without one, gl_backward skips mode 1 and runs the
        // backward without BW_SNAP (the snap is then the identity, so the results are the same).
        if (moved) atomicOr(line_info[u_flag_index], 1);
        return;
    }
#ifdef BW_SNAP
    if (items[it].x == KIND_STROKE || tx + 1 >= bb.z) return;  // no column right of this one
    int base = item_tile_offset[it] + (ty - bb.y) * w;
    for (int p = tile_start[pt]; p < tile_start[pt + 1]; ++p) {
        int l = tile_refs[p];
        if (line_info[2 * l + 1] != tx) continue;  // only from the line's last column
        vec4 ln0 = lines[l];
        vec4 ln = bw_snap(ln0);
        for (int end = 0; end < 2; ++end) {
            float y0 = end == 0 ? ln0.y : ln0.w, y = end == 0 ? ln.y : ln.w;
            if (y == y0 || y < 0.0 || y >= float(u_tiles_y * TILE)) continue;
            int row = int(floor(y));
            int b = row / TILE;
            if (b != ty) continue;
            int d = end == 0 ? -1 : 1;
            for (int c = tx + 1; c < bb.z; ++c) atomicAdd(fix[u_fix_base + (base + c - bb.x) * TILE + row - b * TILE], d);
        }
    }
#endif
}
