// Stroke expansion (docs/strokes.md, svgshade/raster/stroke_expand.py): flattened (and dashed)
// centerline polylines -> the lines of their nonzero fill outline, written into the line buffer
// that binning reads. PASS 0: one invocation per vertex counts its points per block (left side,
// end cap, right side, start cap); the host takes the exclusive sums (stroke_expand.stroke_offsets).
// PASS 1: one invocation per vertex writes its points and each point's successor in its contour.
// PASS 2: one invocation per point writes the line to its successor. Loops are bounded by
// STROKE_MAX_ARC + 1 per block (llvmpipe's loop cap, gl.check_loop_budget).
#include "common.glsl"

layout(local_size_x = LOCAL_1D) in;

layout(std430, binding = 0) readonly buffer Vtx { vec2 vtx[]; };              // [V] centerline
layout(std430, binding = 1) readonly buffer VtxTin { vec2 vtx_tin[]; };       // [V] curve tangent in
layout(std430, binding = 2) readonly buffer VtxTout { vec2 vtx_tout[]; };     // [V] curve tangent out
layout(std430, binding = 3) readonly buffer VtxFlags { int vtx_flags[]; };    // [V] 1 join, 2 tin, 4 tout
layout(std430, binding = 4) readonly buffer VtxPoly { int vtx_poly[]; };      // [V] polyline
layout(std430, binding = 5) readonly buffer PolyInfo { ivec4 poly_info[]; };  // [N] start count closed join|cap<<8
layout(std430, binding = 6) readonly buffer PolyParam { vec4 poly_param[]; }; // [N] half width, miterlimit, dot dir
layout(std430, binding = 7) buffer VtxCount { ivec4 vtx_count[]; };           // [V] points: left end right start
layout(std430, binding = 8) readonly buffer VtxOffset { ivec4 vtx_offset[]; };// [V] first point of each block
layout(std430, binding = 9) buffer Pts { vec2 pts[]; };                       // [T]
layout(std430, binding = 10) buffer PtLink { ivec2 pt_link[]; };              // [T] successor, polyline
layout(std430, binding = 11) writeonly buffer Lines { vec4 lines[]; };        // [line_base + T]
layout(std430, binding = 12) writeonly buffer LineSeg { int line_seg[]; };
layout(std430, binding = 13) writeonly buffer LineFlags { int line_flags[]; };

uniform int n_vtx;
uniform int n_pts;
uniform int line_base;
uniform int seg_base;

const float PI = 3.14159265358979;
// outer / inner kinds, as stroke_expand's _MITER, _CLIP, _ARC, _PIVOT (a bevel is a 1-step arc)
const int K_MITER = 0;
const int K_CLIP = 2;
const int K_ARC = 3;
const int K_PIVOT = 4;

vec2 rot90(vec2 v) { return vec2(-v.y, v.x); }

// 2 acos(1 - TOL/h) and 2 acos(1 / (1 + TOL/h)) written without acos near 1 (float32)
float arc_step(float h) { return 4.0 * asin(sqrt(min(TESS_TOL / (2.0 * max(h, 1e-30)), 1.0))); }
float miter_step(float h) { float e = TESS_TOL / max(h, 1e-30); return 2.0 * atan(sqrt(e * (2.0 + e))); }

int vnext(int v, ivec4 pi) {
    if (v - pi.x + 1 < pi.y) return v + 1;
    return pi.z != 0 ? pi.x : -1;
}

int vprev(int v, ivec4 pi) {
    if (v > pi.x) return v - 1;
    return pi.z != 0 ? pi.x + pi.y - 1 : -1;
}

vec2 chord(int a, int b) { vec2 e = vtx[b] - vtx[a]; return e / length(e); }

vec2 dir_out(int v, int nx) {
    if (nx < 0) return vec2(0.0);
    return (vtx_flags[v] & 4) != 0 ? vtx_tout[v] : chord(v, nx);
}

vec2 dir_in(int v, int pr) {
    if ((vtx_flags[v] & 2) != 0) return vtx_tin[v];
    return pr >= 0 ? chord(pr, v) : vec2(0.0);
}

bool is_interior(int v, ivec4 pi) { return pi.y > 1 && vprev(v, pi) >= 0 && vnext(v, pi) >= 0; }

float turn(int v, ivec4 pi) {
    vec2 da = dir_in(v, vprev(v, pi)), db = dir_out(v, vnext(v, pi));
    return atan(da.x * db.y - da.y * db.x, dot(da, db));
}

// the inner side's reach sigma of an interior vertex (0 elsewhere and past STROKE_X_MAX_TURN)
float sigma(int u) {
    if (u < 0) return 0.0;
    int p = vtx_poly[u];
    ivec4 pi = poly_info[p];
    if (!is_interior(u, pi)) return 0.0;
    float ap = abs(turn(u, pi));
    if (!(ap <= STROKE_X_MAX_TURN)) return 0.0;
    return poly_param[p].x * max(abs(sin(turn(u, pi))), tan(min(ap, STROKE_X_MAX_TURN) / 2.0));
}

int cap_count(int cap, float h) {
    if (cap == CAP_SQUARE) return 2;
    if (cap == CAP_ROUND) return int(clamp(ceil(PI / arc_step(h)), 2.0, float(STROKE_MAX_ARC))) - 1;
    return 0;
}

int kind_count(int kind, int k_arc) {
    if (kind == K_MITER) return 1;
    if (kind == K_CLIP) return 2;
    if (kind == K_PIVOT) return 3;
    return k_arc + 1;
}

struct Plan {
    int outer, inner, k_arc;
    float phi;
    vec2 da, db;
};

Plan join_plan(int v, ivec4 pi, vec4 pp) {
    Plan pl;
    int pr = vprev(v, pi), nx = vnext(v, pi);
    pl.da = dir_in(v, pr);
    pl.db = dir_out(v, nx);
    float c = dot(pl.da, pl.db);
    pl.phi = atan(pl.da.x * pl.db.y - pl.da.y * pl.db.x, c);
    float ap = abs(pl.phi), h = pp.x;
    int jn = pi.w & 255;
    float ratio = 1.0 / max(cos(ap / 2.0), 1e-30);
    pl.k_arc = int(clamp(ceil(ap / arc_step(h)), 1.0, float(STROKE_MAX_ARC)));
    if ((vtx_flags[v] & 1) == 0) {  // inside one curve: the swept offset is round
        pl.outer = (ap < miter_step(h) && ap < PI / 2.0) ? K_MITER : K_ARC;
    } else if (jn == JOIN_ROUND) {
        pl.outer = K_ARC;
    } else if (jn != JOIN_BEVEL && ratio <= pp.y) {
        pl.outer = K_MITER;
    } else if (jn == JOIN_MITER_CLIP) {
        pl.outer = K_CLIP;
    } else {
        pl.outer = K_ARC;
        pl.k_arc = 1;  // bevel
    }
    bool x_ok = ap <= STROKE_X_MAX_TURN;
    float sig = x_ok ? h * max(abs(sin(pl.phi)), tan(min(ap, STROKE_X_MAX_TURN) / 2.0)) : 0.0;
    // the neighbours' reach as stroke_expand.expand takes it (two vertices back and ahead)
    int pp2 = pr >= 0 ? vprev(pr, pi) : -1, nn2 = nx >= 0 ? vnext(nx, pi) : -1;
    float len_a = length(vtx[v] - vtx[pr]), len_b = length(vtx[nx] - vtx[v]);
    bool safe = x_ok && len_a >= sig + sigma(pp2) && len_b >= sig + sigma(nn2);
    pl.inner = safe ? K_MITER : K_PIVOT;
    return pl;
}

// points of vertex v per block: left, end cap, right, start cap
ivec4 counts(int v) {
    int p = vtx_poly[v];
    ivec4 pi = poly_info[p];
    vec4 pp = poly_param[p];
    int cap = pi.w >> 8;
    if (pi.y == 1) {
        int k = cap_count(cap, pp.x);
        return cap == CAP_BUTT ? ivec4(0) : ivec4(1, k, 1, k);
    }
    int pr = vprev(v, pi), nx = vnext(v, pi);
    if (pr < 0) return ivec4(1, 0, 1, cap_count(cap, pp.x));
    if (nx < 0) return ivec4(1, cap_count(cap, pp.x), 1, 0);
    Plan pl = join_plan(v, pi, pp);
    int no = kind_count(pl.outer, pl.k_arc), ni = kind_count(pl.inner, pl.k_arc);
    return pl.phi > 0.0 ? ivec4(ni, 0, no, 0) : ivec4(no, 0, ni, 0);
}

void put(int i, vec2 q, int p) {
    pts[i] = q;
    pt_link[i] = ivec2(i + 1, p);
}

// the cap between the two offset end points (sgn +1: end cap, -1: start cap) from index at
void cap_points(int at, vec2 P, vec2 d, float h, int cap, float sgn, int p) {
    vec2 n = rot90(d);
    if (cap == CAP_SQUARE) {
        put(at, P + h * (sgn * n + sgn * d), p);
        put(at + 1, P + h * (-sgn * n + sgn * d), p);
    } else if (cap == CAP_ROUND) {
        int k = cap_count(cap, h) + 1;
        for (int j = 1; j < k; ++j) {
            float th = PI * float(j) / float(k);
            put(at + j - 1, P + h * (sgn * (n * cos(th) + d * sin(th))), p);
        }
    }
}

// one side (s = +1 left, -1 right) of an interior vertex; the right side runs backwards
void side_points(int at, int kind, Plan pl, vec2 P, float h, float s, float ml, int p) {
    vec2 na = rot90(pl.da), nb = rot90(pl.db);
    int n = kind_count(kind, pl.k_arc);
    for (int j = 0; j < n; ++j) {
        vec2 q;
        if (kind == K_MITER) {
            q = P + h * s * ((na + nb) / (1.0 + dot(pl.da, pl.db)));
        } else if (kind == K_PIVOT) {
            q = j == 0 ? P + h * (s * na) : (j == 1 ? P : P + h * (s * nb));
        } else if (kind == K_CLIP) {
            float c = dot(pl.da, pl.db);
            float ch = sqrt(max((1.0 + c) / 2.0, 1e-24)), sh = sqrt(max((1.0 - c) / 2.0, 1e-24));
            float t = (ml - ch) / sh;
            q = P + h * (j == 0 ? s * na + t * pl.da : s * nb - t * pl.db);
        } else {
            float th = pl.phi * (float(j) / float(pl.k_arc));
            q = P + h * s * (na * cos(th) + rot90(na) * sin(th));
        }
        put(s > 0.0 ? at + j : at + n - 1 - j, q, p);
    }
}

void emit(int v) {
    int p = vtx_poly[v];
    ivec4 pi = poly_info[p];
    vec4 pp = poly_param[p];
    ivec4 off = vtx_offset[v];
    ivec4 cnt = vtx_count[v];
    int cap = pi.w >> 8;
    float h = pp.x;
    vec2 P = vtx[v];
    bool ring = pi.y > 1 && pi.z != 0;
    if (pi.y == 1 || !is_interior(v, pi)) {
        if (cnt.x == 0) return;  // a dot with butt caps
        int pr = vprev(v, pi), nx = vnext(v, pi);
        vec2 d = pi.y == 1 ? pp.zw : (pr < 0 ? dir_out(v, nx) : dir_in(v, pr));
        vec2 n = rot90(d);
        put(off.x, P + h * n, p);
        put(off.z, P - h * n, p);
        if (cnt.y > 0) cap_points(off.y, P, d, h, cap, 1.0, p);
        if (cnt.w > 0) cap_points(off.w, P, d, h, cap, -1.0, p);
    } else {
        Plan pl = join_plan(v, pi, pp);
        bool left_outer = !(pl.phi > 0.0);
        side_points(off.x, left_outer ? pl.outer : pl.inner, pl, P, h, 1.0, pp.y, p);
        side_points(off.z, left_outer ? pl.inner : pl.outer, pl, P, h, -1.0, pp.y, p);
    }
    int lv = v - pi.x;
    if (!ring) {  // one contour: left, end cap, right, start cap; the first vertex closes it
        if (lv == 0) {
            int last = cnt.w > 0 ? off.w + cnt.w - 1 : off.z + cnt.z - 1;
            pt_link[last].x = off.x;
        }
    } else {  // two rings: the left one forwards, the right one backwards
        if (lv == pi.y - 1) pt_link[off.x + cnt.x - 1].x = vtx_offset[pi.x].x;
        if (lv == 0) pt_link[off.z + cnt.z - 1].x = vtx_offset[pi.x + pi.y - 1].z;
    }
}

void main() {
    int i = int(GLOBAL_INDEX_1D);
#if PASS == 0
    if (i < n_vtx) vtx_count[i] = counts(i);
#elif PASS == 1
    if (i < n_vtx) emit(i);
#else
    if (i < n_pts) {
        ivec2 link = pt_link[i];
        lines[line_base + i] = vec4(pts[i], pts[link.x]);
        line_seg[line_base + i] = seg_base + link.y;
        line_flags[line_base + i] = 0;
    }
#endif
}
