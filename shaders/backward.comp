// @float-atomics-extension@ (gl_backward.py puts the #extension line here for the fast path)
// backward.comp: per-pixel gradients of the composite, reduced to lines, colours and widths
// (docs/architecture.md, "Stage 4: backward"). One 16x16 workgroup per tile, one invocation per
// pixel. The numpy twin is svgshade/raster/backward.py.
//
// Why this shape: the loop over the tile's items must be uniform (it holds barriers), so every
// pixel walks the same items; a pixel below its own opaque item z simply contributes zero.
//   pass 1 (bottom-up): coverage of every item (cached per pixel for the first BW_CACHE items),
//           z = topmost item with alpha >= 1 - 1e-6 and sum_{j>z} log(1 - alpha_j);
//   pass 2 (bottom-up): composite R, and from z on dL/dalpha_k = T_k g.(c_k - R_{k-1}) with
//           T_k = exp(sum_{j>k} log(1 - alpha_j)) (the contract's passes 2 and 3 in one loop).
// Per item, the pixels' dL/dacc (fills) or line partials (strokes, arg-max line only) go to
// shared memory, then 16 tasks per reference (one per tile row) sum a row of 16 pixels each.
// Fast path (BW_FLOAT_ATOMICS, GL_NV/EXT_shader_atomic_float, extension line added by
// gl_backward.py): every non-zero row sum is atomicAdd-ed into grad_lines / grad_color /
// grad_width. Fallback (no extension): the 16 row sums are added in shared memory and written to
// one slot per (path-tile, reference) and per path-tile; reduce.comp sums the slots.
// Backdrop gradients G[path-tile][row] are stored plainly (each path-tile belongs to one group);
// reduce.comp turns them into line gradients.
//
// Defines from gl_backward.py: PAINTS_BINDING 5 (enables common.glsl's paint_color), optional
// BW_FLOAT_ATOMICS 1, BW_CACHE (per-pixel coverage cache size, default 32).

layout(local_size_x = 16, local_size_y = 16, local_size_z = 1) in;

#ifndef BW_CACHE
#define BW_CACHE 32
#endif

layout(std430, binding = 0) readonly buffer LinesBuf { vec4 lines[]; };
layout(std430, binding = 1) readonly buffer LineFlagsBuf { int line_flags[]; };
layout(std430, binding = 2) readonly buffer ItemsBuf { ivec4 items[]; };
layout(std430, binding = 3) readonly buffer ItemColorBuf { vec4 item_color[]; };
layout(std430, binding = 4) readonly buffer ItemWidthBuf { float item_width[]; };
// binding 5: paints (common.glsl, PAINTS_BINDING)
layout(std430, binding = 6) readonly buffer ItemBboxBuf { ivec4 item_bbox[]; };
layout(std430, binding = 7) readonly buffer ItemTileOffsetBuf { int item_tile_offset[]; };
layout(std430, binding = 8) readonly buffer TileStartBuf { int tile_start[]; };
layout(std430, binding = 9) readonly buffer TileRefsBuf { int tile_refs[]; };
layout(std430, binding = 10) readonly buffer TileBackdropBuf { float tile_backdrop[]; };
layout(std430, binding = 11) readonly buffer GradImageBuf { vec4 grad_image[]; };
// fast path: grad_lines [L*4]; fallback: per-reference slots [R*4]
layout(std430, binding = 12) buffer OutLinesBuf { float out_lines[]; };
// fast path: grad_color [I*4] then grad_width [I] from u_width_base;
// fallback: per path-tile colour slots [PT*4] then width slots [PT] from u_width_base
layout(std430, binding = 13) buffer OutItemsBuf { float out_items[]; };
layout(std430, binding = 14) buffer RowGradBuf { float row_grad[]; };  // G [PT*16]
layout(std430, binding = 15) buffer LineItemBuf { int line_item[]; };  // item of each line, -1

uniform int u_width;
uniform int u_height;
uniform int u_items;
uniform int u_width_base;

shared float sh_dacc[256];  // fills: dL/dacc per pixel
shared vec4 sh_pg[256];     // strokes: dL/dcov * d cov / d(x0, y0, x1, y1) of the arg-max line
shared int sh_arg[256];     // strokes: arg-max reference (offset in the tile's refs), -1 none
shared vec4 sh_col[256];    // dL/dcolor per pixel
shared float sh_dw[256];    // dL/dwidth per pixel
#ifndef BW_FLOAT_ATOMICS
shared vec4 sh_red[256];    // fallback: row sums of each task
shared float sh_red_w[256];
#endif
shared int sh_zmin;

#ifdef BW_FLOAT_ATOMICS
void bw_add(uint i, float v) {
    if (v != 0.0) atomicAdd(out_lines[i], v);
}
void bw_add_item(uint i, float v) {
    if (v != 0.0) atomicAdd(out_items[i], v);
}
#endif

// Partials of fill contrib(line, px, py) w.r.t. (x0, y0, x1, y1) ("Fill partials" of the doc).
// The partials of A (mean of f over [ua, ub]) are written as integrals over the segment's
// parameter s in [0, 1] restricted to S = {s: 0 < ua + s w < 1}: dA/dub = -int_S s ds,
// dA/dua = -int_S (1 - s) ds. Same values as the doc's closed form, but without its f32
// cancellation for nearly vertical lines (w small).
vec4 bw_fill_partials(vec4 ln, float px, float py) {
    float x0 = ln.x, y0 = ln.y, x1 = ln.z, y1 = ln.w;
    float ia = (py < y0 && y0 < py + 1.0) ? 1.0 : 0.0;
    float ib = (py < y1 && y1 < py + 1.0) ? 1.0 : 0.0;
    float dy = y1 - y0, dx = x1 - x0;
    float ya = clamp(y0, py, py + 1.0), yb = clamp(y1, py, py + 1.0);
    float la, lb;
    if (dy == 0.0) {
        // A horizontal line has zero coverage, but tilting it sweeps area in its own row only.
        if (ia == 0.0) return vec4(0.0);
        la = 0.0;
        lb = 1.0;
    } else {
        if (ya == yb) return vec4(0.0);
        la = clamp((ya - y0) / dy, 0.0, 1.0);
        lb = clamp((yb - y0) / dy, 0.0, 1.0);
    }
    float ua = x0 + la * dx - px, ub = x0 + lb * dx - px;
    float D = yb - ya, Ds = (lb - la) * dx;
    float w = ub - ua;
    float A, Aa, Ab;
    if (abs(w) <= 1e-6) {
        float m = 0.5 * (ua + ub);
        A = clamp(1.0 - m, 0.0, 1.0);
        float fp = (m > 0.0 && m < 1.0) ? -0.5 : 0.0;
        Aa = fp;
        Ab = fp;
    } else {
        A = mean_f(ua, ub);
        float s0, s1;
        if (w > 0.0) {
            s0 = clamp(-ua / w, 0.0, 1.0);
            s1 = clamp((1.0 - ua) / w, 0.0, 1.0);
        } else {
            s0 = clamp((1.0 - ua) / w, 0.0, 1.0);
            s1 = clamp(-ua / w, 0.0, 1.0);
        }
        float J = max(s1 - s0, 0.0);
        float I = s1 > s0 ? 0.5 * (s1 - s0) * (s1 + s0) : 0.0;
        Ab = -I;
        Aa = -(J - I);
    }
    vec4 g;
    g.x = D * (Aa * (1.0 - la) + Ab * (1.0 - lb));
    g.z = D * (Aa * la + Ab * lb);
    g.y = -ia * A + Ds * (Aa * (ia - 1.0 + la) + Ab * (lb - 1.0));
    g.w = ib * A + Ds * (-Aa * la + Ab * (ib - lb));
    return g;
}

// Stroke coverage of one line (contract items 7 and 8 of docs/architecture-changes.md: butt and
// square cap factors along the whole line, distance terms clamp(min(h + 0.5 - dist, 2h), 0, 1)).
// With want, gp = d cov / d(x0, y0, x1, y1) and gh = d cov / d h (d/dwidth = gh / 2).
float bw_stroke(vec4 ln, int flags, int cap, float h, vec2 c, bool want, out vec4 gp, out float gh) {
    gp = vec4(0.0);
    gh = 0.0;
    vec2 p0 = ln.xy, p1 = ln.zw, d = p1 - p0;
    float len = sqrt(dot(d, d));
    bool scap = (flags & 1) != 0, ecap = (flags & 2) != 0;
    if (len < 1e-6) {
        if ((scap || ecap) && cap == CAP_BUTT) return 0.0;
        vec2 r = c - p0;
        float e0 = length(r);
        float v = h + 0.5 - e0;
        bool thin = 2.0 * h < v;
        float m = min(v, 2.0 * h);
        if (want && m > 0.0 && m < 1.0) {
            gh = thin ? 2.0 : 1.0;
            if (!thin && e0 > 0.0) gp.xy = r / e0;
        }
        return clamp(m, 0.0, 1.0);
    }
    vec2 u = d / len;
    vec2 w = c - p0;
    float along = dot(w, u);
    float t = along / len;
    float cr = u.x * w.y - u.y * w.x;
    float q = abs(cr);
    float sg = cr > 0.0 ? 1.0 : (cr < 0.0 ? -1.0 : 0.0);
    vec2 nh = vec2(-u.y, u.x) * sg;  // unit normal from the line towards c (0 on the line)
    bool flat_ = cap != CAP_ROUND;
    float ext = cap == CAP_SQUARE ? h : 0.0;
    bool before = t < 0.0, after = t > 1.0;
    bool use_e = (before && !(scap && flat_)) || (after && !(ecap && flat_));
    vec2 ep = after ? p1 : p0;
    vec2 re = c - ep;
    float e = length(re);
    float bv = h + 0.5 - (use_e ? e : q);
    bool thin = 2.0 * h < bv;
    float bm = min(bv, 2.0 * h);
    float base = clamp(bm, 0.0, 1.0);
    bool bon = bm > 0.0 && bm < 1.0;
    float fe = 1.0, fs = 1.0;
    bool fe_act = false, fs_act = false;
    if (ecap && flat_) {
        float fv = ext + 0.5 - (along - len);
        fe = clamp(fv, 0.0, 1.0);
        fe_act = fv > 0.0 && fv < 1.0;
    }
    if (scap && flat_) {
        float fv = ext + 0.5 + along;
        fs = clamp(fv, 0.0, 1.0);
        fs_act = fv > 0.0 && fv < 1.0;
    }
    float cov = base * fe * fs;
    if (!want) return cov;
    vec4 gb = vec4(0.0);
    float hb = 0.0;
    if (bon) {
        hb = thin ? 2.0 : 1.0;
        if (!thin) {
            if (use_e) {
                vec2 ge = e > 0.0 ? re / e : vec2(0.0);
                if (after) gb.zw = ge; else gb.xy = ge;
            } else {
                gb = vec4((1.0 - t) * nh, t * nh);
            }
        }
    }
    float hf = cap == CAP_SQUARE ? 1.0 : 0.0;
    float r = q / len;
    gp = gb * (fe * fs);
    gh = hb * fe * fs;
    if (fe_act) {
        gp += vec4(r * nh, u - r * nh) * (base * fs);
        gh += hf * base * fs;
    }
    if (fs_act) {
        gp += vec4(-u - r * nh, r * nh) * (base * fe);
        gh += hf * base * fe;
    }
    return cov;
}

// Coverage of item k at this pixel. Fills: v = acc; strokes: v = cov, arg = arg-max reference
// (offset from r0; ties go to the lowest line index so the order of tile_refs does not matter).
float bw_item_cov(int kind, int cap, float h, int pt, int r0, int r1, int row, vec2 c,
                  out float v, out int arg) {
    arg = -1;
    if (kind != KIND_STROKE) {
        float acc = tile_backdrop[pt * 16 + row];
        float px = c.x - 0.5, py = c.y - 0.5;
        for (int p = r0; p < r1; ++p) acc += fill_contrib(lines[tile_refs[p]], px, py);
        v = acc;
        return fill_rule_cov(acc, kind == KIND_EVENODD);
    }
    float best = -1.0;
    int best_l = 0x7fffffff;
    for (int p = r0; p < r1; ++p) {
        int l = tile_refs[p];
        vec4 gp;
        float gh;
        float cl = bw_stroke(lines[l], line_flags[l], cap, h, c, false, gp, gh);
        if (cl > best || (cl == best && l < best_l)) {
            best = cl;
            best_l = l;
            arg = p - r0;
        }
    }
    v = max(best, 0.0);
    return v;
}

// d cov / d acc of the fill rules.
float bw_rule_slope(float acc, bool evenodd) {
    float s = acc > 0.0 ? 1.0 : (acc < 0.0 ? -1.0 : 0.0);
    float a = abs(acc);
    if (!evenodd) return a < 1.0 ? s : 0.0;
    float m = mod(a, 2.0);
    return m < 1.0 ? s : (m > 1.0 ? -s : 0.0);
}

void main() {
    int tx = int(gl_WorkGroupID.x), ty = int(gl_WorkGroupID.y);
    int lid = int(gl_LocalInvocationIndex);
    int lx = int(gl_LocalInvocationID.x), ly = int(gl_LocalInvocationID.y);
    int px = tx * TILE + lx, py = ty * TILE + ly;
    bool inside = px < u_width && py < u_height;
    vec2 c = vec2(float(px) + 0.5, float(py) + 0.5);
    vec4 g = inside ? grad_image[py * u_width + px] : vec4(0.0);
    if (lid == 0) sh_zmin = 0x7fffffff;

    // ---- pass 1: coverage, z and the log-transmittance above z
    float cache_v[BW_CACHE];
    int cache_a[BW_CACHE];
    int n = 0, zi = -1;
    float logsum = 0.0;
    for (int k = 0; k < u_items; ++k) {
        ivec4 bb = item_bbox[k];
        if (tx < bb.x || tx >= bb.z || ty < bb.y || ty >= bb.w) continue;
        int pt = item_tile_offset[k] + (ty - bb.y) * (bb.z - bb.x) + (tx - bb.x);
        int r0 = tile_start[pt], r1 = tile_start[pt + 1];
        for (int p = r0 + lid; p < r1; p += 256) line_item[tile_refs[p]] = k;
        ivec4 it = items[k];
        float v;
        int arg;
        float cov = bw_item_cov(it.x, it.z, 0.5 * item_width[k], pt, r0, r1, ly, c, v, arg);
        if (n < BW_CACHE) {
            cache_v[n] = v;
            cache_a[n] = arg;
        }
        float ca = it.y < 0 ? item_color[k].a : paint_color(it.y, c).a * item_color[k].a;
        float alpha = ca * cov;
        if (alpha >= 1.0 - 1e-6) {
            zi = n;
            logsum = 0.0;
        } else {
            logsum += log(1.0 - alpha);
        }
        ++n;
    }
    barrier();  // sh_zmin initialised
    if (inside) atomicMin(sh_zmin, max(zi, 0));
    barrier();
    int zmin = sh_zmin;
    int zstart = max(zi, 0);

    // ---- pass 2: composite and gradients
    vec4 R = vec4(0.0);
    float L = logsum;
    int idx = 0;
    int slot = lid >> 4, trow = lid & 15;
    for (int k = 0; k < u_items; ++k) {
        ivec4 bb = item_bbox[k];
        if (tx < bb.x || tx >= bb.z || ty < bb.y || ty >= bb.w) continue;
        int pt = item_tile_offset[k] + (ty - bb.y) * (bb.z - bb.x) + (tx - bb.x);
        int r0 = tile_start[pt], r1 = tile_start[pt + 1];
        ivec4 it = items[k];
        float h = 0.5 * item_width[k];
        float v;
        int arg;
        float cov;
        if (idx < BW_CACHE) {
            v = cache_v[idx];
            arg = cache_a[idx];
            cov = it.x == KIND_STROKE ? v : fill_rule_cov(v, it.x == KIND_EVENODD);
        } else {
            cov = bw_item_cov(it.x, it.z, h, pt, r0, r1, ly, c, v, arg);
        }
        vec4 col = item_color[k];
        if (it.y >= 0) {
            vec4 pc = paint_color(it.y, c);
            col = vec4(pc.rgb, pc.a * col.a);
        }
        float alpha = col.a * cov;
        if (idx >= zmin) {  // uniform: some pixel of the tile needs this item's gradient
            float dacc = 0.0, dw = 0.0;
            vec4 dcol = vec4(0.0), pg = vec4(0.0);
            int parg = -1;
            if (inside && idx >= zstart) {
                if (idx > zi) L -= log(1.0 - alpha);
                float T = exp(L);
                float dA = T * dot(g, vec4(col.rgb, 1.0) - R);
                if (it.y < 0) dcol = vec4(T * alpha * g.rgb, dA * cov);
                float dcov = dA * col.a;
                if (it.x != KIND_STROKE) {
                    dacc = dcov * bw_rule_slope(v, it.x == KIND_EVENODD);
                } else if (arg >= 0 && dcov != 0.0) {
                    int l = tile_refs[r0 + arg];
                    vec4 gp;
                    float gh;
                    bw_stroke(lines[l], line_flags[l], it.z, h, c, true, gp, gh);
                    pg = dcov * gp;
                    dw = 0.5 * dcov * gh;
                    parg = arg;
                }
            }
            sh_dacc[lid] = dacc;
            sh_col[lid] = dcol;
            sh_dw[lid] = dw;
            sh_pg[lid] = pg;
            sh_arg[lid] = parg;
            barrier();

            // Tasks: slot 0 of round 0 = colour, width and backdrop rows; the other slots take
            // references m*15 + slot - 1. Each task sums its tile row (16 pixels).
            int nref = r1 - r0;
            int rounds = max(1, (nref + 14) / 15);
            bool is_fill = it.x != KIND_STROKE;
            float fy = float(ty * TILE + trow);
            for (int m = 0; m < rounds; ++m) {
                vec4 s4 = vec4(0.0);
                float s1 = 0.0;
                int j = m * 15 + slot - 1;
                if (slot == 0) {
                    if (m == 0) {
                        float gs = 0.0;
                        for (int x = 0; x < 16; ++x) {
                            int pi = trow * 16 + x;
                            s4 += sh_col[pi];
                            s1 += sh_dw[pi];
                            gs += sh_dacc[pi];
                        }
                        if (is_fill) row_grad[pt * 16 + trow] = gs;
                    }
                } else if (j < nref) {
                    int l = tile_refs[r0 + j];
                    vec4 ln = lines[l];
                    if (is_fill) {
                        if (!(min(ln.y, ln.w) >= fy + 1.0 || max(ln.y, ln.w) < fy)) {
                            for (int x = 0; x < 16; ++x) {
                                float da = sh_dacc[trow * 16 + x];
                                if (da != 0.0)
                                    s4 += da * bw_fill_partials(ln, float(tx * TILE + x), fy);
                            }
                        }
                    } else {
                        for (int x = 0; x < 16; ++x) {
                            int pi = trow * 16 + x;
                            if (sh_arg[pi] == j) s4 += sh_pg[pi];
                        }
                    }
                }
#ifdef BW_FLOAT_ATOMICS
                if (slot == 0) {
                    if (m == 0) {
                        bw_add_item(uint(k * 4 + 0), s4.x);
                        bw_add_item(uint(k * 4 + 1), s4.y);
                        bw_add_item(uint(k * 4 + 2), s4.z);
                        bw_add_item(uint(k * 4 + 3), s4.w);
                        bw_add_item(uint(u_width_base + k), s1);
                    }
                } else if (j < nref) {
                    uint l4 = uint(tile_refs[r0 + j] * 4);
                    bw_add(l4 + 0u, s4.x);
                    bw_add(l4 + 1u, s4.y);
                    bw_add(l4 + 2u, s4.z);
                    bw_add(l4 + 3u, s4.w);
                }
#else
                sh_red[lid] = s4;
                sh_red_w[lid] = s1;
                barrier();
                if (trow == 0) {
                    vec4 t4 = vec4(0.0);
                    float t1 = 0.0;
                    for (int r = 0; r < 16; ++r) {
                        t4 += sh_red[lid + r];
                        t1 += sh_red_w[lid + r];
                    }
                    if (slot == 0) {
                        if (m == 0) {
                            int o = pt * 4;
                            out_items[o + 0] = t4.x;
                            out_items[o + 1] = t4.y;
                            out_items[o + 2] = t4.z;
                            out_items[o + 3] = t4.w;
                            out_items[u_width_base + pt] = t1;
                        }
                    } else if (j < nref) {
                        int o = (r0 + j) * 4;
                        out_lines[o + 0] = t4.x;
                        out_lines[o + 1] = t4.y;
                        out_lines[o + 2] = t4.z;
                        out_lines[o + 3] = t4.w;
                    }
                }
                barrier();
#endif
            }
#ifdef BW_FLOAT_ATOMICS
            barrier();  // the next item overwrites the shared pixel values
#endif
        }
        R = alpha * vec4(col.rgb, 1.0) + (1.0 - alpha) * R;
        ++idx;
    }
}
