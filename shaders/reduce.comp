// reduce.comp: the per-line and per-item half of the backward reduction (docs/architecture.md,
// "Stage 4: backward"). One invocation per line (index < u_lines), then one per item.
//
// Lines: the backdrop gradient of fill lines, sum over the columns right of the line's last
// column c_max (line_info, from backward_prep.comp mode 0) of G[(c, b)][r] times d dy / d(y0, y1) (non-zero only in the row holding y0 or
// y1); in the fallback (u_fallback = 1) also the sum of the line's per-reference slots written by
// backward.comp (ref_order lists slot indices grouped by line, line_ref_start delimits them).
// Items (fallback only): the sum of the per-(path-tile, row) colour and width slots.
// Needs no vendor extension: every output element has exactly one writer.

layout(local_size_x = LOCAL_1D, local_size_y = 1, local_size_z = 1) in;

layout(std430, binding = 0) readonly buffer LinesBuf { vec4 lines[]; };
layout(std430, binding = 1) readonly buffer LineInfoBuf { int line_info[]; };  // [L, 2] item, c_max
layout(std430, binding = 2) readonly buffer ItemsBuf { ivec4 items[]; };
layout(std430, binding = 3) readonly buffer ItemBboxBuf { ivec4 item_bbox[]; };
layout(std430, binding = 4) readonly buffer ItemTileOffsetBuf { int item_tile_offset[]; };
layout(std430, binding = 5) readonly buffer RowGradBuf { float row_grad[]; };  // from u_row_base
layout(std430, binding = 6) buffer GradLinesBuf { vec4 grad_lines[]; };
layout(std430, binding = 7) readonly buffer RefSlotsBuf { vec4 ref_slots[]; };
layout(std430, binding = 8) readonly buffer RefOrderBuf { int ref_order[]; };
layout(std430, binding = 9) readonly buffer LineRefStartBuf { int line_ref_start[]; };
layout(std430, binding = 10) readonly buffer ItemSlotsBuf { float item_slots[]; };
layout(std430, binding = 11) buffer GradItemsBuf { float grad_items[]; };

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

uniform int u_lines;
uniform int u_items;
uniform int u_fallback;
uniform int u_width;
uniform int u_height;
uniform int u_tiles_x;
uniform int u_tiles_y;
uniform int u_width_base;       // grad_width's first element in grad_items
uniform int u_slot_width_base;  // the width slots' first element in item_slots
uniform int u_row_base;         // G's first element in row_grad

// Sum of G over the path-tiles of item k right of column c_max in the band of pixel row yv,
// or 0 when yv is an integer (dy has no derivative there) or off the grid.
float backdrop_sum(float yv, int k, ivec4 bb, int cmax) {
    float yf = floor(yv);
    if (!(yv > yf) || yf < 0.0 || yf >= float(u_tiles_y * TILE)) return 0.0;
    int yi = int(yf);
    int b = yi / TILE, r = yi - b * TILE;
    if (b < bb.y || b >= bb.w) return 0.0;
    float s = 0.0;
    int base = item_tile_offset[k] + (b - bb.y) * (bb.z - bb.x);
    for (int cc = cmax + 1; cc < bb.z; ++cc) s += row_grad[u_row_base + (base + cc - bb.x) * TILE + r];
    return s;
}

void main() {
    int gid = int(GLOBAL_INDEX_1D);
    if (gid < u_lines) {
        int l = gid;
        vec4 acc = vec4(0.0);
        if (u_fallback != 0) {
            for (int p = line_ref_start[l]; p < line_ref_start[l + 1]; ++p) acc += ref_slots[ref_order[p]];
        } else {
            acc = grad_lines[l];
        }
        int k = line_info[2 * l];
        if (k >= 0 && items[k].x != KIND_STROKE) {
            vec4 ln = bw_snap(lines[l]);
            ivec4 bb = item_bbox[k];
            int cmax = line_info[2 * l + 1];  // the line's last column (from its references)
            acc.y -= backdrop_sum(ln.y, k, bb, cmax);
            acc.w += backdrop_sum(ln.w, k, bb, cmax);
        }
        grad_lines[l] = acc;
        return;
    }
    int k = gid - u_lines;
    if (u_fallback == 0 || k >= u_items) return;
    ivec4 bb = item_bbox[k];
    int n = max(bb.z - bb.x, 0) * max(bb.w - bb.y, 0);
    int o = item_tile_offset[k];
    vec4 c = vec4(0.0);
    float w = 0.0;
    for (int t = o * TILE; t < (o + n) * TILE; ++t) {  // one slot per (path-tile, row)
        c += vec4(item_slots[t * 4], item_slots[t * 4 + 1], item_slots[t * 4 + 2], item_slots[t * 4 + 3]);
        w += item_slots[u_slot_width_base + t];
    }
    grad_items[k * 4 + 0] = c.x;
    grad_items[k * 4 + 1] = c.y;
    grad_items[k * 4 + 2] = c.z;
    grad_items[k * 4 + 3] = c.w;
    grad_items[u_width_base + k] = w;
}
