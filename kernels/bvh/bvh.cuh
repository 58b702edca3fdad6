// Ray casting over a linear BVH (t3's collision rays), written once for the
// device and for the CPU tests (kernels/host_check.cpp, tests/cuda_bvh.rs):
// Morton codes, the hierarchy of Karras (2012) over sorted codes, bottom-up
// refit with one counter per internal node, a watertight ray-triangle test
// (Woop, Benthin, Wald 2013) and a traversal whose fixed stack cannot
// overflow (its depth bounds the tree's: see BVH_STACK).
#pragma once
#include "cloth.cuh"

struct Box3 {
    Vec3 lo, hi;
};

// Positions read from floats `stride` apart: the body's (x, y, z) and the
// cloth's (x, y, z, 1/m) alike, m.
struct Points {
    const float* p;
    unsigned stride;
};
CB_HD Vec3 point(Points s, unsigned i) {
    const float* q = s.p + (unsigned long long)i * s.stride;
    return v3(q[0], q[1], q[2]);
}

CB_HD Box3 box_empty() { return Box3{v3(3.0e38f, 3.0e38f, 3.0e38f), v3(-3.0e38f, -3.0e38f, -3.0e38f)}; }
CB_HD Vec3 vmin(Vec3 a, Vec3 b) { return v3(fminf(a.x, b.x), fminf(a.y, b.y), fminf(a.z, b.z)); }
CB_HD Vec3 vmax(Vec3 a, Vec3 b) { return v3(fmaxf(a.x, b.x), fmaxf(a.y, b.y), fmaxf(a.z, b.z)); }
CB_HD Box3 box_union(Box3 a, Box3 b) { return Box3{vmin(a.lo, b.lo), vmax(a.hi, b.hi)}; }
CB_HD Box3 box_of(Vec3 a, Vec3 b, Vec3 c) { return Box3{vmin(a, vmin(b, c)), vmax(a, vmax(b, c))}; }
CB_HD float box_area(Box3 b) {
    Vec3 e = b.hi - b.lo;
    return 2.f * (e.x * e.y + e.y * e.z + e.z * e.x);
}

// Triangle p's box.
CB_HD Box3 triangle_box(Points pos, const unsigned* tris, unsigned p) { return box_of(point(pos, tris[3 * p]), point(pos, tris[3 * p + 1]), point(pos, tris[3 * p + 2])); }
CB_HD float comp(Vec3 v, int k) { return k == 0 ? v.x : (k == 1 ? v.y : v.z); }

// 10 bits per axis interleaved: x in bit 2, y in bit 1, z in bit 0 of each triple.
CB_HD unsigned expand_bits(unsigned v) {
    v = (v * 0x00010001u) & 0xFF0000FFu;
    v = (v * 0x00000101u) & 0x0F00F00Fu;
    v = (v * 0x00000011u) & 0xC30C30C3u;
    v = (v * 0x00000005u) & 0x49249249u;
    return v;
}

// The Morton code of p inside `scene` (30 bits).
CB_HD unsigned morton3(Vec3 p, Box3 scene) {
    Vec3 ext = scene.hi - scene.lo;
    float q[3] = {ext.x > 0.f ? (p.x - scene.lo.x) / ext.x : 0.f, ext.y > 0.f ? (p.y - scene.lo.y) / ext.y : 0.f, ext.z > 0.f ? (p.z - scene.lo.z) / ext.z : 0.f};
    unsigned b[3];
    for (int k = 0; k < 3; ++k) {
        float s = fminf(fmaxf(q[k] * 1024.f, 0.f), 1023.f);
        b[k] = (unsigned)s;
    }
    return expand_bits(b[0]) * 4u + expand_bits(b[1]) * 2u + expand_bits(b[2]);
}

CB_HD int clz32(unsigned x) {
#if defined(__CUDACC__)
    return __clz(x);
#else
    return x == 0 ? 32 : __builtin_clz(x);
#endif
}

// Length of the common prefix of sorted keys i and j (the index breaks
// ties between equal codes), -1 outside [0, n).
CB_HD int common_prefix(const unsigned* codes, int n, int i, int j) {
    if (j < 0 || j >= n) return -1;
    unsigned a = codes[i], b = codes[j];
    if (a == b) return 32 + clz32((unsigned)i ^ (unsigned)j);
    return clz32(a ^ b);
}

// Nodes: internal 0..n-2, leaf k at n-1+k (its primitive: order[k]). Child
// and parent links index this one array; the root is 0 (a single primitive:
// the leaf alone, node 0).
struct BvhNode {
    int left, right, parent;
    int primitive;  // leaves: the primitive; internal nodes: -1
    Box3 box;
};

// Karras (2012), "Maximizing parallelism in the construction of BVHs":
// internal node i's range of sorted keys and split, hence its children.
CB_HD void karras_children(const unsigned* codes, int n, int i, int* left, int* right) {
    int d = common_prefix(codes, n, i, i + 1) - common_prefix(codes, n, i, i - 1) > 0 ? 1 : -1;
    int min_prefix = common_prefix(codes, n, i, i - d);
    int lmax = 2;
    while (common_prefix(codes, n, i, i + lmax * d) > min_prefix) lmax *= 2;
    int l = 0;
    for (int t = lmax / 2; t >= 1; t /= 2)
        if (common_prefix(codes, n, i, i + (l + t) * d) > min_prefix) l += t;
    int j = i + l * d;
    int node_prefix = common_prefix(codes, n, i, j);
    int s = 0, t = l;
    do {
        t = (t + 1) >> 1;
        if (common_prefix(codes, n, i, i + (s + t) * d) > node_prefix) s += t;
    } while (t > 1);
    int gamma = i + s * d + (d < 0 ? -1 : 0);
    int lo = i < j ? i : j, hi = i < j ? j : i;
    *left = lo == gamma ? (n - 1) + gamma : gamma;
    *right = hi == gamma + 1 ? (n - 1) + gamma + 1 : gamma + 1;
}

// A box another thread may have just written (its writer fenced before the
// counter said it was done): on the device read through L2, not a possibly
// stale L1 line holding a neighbouring node.
CB_HD Box3 load_box_coherent(const Box3* b) {
#if defined(__CUDACC__)
    const float* f = reinterpret_cast<const float*>(b);
    return Box3{v3(__ldcg(f), __ldcg(f + 1), __ldcg(f + 2)), v3(__ldcg(f + 3), __ldcg(f + 4), __ldcg(f + 5))};
#else
    return *b;
#endif
}

// One step of the bottom-up refit from a node whose box is final: the
// parent's box is made by whichever child arrives second (its counter, from
// 0, counts arrivals; the second resets it). Returns the parent to continue
// from, or -1.
CB_HD int refit_up(BvhNode* nodes, unsigned* counters, int node) {
    int p = nodes[node].parent;
    if (p < 0) return -1;
#if defined(__CUDACC__)
    // This node's box visible to the device before its arrival counts.
    __threadfence();
    unsigned before = atomicAdd(&counters[p], 1u);
#else
    unsigned before = counters[p]++;
#endif
    if (before == 0u) return -1;
    // The second arrival: the node is done; its counter is ready for the next refit.
    counters[p] = 0u;
    nodes[p].box = box_union(load_box_coherent(&nodes[nodes[p].left].box), load_box_coherent(&nodes[nodes[p].right].box));
    return p;
}

// The watertight ray-triangle test of Woop, Benthin and Wald (2013): a ray
// through an edge or vertex shared by triangles hits at least one of them;
// no absolute epsilon (the CPU reference's `det < 1e-18` means nothing in
// f32). Hit at t in (0, tmax].
CB_HD bool ray_triangle(Vec3 org, Vec3 dir, Vec3 a, Vec3 b, Vec3 c, float tmax, float* t_out) {
    float ax_ = fabsf(dir.x), ay_ = fabsf(dir.y), az_ = fabsf(dir.z);
    int kz = ax_ > ay_ ? (ax_ > az_ ? 0 : 2) : (ay_ > az_ ? 1 : 2);
    int kx = (kz + 1) % 3, ky = (kx + 1) % 3;
    if (comp(dir, kz) < 0.f) {
        int s = kx;
        kx = ky;
        ky = s;
    }
    float dz = comp(dir, kz);
    if (dz == 0.f) return false;
    float sx = comp(dir, kx) / dz, sy = comp(dir, ky) / dz, sz = 1.f / dz;
    Vec3 A = a - org, B = b - org, C = c - org;
    float Ax = comp(A, kx) - sx * comp(A, kz), Ay = comp(A, ky) - sy * comp(A, kz);
    float Bx = comp(B, kx) - sx * comp(B, kz), By = comp(B, ky) - sy * comp(B, kz);
    float Cx = comp(C, kx) - sx * comp(C, kz), Cy = comp(C, ky) - sy * comp(C, kz);
    float U = Cx * By - Cy * Bx, V = Ax * Cy - Ay * Cx, W = Bx * Ay - By * Ax;
    if (U == 0.f || V == 0.f || W == 0.f) {
        // On an edge in f32: decide in double, as the paper does.
        U = (float)((double)Cx * (double)By - (double)Cy * (double)Bx);
        V = (float)((double)Ax * (double)Cy - (double)Ay * (double)Cx);
        W = (float)((double)Bx * (double)Ay - (double)By * (double)Ax);
    }
    if ((U < 0.f || V < 0.f || W < 0.f) && (U > 0.f || V > 0.f || W > 0.f)) return false;
    float det = U + V + W;
    if (det == 0.f) return false;
    float T = U * sz * comp(A, kz) + V * sz * comp(B, kz) + W * sz * comp(C, kz);
    if (det < 0.f) {
        T = -T;
        det = -det;
    }
    if (T <= 0.f || T > tmax * det) return false;
    *t_out = T / det;
    return true;
}

CB_HD bool ray_box(Vec3 org, Vec3 inv, Box3 b, float tmax) {
    float t0 = 0.f, t1 = tmax;
    for (int k = 0; k < 3; ++k) {
        float o = comp(org, k), id = comp(inv, k);
        float ta = (comp(b.lo, k) - o) * id, tb = (comp(b.hi, k) - o) * id;
        if (ta > tb) {
            float s = ta;
            ta = tb;
            tb = s;
        }
        // NaN (0 * inf on a slab face) keeps the interval: conservative.
        t0 = ta > t0 ? ta : t0;
        t1 = tb < t1 ? tb : t1;
        if (t0 > t1) return false;
    }
    return true;
}

// A traversal stack entry per tree level: Karras trees over 30-bit codes
// with the 32-bit index as a tie-break are at most 62 levels deep, and the
// traversal pushes one child per level it descends, so 64 never overflows
// (the traversal still checks and reports it, never dropping a subtree).
#define BVH_STACK 64

struct RayHit {
    int primitive;  // -1: none
    float t;
    int overflowed;
};

// Whether triangle (ia, ib, ic) is one of cloth vertex `skip`'s own: it
// holds the vertex, or (weld_root non-null) a member of its weld group
// (sewn, they are one point). skip < 0: none is.
CB_HD bool own_triangle(unsigned ia, unsigned ib, unsigned ic, int skip, const unsigned* weld_root) {
    if (skip < 0) return false;
    unsigned v = (unsigned)skip;
    if (ia == v || ib == v || ic == v) return true;
    if (!weld_root || weld_root[v] == 0xffffffffu) return false;
    unsigned r = weld_root[v];
    return weld_root[ia] == r || weld_root[ib] == r || weld_root[ic] == r;
}

// The nearest triangle the ray hits within tmax, skipping cloth vertex
// `skip`'s own triangles (own_triangle; -1 for none).
CB_HD RayHit bvh_trace(const BvhNode* nodes, Points positions, const unsigned* triangles, Vec3 org, Vec3 dir, float tmax, int skip,
                       const unsigned* weld_root = nullptr) {
    RayHit best = {-1, tmax, 0};
    Vec3 inv = v3(1.f / dir.x, 1.f / dir.y, 1.f / dir.z);
    int stack[BVH_STACK];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        int node = stack[--top];
        const BvhNode& nd = nodes[node];
        if (!ray_box(org, inv, nd.box, best.t)) continue;
        if (nd.primitive >= 0) {
            unsigned p = (unsigned)nd.primitive;
            unsigned ia = triangles[3 * p], ib = triangles[3 * p + 1], ic = triangles[3 * p + 2];
            if (own_triangle(ia, ib, ic, skip, weld_root)) continue;
            float t;
            if (ray_triangle(org, dir, point(positions, ia), point(positions, ib), point(positions, ic), best.t, &t) && (best.primitive < 0 || t < best.t)) {
                best.primitive = nd.primitive;
                best.t = t;
            }
            continue;
        }
        if (top + 2 > BVH_STACK) {
            best.overflowed = 1;
            continue;
        }
        stack[top++] = nd.left;
        stack[top++] = nd.right;
    }
    return best;
}

// barycentric of src/collision/rays.rs: coordinates of p (on or near the
// triangle's plane) in (a, b, c); the centroid for a degenerate triangle.
CB_HD Vec3 barycentric(Vec3 p, Vec3 a, Vec3 b, Vec3 c) {
    Vec3 v0 = b - a, v1 = c - a, v2 = p - a;
    float d00 = dot(v0, v0), d01 = dot(v0, v1), d11 = dot(v1, v1), d20 = dot(v2, v0), d21 = dot(v2, v1);
    float den = d00 * d11 - d01 * d01;
    // Relative to the triangle's size (the f64 reference's 1e-30 is
    // absolute): a sliver thinner than ~1e-3 rad is degenerate in f32.
    // (Against the longer edge: d00 * d11 underflows for a collapsed edge.)
    float longest = fmaxf(d00, d11);
    if (!(fabsf(den) > 1e-6f * longest * longest)) return v3(1.f / 3.f, 1.f / 3.f, 1.f / 3.f);
    float v = (d11 * d20 - d01 * d21) / den;
    float w = (d00 * d21 - d01 * d20) / den;
    return v3(1.f - v - w, v, w);
}

// The velocity of a surface at point q of triangle (a, b, c) whose corners
// move at va, vb, vc (surface_velocity of src/collision/rays.rs).
CB_HD Vec3 surface_velocity(Vec3 q, Vec3 a, Vec3 b, Vec3 c, Vec3 va, Vec3 vb, Vec3 vc) {
    Vec3 w = barycentric(q, a, b, c);
    return va * w.x + vb * w.y + vc * w.z;
}

// A cloth triangle's normal as the ray sees it: a sheet has two sides, the
// one facing the ray (direction d) is the surface (cast in src/collision/rays.rs).
CB_HD Vec3 facing_normal(Vec3 a, Vec3 b, Vec3 c, Vec3 d) {
    Vec3 n = cross(b - a, c - a);
    float l = length(n);
    if (l == 0.f) return v3(0.f, 0.f, 0.f);
    n = n / l;
    return dot(n, d) > 0.f ? -n : n;
}

// One compare-exchange of a bitonic sort over `n` (a power of two) keys
// with their values, for element i at stage (k, j) (k = 2, 4, .., n; j = k/2,
// .., 1): the BVH is built once per body and per cloth (refits after), so
// this simple sort of log2(n)^2/2 passes suffices; pad with 0xFFFFFFFF keys.
CB_HD void bitonic_step(unsigned* keys, int* values, unsigned i, unsigned j, unsigned k) {
    unsigned partner = i ^ j;
    if (partner <= i) return;
    bool ascending = (i & k) == 0u;
    unsigned a = keys[i], b = keys[partner];
    // Ties by value, so the order is total (the index breaks equal codes).
    bool out_of_order = a > b || (a == b && values[i] > values[partner]);
    if (out_of_order == ascending) {
        keys[i] = b;
        keys[partner] = a;
        int t = values[i];
        values[i] = values[partner];
        values[partner] = t;
    }
}

// ray_target of src/collision/rays.rs: where the response puts a vertex at
// o whose ray along d hit a surface of outward normal n at distance t.
CB_HD Vec3 ray_target(Vec3 o, Vec3 d, float t, Vec3 n, float offset) {
    float facing = dot(n, d);
    if (facing < 0.f) {
        float gap = t * -facing;
        return gap < offset ? o + n * (offset - gap) : o;
    }
    return o + d * t + n * offset;
}
