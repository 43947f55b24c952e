// Stage 1b: write the lines of each cubic at line_offset (exclusive prefix sum of seg_count,
// computed between the dispatches). One invocation per cubic; the ends are P0 and P3 exactly.
#include "common.glsl"

layout(local_size_x = LOCAL_1D) in;

layout(std430, binding = 0) readonly buffer Cubics { float cubics[]; };       // [S, 8]
layout(std430, binding = 1) readonly buffer SegCount { int seg_count[]; };    // [S]
layout(std430, binding = 2) readonly buffer LineOffset { int line_offset[]; };  // [S]
layout(std430, binding = 3) readonly buffer SegFlags { int seg_flags[]; };    // [S]
layout(std430, binding = 4) writeonly buffer Lines { vec4 lines[]; };         // [L]
layout(std430, binding = 5) writeonly buffer LineSeg { int line_seg[]; };     // [L]
layout(std430, binding = 6) writeonly buffer LineT { vec2 line_t[]; };        // [L]
layout(std430, binding = 7) writeonly buffer LineFlags { int line_flags[]; }; // [L]

uniform int n_segs;

void main() {
    uint s = GLOBAL_INDEX_1D;
    if (s >= uint(n_segs)) return;
    uint b = s * 8u;
    vec2 p0 = vec2(cubics[b + 0u], cubics[b + 1u]);
    vec2 p1 = vec2(cubics[b + 2u], cubics[b + 3u]);
    vec2 p2 = vec2(cubics[b + 4u], cubics[b + 5u]);
    vec2 p3 = vec2(cubics[b + 6u], cubics[b + 7u]);
    int n = seg_count[s];
    int off = line_offset[s];
    int sf = seg_flags[s];
    float fn = float(n);
    vec2 a = p0;
    for (int i = 0; i < n; ++i) {
        float t1 = float(i + 1) / fn;
        vec2 z = (i + 1 == n) ? p3 : bezier(p0, p1, p2, p3, t1);
        int l = off + i;
        lines[l] = vec4(a, z);
        line_seg[l] = int(s);
        line_t[l] = vec2(float(i) / fn, t1);
        int fl = 0;
        if (i == 0) fl |= (sf & LINE_START_CAP);
        if (i + 1 == n) fl |= (sf & LINE_END_CAP);
        line_flags[l] = fl;
        a = z;
    }
}
