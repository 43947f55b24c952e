// Stage 1a: lines per cubic (docs/architecture.md, "Stage 1"). One invocation per cubic.
#include "common.glsl"

layout(local_size_x = LOCAL_1D) in;

layout(std430, binding = 0) readonly buffer Cubics { float cubics[]; };   // [S, 8]
layout(std430, binding = 1) writeonly buffer SegCount { int seg_count[]; };  // [S]
layout(std430, binding = 2) readonly buffer SegFlags { int seg_flags[]; };  // [S]; bit 2: straight

uniform int n_segs;

void main() {
    uint s = GLOBAL_INDEX_1D;
    if (s >= uint(n_segs)) return;
    uint b = s * 8u;
    vec2 p0 = vec2(cubics[b + 0u], cubics[b + 1u]);
    vec2 p1 = vec2(cubics[b + 2u], cubics[b + 3u]);
    vec2 p2 = vec2(cubics[b + 4u], cubics[b + 5u]);
    vec2 p3 = vec2(cubics[b + 6u], cubics[b + 7u]);
    // an outline line of an expanded stroke (svgshade/raster/stroke_expand.py) is already flat
    seg_count[s] = (seg_flags[s] & SEG_STRAIGHT) != 0 ? 1 : cubic_line_count(p0, p1, p2, p3);
}
