// t3's cloth-cloth proximity contact (issue 46), the f32 mirror of
// src/collision/proximity.rs (Bridson, Fedkiw & Anderson 2002): written once
// for the device (kernels/bvh/bvh.cu: proximity_pairs, proximity_repel,
// proximity_impacts, proximity_apply) and the CPU tests (kernels/host_check.cpp,
// tests/cuda_arithmetic.rs).
//
// A pair is four cloth vertices and their weights (vertex against triangle:
// +1 and the triangle's barycentric weights negated; edge against edge:
// each edge's two), so the relative position of its two points is
// sum w_k x_k. The reference applies each pair's impulse in turn
// (Gauss-Seidel); the device sums every pair's change of a vertex's step
// velocity and gives the vertex the mean of them (Jacobi, as its velocity
// modification does), so a vertex in many pairs is not pushed once per pair.
#pragma once
#include "rays.cuh"

// Continuous-test sweeps a step (proximity.rs: CCD_SWEEPS).
#define PROXIMITY_SWEEPS 8
// Share of the overlap a repulsion pushes apart per step (REPULSION_SHARE).
#define PROXIMITY_REPULSION_SHARE 0.1f
// A pair within this share of its size of touching at a coplanar time is a
// hit: f32 resolves a difference of ~1 m coordinates to ~1e-7 m, so the
// reference's 1e-6 would miss touching pairs (a hit only stops approach).
#define PROXIMITY_TOUCH 1e-3f
#define PROXIMITY_TOUCH_MIN 1e-6f

struct ProximityPair {
    unsigned v[4];
    float w[4];
    unsigned vertex_triangle;  // 1: v[0] against triangle v[1..3]; 0: edge v[0]v[1] against edge v[2]v[3]
    unsigned pad[3];
};

// Barycentric weights of the point of triangle (a, b, c) nearest p.
CB_HD Vec3 closest_weights_on_triangle(Vec3 p, Vec3 a, Vec3 b, Vec3 c) { return barycentric(closest_point_triangle(p, a, b, c), a, b, c); }

// Parameters (s on p0p1, r on q0q1) of the segments' nearest points (Ericson 5.1.9, closest_on_segments).
CB_HD void closest_on_segments(Vec3 p0, Vec3 p1, Vec3 q0, Vec3 q1, float* s_out, float* r_out) {
    const float eps = 1.1920929e-7f;
    Vec3 d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
    float a = dot(d1, d1), e = dot(d2, d2), f = dot(d2, r);
    float s = 0.f, t = 0.f;
    if (a <= eps && e <= eps) {
    } else if (a <= eps) {
        t = fminf(fmaxf(f / e, 0.f), 1.f);
    } else {
        float c = dot(d1, r);
        if (e <= eps) {
            s = fminf(fmaxf(-c / a, 0.f), 1.f);
        } else {
            float b = dot(d1, d2);
            float denom = a * e - b * b;
            s = denom > 0.f ? fminf(fmaxf((b * f - c * e) / denom, 0.f), 1.f) : 0.f;
            t = (b * s + f) / e;
            if (t < 0.f) {
                t = 0.f;
                s = fminf(fmaxf(-c / a, 0.f), 1.f);
            } else if (t > 1.f) {
                t = 1.f;
                s = fminf(fmaxf((b - c) / a, 0.f), 1.f);
            }
        }
    }
    *s_out = s;
    *r_out = t;
}

CB_HD ProximityPair vertex_triangle_pair(unsigned p, unsigned a, unsigned b, unsigned c, Vec3 w) {
    return ProximityPair{{p, a, b, c}, {1.f, -w.x, -w.y, -w.z}, 1u, {0u, 0u, 0u}};
}

CB_HD ProximityPair edge_edge_pair(unsigned a, unsigned b, unsigned c, unsigned d, float s, float r) {
    return ProximityPair{{a, b, c, d}, {1.f - s, s, -(1.f - r), -r}, 0u, {0u, 0u, 0u}};
}

// sum w_k p_k of the pair's own four values.
CB_HD Vec3 pair_relative(const ProximityPair& q, const Vec3* p) { return p[0] * q.w[0] + p[1] * q.w[1] + p[2] * q.w[2] + p[3] * q.w[3]; }

// The impulse scale changing the pair's relative velocity along a unit
// direction by dv, given the vertices' inverse masses (0: none can move).
CB_HD float pair_impulse(const ProximityPair& q, const float* inv_mass, float dv) {
    float denom = 0.f;
    for (int k = 0; k < 4; ++k) denom += q.w[k] * q.w[k] * inv_mass[k];
    return denom > 0.f ? dv / denom : 0.f;
}

// The repulsion of a pair at its start positions x0 and step velocities u:
// each vertex's change of step velocity into du (zero where it gets none).
// Within `h` and approaching faster than the push, the approach is stopped
// and a share of the overlap pushed apart; the tangential relative velocity
// loses up to `friction` times the normal change. Returns whether it acted.
CB_HD bool pair_repulsion(const ProximityPair& q, const Vec3* x0, const Vec3* u, const float* inv_mass, float dt, float h, float friction, Vec3* du) {
    for (int k = 0; k < 4; ++k) du[k] = v3(0.f, 0.f, 0.f);
    Vec3 gap = pair_relative(q, x0);
    float d = length(gap);
    if (d >= h || d <= 0.f) return false;
    Vec3 n = gap / d;
    Vec3 rel = pair_relative(q, u);
    float vn = dot(rel, n);
    float target = PROXIMITY_REPULSION_SHARE * (h - d) / dt;
    if (vn >= target) return false;
    float dvn = target - vn;
    float j = pair_impulse(q, inv_mass, dvn);
    if (j == 0.f) return false;
    for (int k = 0; k < 4; ++k) du[k] = n * (j * q.w[k] * inv_mass[k]);
    Vec3 tangential = rel - n * vn;
    float speed = length(tangential);
    if (friction > 0.f && speed > 0.f) {
        float slow = fminf(friction * dvn, speed);
        float jt = pair_impulse(q, inv_mass, -slow);
        for (int k = 0; k < 4; ++k) du[k] = du[k] + tangential / speed * (jt * q.w[k] * inv_mass[k]);
    }
    return true;
}

// The cubic's coefficients (constant first) through its values at t = 0, 1/3, 2/3, 1 (cubic_through).
CB_HD void cubic_through(const float* f, float* c) {
    const float h = 1.f / 3.f;
    float d1a = (f[1] - f[0]) / h, d1b = (f[2] - f[1]) / h, d1c = (f[3] - f[2]) / h;
    float d2a = (d1b - d1a) / (2.f * h), d2b = (d1c - d1b) / (2.f * h);
    float d3 = (d2b - d2a) / (3.f * h);
    c[0] = f[0];
    c[1] = d1a - d2a * h + d3 * 2.f * h * h;
    c[2] = d2a - d3 * 3.f * h;
    c[3] = d3;
}

CB_HD float cubic_at(const float* c, float t) { return ((c[3] * t + c[2]) * t + c[1]) * t + c[0]; }

// The cubic's real roots in [0, 1], ascending, into roots (at most 3):
// its monotone pieces between the derivative's roots, each bisected
// (cubic_roots_in_unit). Returns how many.
CB_HD int cubic_roots_in_unit(const float* c, float* roots) {
    float cuts[4];
    int m = 0;
    cuts[m++] = 0.f;
    float qa = 3.f * c[3], qb = 2.f * c[2], qc = c[1];
    if (fabsf(qa) > 0.f) {
        float disc = qb * qb - 4.f * qa * qc;
        if (disc >= 0.f) {
            float s = sqrtf(disc);
            float r0 = (-qb - s) / (2.f * qa), r1 = (-qb + s) / (2.f * qa);
            if (r0 > r1) {
                float t = r0;
                r0 = r1;
                r1 = t;
            }
            if (r0 > 0.f && r0 < 1.f) cuts[m++] = r0;
            if (r1 > 0.f && r1 < 1.f) cuts[m++] = r1;
        }
    } else if (fabsf(qb) > 0.f) {
        float t = -qc / qb;
        if (t > 0.f && t < 1.f) cuts[m++] = t;
    }
    cuts[m++] = 1.f;
    int n = 0;
    for (int i = 0; i + 1 < m; ++i) {
        float lo = cuts[i], hi = cuts[i + 1];
        float flo = cubic_at(c, lo), fhi = cubic_at(c, hi);
        if (flo == 0.f) {
            roots[n++] = lo;
            continue;
        }
        if ((flo < 0.f) == (fhi < 0.f) && fhi != 0.f) continue;
        for (int k = 0; k < 30; ++k) {
            float mid = 0.5f * (lo + hi);
            if ((cubic_at(c, mid) < 0.f) == (flo < 0.f)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        roots[n++] = 0.5f * (lo + hi);
    }
    return n;
}

// Where the pair's vertices, moving linearly by u dt from x0, first meet
// during the step: the pair weighted there (*hit) and the unit normal there
// pointing to the first side's start (*normal). The positions are taken
// relative to the pair's first vertex, so f32 keeps the small differences.
CB_HD bool pair_impact(const ProximityPair& q, const Vec3* x0, const Vec3* u, float dt, ProximityPair* hit, Vec3* normal) {
    Vec3 o = x0[0];
    Vec3 s[4], m[4];
    float scale = 0.f;
    for (int k = 0; k < 4; ++k) {
        s[k] = x0[k] - o;
        m[k] = u[k] * dt;
        scale = fmaxf(scale, length(m[k]) + length(s[k]));
    }
    float f[4];
    for (int i = 0; i < 4; ++i) {
        float t = (float)i / 3.f;
        Vec3 p0 = s[0] + m[0] * t, p1 = s[1] + m[1] * t, p2 = s[2] + m[2] * t, p3 = s[3] + m[3] * t;
        f[i] = dot(p1 - p0, cross(p2 - p0, p3 - p0));
    }
    float c[4], roots[3];
    cubic_through(f, c);
    int n = cubic_roots_in_unit(c, roots);
    float eps = fmaxf(PROXIMITY_TOUCH * scale, PROXIMITY_TOUCH_MIN);
    for (int r = 0; r < n; ++r) {
        float t = roots[r];
        Vec3 p[4];
        for (int k = 0; k < 4; ++k) p[k] = s[k] + m[k] * t;
        ProximityPair h;
        Vec3 nrm;
        if (q.vertex_triangle) {
            Vec3 w = closest_weights_on_triangle(p[0], p[1], p[2], p[3]);
            h = vertex_triangle_pair(q.v[0], q.v[1], q.v[2], q.v[3], w);
            nrm = cross(p[2] - p[1], p[3] - p[1]);
        } else {
            float a, b;
            closest_on_segments(p[0], p[1], p[2], p[3], &a, &b);
            h = edge_edge_pair(q.v[0], q.v[1], q.v[2], q.v[3], a, b);
            nrm = cross(p[1] - p[0], p[3] - p[2]);
        }
        if (length(pair_relative(h, p)) > eps) continue;
        Vec3 side = pair_relative(h, s);
        float l = length(nrm);
        if (l > 0.f) {
            nrm = nrm / l;
        } else {
            float ls = length(side);
            if (ls <= 0.f) continue;
            nrm = side / ls;
        }
        *hit = h;
        *normal = dot(nrm, side) < 0.f ? -nrm : nrm;
        return true;
    }
    return false;
}

// The continuous test's stop of one pair: where it meets during the step
// and still approaches there, each vertex's change of step velocity that
// stops the approach along the normal (du; zero otherwise). Returns whether
// it met (approaching or not).
CB_HD bool pair_stop(const ProximityPair& q, const Vec3* x0, const Vec3* u, const float* inv_mass, float dt, Vec3* du) {
    for (int k = 0; k < 4; ++k) du[k] = v3(0.f, 0.f, 0.f);
    ProximityPair hit;
    Vec3 n;
    if (!pair_impact(q, x0, u, dt, &hit, &n)) return false;
    float vn = dot(pair_relative(hit, u), n);
    if (vn < 0.f) {
        float j = pair_impulse(hit, inv_mass, -vn);
        for (int k = 0; k < 4; ++k) du[k] = n * (j * hit.w[k] * inv_mass[k]);
    }
    return true;
}

// Whether cloth vertex a is b or sewn to it (weld_root null: no weld groups).
CB_HD bool same_point(unsigned a, unsigned b, const unsigned* weld_root) {
    if (a == b) return true;
    if (!weld_root || weld_root[a] == 0xffffffffu) return false;
    return weld_root[a] == weld_root[b];
}

// What the candidate search reads: the step's start and end positions
// (stride 4, w the inverse mass), the cloth triangles' tree (leaf boxes over
// the step), the triangles, their sides (2 vertices each; 3 a triangle;
// each side's first triangle), the weld roots, and the thickness.
struct PairInputs {
    Points x0, x;
    const BvhNode* nodes;
    const unsigned* tris;
    const unsigned* edges;
    const unsigned* tri_edges;
    const unsigned* edge_first_tri;
    const unsigned* weld_root;
    unsigned n, n_edges;
    float pad;
};

CB_HD Box3 swept_point_box(Points a, Points b, unsigned i, float pad) {
    Vec3 p = point(a, i), q = point(b, i);
    return Box3{vmin(p, q) - v3(pad, pad, pad), vmax(p, q) + v3(pad, pad, pad)};
}

CB_HD bool boxes_overlap(Box3 a, Box3 b) {
    return a.lo.x <= b.hi.x && a.lo.y <= b.hi.y && a.lo.z <= b.hi.z && b.lo.x <= a.hi.x && b.lo.y <= a.hi.y && b.lo.z <= a.hi.z;
}

// ---- Untangling (src/collision/untangle.rs): a simplified global
// intersection analysis over the crossings a step starts with ----

// A cut: side `edge` of the cloth through triangle `triangle` at the step's start.
struct ProximityCut {
    unsigned edge, triangle;
};

// Whether segment pq passes through triangle abc (geometry.rs:
// segment_crosses_triangle), taken relative to p so f32 keeps the small
// differences; its ends not within 1e-6 of the segment's length of the plane.
CB_HD bool segment_crosses_triangle(Vec3 p, Vec3 q, Vec3 a, Vec3 b, Vec3 c) {
    float t;
    return ray_triangle(v3(0.f, 0.f, 0.f), q - p, a - p, b - p, c - p, 1.f, &t) && t > 1e-6f && t < 1.f - 1e-6f;
}

// Whether side ab passes through triangle t at x0, sharing no point with
// it (untangle.rs's cuts; proximity.rs: gather_pairs).
CB_HD bool side_cuts_triangle(const PairInputs& in, unsigned a, unsigned b, unsigned t) {
    unsigned ta = in.tris[3 * t], tb = in.tris[3 * t + 1], tc = in.tris[3 * t + 2];
    if (same_point(a, ta, in.weld_root) || same_point(a, tb, in.weld_root) || same_point(a, tc, in.weld_root)) return false;
    if (same_point(b, ta, in.weld_root) || same_point(b, tb, in.weld_root) || same_point(b, tc, in.weld_root)) return false;
    return segment_crosses_triangle(point(in.x0, a), point(in.x0, b), point(in.x0, ta), point(in.x0, tb), point(in.x0, tc));
}

// The candidate pairs of query i (proximity.rs: gather_pairs): i < n, vertex
// i against every triangle not its own (nor a sewn vertex's) whose swept box
// comes within pad; i = n + e, side e against every side f > e of those
// triangles (each f asked once, from its first triangle), none sharing a
// point. Each pair weighted at its nearest points at the start, handed to
// emit; each triangle side e passes through at the start, to emit_cut(e, t).
// Returns 1 where the traversal's stack overflowed.
template <typename Emit, typename EmitCut>
CB_HD int candidate_pairs(const PairInputs& in, unsigned i, Emit emit, EmitCut emit_cut) {
    bool vertex = i < in.n;
    unsigned e = vertex ? 0u : i - in.n;
    unsigned a = vertex ? i : in.edges[2 * e], b = vertex ? i : in.edges[2 * e + 1];
    Box3 query = swept_point_box(in.x0, in.x, a, in.pad);
    if (!vertex) query = box_union(query, swept_point_box(in.x0, in.x, b, in.pad));
    Vec3 o = point(in.x0, a);
    int stack[BVH_STACK];
    int top = 0, overflowed = 0;
    stack[top++] = 0;
    while (top > 0) {
        const BvhNode& nd = in.nodes[stack[--top]];
        if (!boxes_overlap(nd.box, query)) continue;
        if (nd.primitive < 0) {
            if (top + 2 > BVH_STACK) {
                overflowed = 1;
                continue;
            }
            stack[top++] = nd.left;
            stack[top++] = nd.right;
            continue;
        }
        unsigned t = (unsigned)nd.primitive;
        unsigned ta = in.tris[3 * t], tb = in.tris[3 * t + 1], tc = in.tris[3 * t + 2];
        if (vertex) {
            if (same_point(a, ta, in.weld_root) || same_point(a, tb, in.weld_root) || same_point(a, tc, in.weld_root)) continue;
            Vec3 w = closest_weights_on_triangle(v3(0.f, 0.f, 0.f), point(in.x0, ta) - o, point(in.x0, tb) - o, point(in.x0, tc) - o);
            emit(vertex_triangle_pair(a, ta, tb, tc, w));
            continue;
        }
        if (side_cuts_triangle(in, a, b, t)) emit_cut(e, t);
        for (int j = 0; j < 3; ++j) {
            unsigned f = in.tri_edges[3 * t + j];
            if (f <= e || in.edge_first_tri[f] != t) continue;
            unsigned c = in.edges[2 * f], d = in.edges[2 * f + 1];
            if (!boxes_overlap(query, box_union(swept_point_box(in.x0, in.x, c, 0.f), swept_point_box(in.x0, in.x, d, 0.f)))) continue;
            if (same_point(a, c, in.weld_root) || same_point(a, d, in.weld_root) || same_point(b, c, in.weld_root) || same_point(b, d, in.weld_root)) continue;
            float s, r;
            closest_on_segments(v3(0.f, 0.f, 0.f), point(in.x0, b) - o, point(in.x0, c) - o, point(in.x0, d) - o, &s, &r);
            emit(edge_edge_pair(a, b, c, d, s, r));
        }
    }
    return overflowed;
}

// A pair's four vertices' start positions, step velocities (stride 4) and inverse masses.
CB_HD void gather_pair(const ProximityPair& q, Points x0, Points u, Vec3* p0, Vec3* pu, float* w) {
    for (int k = 0; k < 4; ++k) {
        p0[k] = point(x0, q.v[k]);
        w[k] = x0.p[(unsigned long long)q.v[k] * x0.stride + 3];
        pu[k] = point(u, q.v[k]);
    }
}

// A pair with a vertex the untangling sends back through the cloth: left
// out of the step's contact, which would hold it where it is (proximity.rs
// leaves such pairs out). exempt: a word a vertex, nonzero for those.
CB_HD bool pair_exempt(const ProximityPair& q, const unsigned* exempt) {
    return exempt[q.v[0]] || exempt[q.v[1]] || exempt[q.v[2]] || exempt[q.v[3]];
}

// The root of v's part: parent links followed to the vertex that is its
// own parent, halving the path on the way. Volatile: other threads link
// roots while this one reads (on the device, in the same launch).
CB_HD unsigned part_root(unsigned* parent, unsigned v) {
    volatile unsigned* p = parent;
    unsigned next;
    while ((next = p[v]) != v) {
        unsigned grand = p[next];
        if (grand != next) p[v] = grand;
        v = next;
    }
    return v;
}

// Joins the parts of a and b, the larger root under the smaller, so each
// part's root is its lowest vertex (untangle.rs: Parts). cas(word, expected,
// desired) returns the word's old value (atomicCAS on the device).
template <typename Cas>
CB_HD void join_parts(unsigned* parent, unsigned a, unsigned b, Cas cas) {
    while (true) {
        a = part_root(parent, a);
        b = part_root(parent, b);
        if (a == b) return;
        if (a < b) {
            unsigned t = a;
            a = b;
            b = t;
        }
        if (cas(&parent[a], a, b) == a) return;
    }
}

// A part's claim to be its piece's right one: the larger part first, of
// equal ones the one with the lowest vertex (untangle.rs keeps the first
// largest met in vertex order); the piece keeps the maximum.
CB_HD unsigned long long part_claim(unsigned size, unsigned root) { return ((unsigned long long)size << 32) | (unsigned long long)(0xffffffffu - root); }
CB_HD unsigned claimed_root(unsigned long long claim) { return 0xffffffffu - (unsigned)(claim & 0xffffffffull); }

// What the untangling reads: the start positions, the triangles and sides,
// the cuts, each vertex's part root (compressed), each piece's claim
// (indexed by the piece's root) and each vertex's piece.
struct UntangleInputs {
    Points x0;
    const unsigned* tris;
    const unsigned* edges;
    const ProximityCut* cuts;
    unsigned n_cuts;
    const unsigned* parts;
    const unsigned long long* claims;
    const unsigned* pieces;
};

// Whether vertex v lies in a part other than its piece's largest.
CB_HD bool tangled(const UntangleInputs& in, unsigned v) { return in.parts[v] != claimed_root(in.claims[in.pieces[v]]); }

// The side of tangled vertex v's nearest cut that parts its part from a
// right one: the pierced triangle's centroid (*at) and its unit normal
// towards the cut side's right end (*towards). False where there is none.
CB_HD bool nearest_cut_side(const UntangleInputs& in, unsigned v, Vec3* at, Vec3* towards) {
    Vec3 p = point(in.x0, v);
    float nearest = 3.0e38f;
    *at = *towards = v3(0.f, 0.f, 0.f);
    for (unsigned k = 0; k < in.n_cuts; ++k) {
        unsigned a = in.edges[2 * in.cuts[k].edge], b = in.edges[2 * in.cuts[k].edge + 1];
        bool wa = tangled(in, a), wb = tangled(in, b);
        if (wa == wb) continue;
        unsigned bad = wa ? a : b, good = wa ? b : a;
        if (in.parts[bad] != in.parts[v]) continue;
        unsigned t = in.cuts[k].triangle;
        Vec3 q = point(in.x0, in.tris[3 * t]), r = point(in.x0, in.tris[3 * t + 1]), s = point(in.x0, in.tris[3 * t + 2]);
        Vec3 centroid = (q + r + s) / 3.f;
        float d = dot(p - centroid, p - centroid);
        if (d >= nearest) continue;
        Vec3 n = cross(r - q, s - q);
        float l = length(n);
        n = l > 0.f ? n / l : v3(0.f, 0.f, 0.f);
        nearest = d;
        *at = centroid;
        *towards = dot(point(in.x0, good) - centroid, n) >= 0.f ? n : n * -1.f;
    }
    return nearest < 3.0e38f;
}

// A tangled vertex's step velocity u, sent back through the plane (at,
// towards) to h beyond it at `speed` (m/s) at most (proximity.rs: untangle).
CB_HD Vec3 untangled_velocity(Vec3 x0, Vec3 u, Vec3 at, Vec3 towards, float h, float dt, float speed, bool movable) {
    float need = h - dot(x0 - at, towards);
    float target = fminf(need / dt, speed);
    float along = dot(u, towards);
    if (movable && need > 0.f && along < target) return u + towards * (target - along);
    return u;
}
