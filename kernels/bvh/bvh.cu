// t3's BVH and ray stages on the device (arithmetic in bvh.cuh and
// rays.cuh, shared with the CPU tests): Morton codes per triangle, the
// bitonic sort of the codes, Karras's hierarchy over them, bottom-up refit,
// the body's face normals, the rebuild rule's measure, the two
// collision rays per cloth vertex into the XYZW collision buffer, and the
// response to what they found. Compiled at run time by NVRTC (src/backends/cuda/).
#include "proximity.cuh"
#include "rays.cuh"
#include "skin.cuh"

__device__ __forceinline__ unsigned thread_index() { return blockIdx.x * blockDim.x + threadIdx.x + blockIdx.y * gridDim.x * blockDim.x; }

// Per triangle: its box and the Morton code of its centroid in `scene`;
// entries n..n_pow2 are the sort's padding.
extern "C" __global__ void morton_codes(unsigned n, unsigned n_pow2, const float* __restrict__ pos, unsigned stride, const unsigned* __restrict__ tris,
                                        Box3 scene, unsigned* __restrict__ codes, int* __restrict__ order, Box3* __restrict__ boxes) {
    unsigned p = thread_index();
    if (p >= n_pow2) return;
    if (p >= n) {
        codes[p] = 0xFFFFFFFFu;
        order[p] = 0x7FFFFFFF;
        return;
    }
    Box3 b = triangle_box(Points{pos, stride}, tris, p);
    boxes[p] = b;
    codes[p] = morton3((b.lo + b.hi) * 0.5f, scene);
    order[p] = (int)p;
}

// One pass (k, j) of the bitonic sort of the codes with their primitives
// over n_pow2 entries (the codes padded with 0xFFFFFFFF).
extern "C" __global__ void bitonic_pass(unsigned n_pow2, unsigned* keys, int* values, unsigned j, unsigned k) {
    unsigned i = thread_index();
    if (i >= n_pow2) return;
    bitonic_step(keys, values, i, j, k);
}

// Per internal node i of n primitives (codes sorted, `order` the primitive
// of each sorted key): children and parents; leaves take their primitive's
// box. Counters reset for the refit.
extern "C" __global__ void karras_hierarchy(unsigned n, const unsigned* __restrict__ codes, const int* __restrict__ order, const Box3* __restrict__ boxes,
                                            BvhNode* __restrict__ nodes, unsigned* __restrict__ counters) {
    unsigned i = thread_index();
    if (i >= n) return;
    nodes[n - 1 + i].left = -1;
    nodes[n - 1 + i].right = -1;
    nodes[n - 1 + i].primitive = order[i];
    nodes[n - 1 + i].box = boxes[order[i]];
    if (n == 1) nodes[0].parent = -1;
    if (i + 1 >= n) return;
    int l, r;
    karras_children(codes, (int)n, (int)i, &l, &r);
    nodes[i].left = l;
    nodes[i].right = r;
    nodes[i].primitive = -1;
    nodes[l].parent = (int)i;
    nodes[r].parent = (int)i;
    counters[i] = 0u;
    if (i == 0) nodes[0].parent = -1;
}

// Per leaf: walk up, the second child to arrive at a node making its box.
// Leaves' boxes from the current positions (a refit keeps the topology).
extern "C" __global__ void refit(unsigned n, const float* __restrict__ pos, unsigned stride, const unsigned* __restrict__ tris, BvhNode* nodes,
                                 unsigned* counters) {
    unsigned k = thread_index();
    if (k >= n) return;
    int at = (int)(n - 1 + k);
    nodes[at].box = triangle_box(Points{pos, stride}, tris, (unsigned)nodes[at].primitive);
    while ((at = refit_up(nodes, counters, at)) >= 0) {
    }
}

// The body's outward face normals, once per pose.
extern "C" __global__ void face_normals(unsigned n, const float* __restrict__ pos, const unsigned* __restrict__ tris, Vec3* __restrict__ out) {
    unsigned p = thread_index();
    if (p >= n) return;
    out[p] = face_normal(Points{pos, 3}, tris, p);
}

// Linear-blend skinning of a moving human body on the device (the reference
// is src/inputs/body/skin.rs; the maps' twin is shaders/gpu/skin.wgsl): each vertex moves
// by the weighted sum of its joints' 3x4 transforms (rows, world space). Its
// velocity over the step is (new - old) * inv_dt, old being what pos held, so
// neither positions nor velocities cross the bus; only the joints do.
extern "C" __global__ void skin_body(unsigned n, const float* __restrict__ rest, const unsigned* __restrict__ influences,
                                     const float* __restrict__ joints, float inv_dt, float* __restrict__ pos, float* __restrict__ velocity) {
    unsigned v = thread_index();
    if (v >= n) return;
    float moved[3];
    skin_vertex(rest + 3u * v, influences + 16u * v, joints, moved);
    for (int r = 0; r < 3; ++r) {
        velocity[3u * v + r] = (moved[r] - pos[3u * v + r]) * inv_dt;
        pos[3u * v + r] = moved[r];
    }
}

// The sum of the internal nodes' surface areas (m^2) into *sum: the
// measure of the rebuild rule (t3::REBUILD_RATIO).
extern "C" __global__ void internal_area(unsigned n_internal, const BvhNode* __restrict__ nodes, float* sum) {
    __shared__ float part[128];
    unsigned i = thread_index();
    part[threadIdx.x] = i < n_internal ? box_area(nodes[i].box) : 0.f;
    __syncthreads();
    for (unsigned s = blockDim.x / 2; s > 0; s /= 2) {
        if (threadIdx.x < s) part[threadIdx.x] += part[threadIdx.x + s];
        __syncthreads();
    }
    if (threadIdx.x == 0) atomicAdd(sum, part[0]);
}

// Counters of ray_contacts, per step (index in `counters`).
#define COUNT_BODY 0
#define COUNT_CLOTH 1
#define COUNT_SECOND_RAY 2
#define COUNT_INSIDE 3
#define COUNT_OVERFLOWED 4

// Per cloth vertex: its contact from the two rays (vertex_contact of
// rays.cuh) on the positions after integration. The XYZW buffer gets the
// hit's normal and distance (W < 0: none); `target` the response's target
// (w: ContactKind); `surface` the hit surface's velocity (w: ContactRay).
extern "C" __global__ void ray_contacts(StepParams P, RayParams R, const Vec4* __restrict__ x, const Vec4* __restrict__ v, const Vec4* __restrict__ normals,
                                        const BvhNode* __restrict__ body_nodes, const float* __restrict__ body_pos, const unsigned* __restrict__ body_tris,
                                        const Vec3* __restrict__ body_normals, const float* __restrict__ body_vel, const unsigned* __restrict__ part_starts,
                                        const BvhNode* __restrict__ cloth_nodes, const unsigned* __restrict__ cloth_tris, Vec4* __restrict__ buffer,
                                        Vec4* __restrict__ target, Vec4* __restrict__ surface, Vec4* __restrict__ rays, unsigned* __restrict__ counters,
                                        Vec4* __restrict__ pre, const unsigned* __restrict__ cloth_weld_root) {
    unsigned i = thread_index();
    if (i >= P.n) return;
    RayWorld w = {R.has_body ? body_nodes : nullptr,
                  Points{body_pos, 3},
                  body_tris,
                  body_normals,
                  Points{R.has_body_velocity ? body_vel : nullptr, 3},
                  part_starts,
                  R.part_start_count,
                  R.self_collision ? cloth_nodes : nullptr,
                  Points{reinterpret_cast<const float*>(x), 4},
                  Points{reinterpret_cast<const float*>(v), 4},
                  cloth_tris,
                  R.ray_length,
                  R.swept,
                  P.dt,
                  P.offset,
                  cloth_weld_root};
    Vec4 xi = x[i];
    if (P.write_pre) pre[i] = with_w(xyz(xi), 0.f);
    CastRay cast[2];
    RayContact c = vertex_contact(w, i, xyz(xi), xyz(v[i]), xyz(normals[i]), xi.w == 0.f, R.record_rays ? cast : nullptr);
    buffer[i] = with_w(c.normal, c.distance);
    target[i] = with_w(c.target, (float)c.kind);
    surface[i] = with_w(c.surface_velocity, (float)c.ray);
    if (R.record_rays) {
        for (int r = 0; r < 2; ++r) {
            rays[4 * i + 2 * r] = with_w(cast[r].direction, cast[r].length);
            rays[4 * i + 2 * r + 1] = Vec4{cast[r].hit, 0.f, 0.f, 0.f};
        }
    }
    if (c.kind == CONTACT_BODY) atomicAdd(&counters[COUNT_BODY], 1u);
    if (c.kind == CONTACT_CLOTH) atomicAdd(&counters[COUNT_CLOTH], 1u);
    if (c.kind != CONTACT_NONE && c.ray == RAY_ANTI_NORMAL) atomicAdd(&counters[COUNT_SECOND_RAY], 1u);
    if (c.ray == RAY_INSIDE) atomicAdd(&counters[COUNT_INSIDE], 1u);
    if (c.overflowed) atomicAdd(&counters[COUNT_OVERFLOWED], 1u);
}

// The response to each vertex's contact, in place (its own entries only).
extern "C" __global__ void ray_response(StepParams P, Vec4* __restrict__ x, Vec4* __restrict__ v, const Vec4* __restrict__ buffer,
                                        const Vec4* __restrict__ target, const Vec4* __restrict__ surface) {
    unsigned i = thread_index();
    if (i >= P.n) return;
    Vec4 t = target[i];
    int kind = (int)t.w;
    if (kind == CONTACT_NONE) return;
    RayContact c = {kind, (int)surface[i].w, xyz(buffer[i]), buffer[i].w, xyz(t), xyz(surface[i]), 0};
    Vec4 xi = x[i];
    Vec3 px = xyz(xi), pv = xyz(v[i]);
    respond_to(c, P.mu, P.resilience, &px, &pv);
    x[i] = with_w(px, xi.w);
    v[i] = with_w(pv, 0.f);
}

// ---- The cloth-cloth proximity contact (proximity.cuh; issue 46) ----
// Over the step's motion: x0 where it started, x where it ends after the
// body's response (Vec4s, w the inverse mass), u the step velocities
// (x - x0) / dt that the impulses change, acc each vertex's summed change
// and how many pairs gave one (w). counters: 0 pairs, 1 pairs lost to the
// capacity, 2 repulsions, 3.. 3 + PROXIMITY_SWEEPS - 1 the pairs each sweep
// of the continuous test caught, 3 + PROXIMITY_SWEEPS those still meeting after.
// Then the cuts found at the start and the vertices the untangling sent back.
#define PC_PAIRS 0
#define PC_LOST 1
#define PC_REPULSIONS 2
#define PC_SWEEP 3
#define PC_CUTS (PC_SWEEP + PROXIMITY_SWEEPS + 1)
#define PC_UNTANGLED (PC_CUTS + 1)

// Leaf boxes over each triangle's start and end of the step (the proximity
// tree's refit; its topology from a build over the start).
extern "C" __global__ void refit_swept(unsigned n, const float* __restrict__ a, const float* __restrict__ b, const unsigned* __restrict__ tris, BvhNode* nodes,
                                       unsigned* counters) {
    unsigned k = thread_index();
    if (k >= n) return;
    int at = (int)(n - 1 + k);
    unsigned t = (unsigned)nodes[at].primitive;
    nodes[at].box = box_union(triangle_box(Points{a, 4}, tris, t), triangle_box(Points{b, 4}, tris, t));
    while ((at = refit_up(nodes, counters, at)) >= 0) {
    }
}

// u = (x - x0) / dt and acc cleared, per vertex; the untangling's parts
// each a vertex of its own, their sizes and claims cleared, none exempt.
extern "C" __global__ void proximity_begin(unsigned n, float inv_dt, const Vec4* __restrict__ x0, const Vec4* __restrict__ x, Vec4* __restrict__ u,
                                           Vec4* __restrict__ acc, unsigned* __restrict__ parts, unsigned* __restrict__ sizes,
                                           unsigned long long* __restrict__ claims, unsigned* __restrict__ exempt) {
    unsigned i = thread_index();
    if (i >= n) return;
    u[i] = with_w((xyz(x[i]) - xyz(x0[i])) * inv_dt, 0.f);
    acc[i] = Vec4{0.f, 0.f, 0.f, 0.f};
    parts[i] = i;
    sizes[i] = 0u;
    claims[i] = 0ull;
    exempt[i] = 0u;
}

__device__ __forceinline__ void push_pair(ProximityPair p, unsigned capacity, ProximityPair* pairs, unsigned* counters) {
    unsigned at = atomicAdd(&counters[PC_PAIRS], 1u);
    if (at < capacity) {
        pairs[at] = p;
    } else {
        atomicAdd(&counters[PC_LOST], 1u);
    }
}

// Candidate pairs whose swept boxes come within pad (candidate_pairs of
// proximity.cuh): thread i < n for vertex i, n + e for side e, which also
// lists the triangles it passes through at the start (room for cut_capacity
// cuts) and marks itself cut in edge_cut.
extern "C" __global__ void proximity_pairs(unsigned n, unsigned n_edges, const Vec4* __restrict__ x0, const Vec4* __restrict__ x,
                                           const BvhNode* __restrict__ nodes, const unsigned* __restrict__ tris, const unsigned* __restrict__ edges,
                                           const unsigned* __restrict__ tri_edges, const unsigned* __restrict__ edge_first_tri,
                                           const unsigned* __restrict__ weld_root, float pad, unsigned capacity, ProximityPair* __restrict__ pairs,
                                           unsigned* __restrict__ counters, unsigned cut_capacity, ProximityCut* __restrict__ cuts,
                                           unsigned* __restrict__ edge_cut) {
    unsigned i = thread_index();
    if (i >= n + n_edges) return;
    PairInputs in = {Points{reinterpret_cast<const float*>(x0), 4}, Points{reinterpret_cast<const float*>(x), 4}, nodes, tris, edges, tri_edges, edge_first_tri,
                     weld_root, n, n_edges, pad};
    unsigned cut = 0u;
    auto emit_cut = [&](unsigned e, unsigned t) {
        cut = 1u;
        unsigned at = atomicAdd(&counters[PC_CUTS], 1u);
        if (at < cut_capacity) {
            cuts[at] = ProximityCut{e, t};
        } else {
            atomicAdd(&counters[PC_LOST], 1u);
        }
    };
    if (candidate_pairs(in, i, [&](ProximityPair p) { push_pair(p, capacity, pairs, counters); }, emit_cut)) atomicAdd(&counters[PC_LOST], 1u);
    if (i >= n) edge_cut[i - n] = cut;
}

// ---- Untangling (proximity.cuh; untangle.rs), launched every step and
// doing nothing on a step that starts with no cut ----

__device__ unsigned device_cas(unsigned* word, unsigned expected, unsigned desired) { return atomicCAS(word, expected, desired); }

// The parts the cuts leave: thread i < n joins vertex i to its weld root,
// n + e the ends of side e where it is not cut (join_parts).
extern "C" __global__ void proximity_unite(unsigned n, unsigned n_edges, const unsigned* __restrict__ edges, const unsigned* __restrict__ edge_cut,
                                           const unsigned* __restrict__ weld_root, unsigned* parts, const unsigned* __restrict__ counters) {
    unsigned i = thread_index();
    if (i >= n + n_edges || counters[PC_CUTS] == 0u) return;
    if (i < n) {
        unsigned r = weld_root[i];
        if (r != 0xffffffffu && r != i) join_parts(parts, i, r, device_cas);
    } else if (!edge_cut[i - n]) {
        join_parts(parts, edges[2 * (i - n)], edges[2 * (i - n) + 1], device_cas);
    }
}

// Each vertex's part root kept (compressed) and counted into its part's size.
extern "C" __global__ void proximity_parts(unsigned n, unsigned* parts, unsigned* __restrict__ sizes, const unsigned* __restrict__ counters) {
    unsigned i = thread_index();
    if (i >= n || counters[PC_CUTS] == 0u) return;
    unsigned r = part_root(parts, i);
    parts[i] = r;
    atomicAdd(&sizes[r], 1u);
}

// Each piece's right part: the largest claim of its vertices' parts (part_claim).
extern "C" __global__ void proximity_largest(unsigned n, const unsigned* __restrict__ parts, const unsigned* __restrict__ sizes,
                                             const unsigned* __restrict__ pieces, unsigned long long* __restrict__ claims,
                                             const unsigned* __restrict__ counters) {
    unsigned i = thread_index();
    if (i >= n || counters[PC_CUTS] == 0u) return;
    atomicMax(&claims[pieces[i]], part_claim(sizes[parts[i]], parts[i]));
}

// Each tangled vertex sent back through its nearest cut side
// (untangled_velocity) and made exempt from the step's pairs.
extern "C" __global__ void proximity_untangle(unsigned n, float dt, float h, float speed, const Vec4* __restrict__ x0, Vec4* __restrict__ u,
                                              const unsigned* __restrict__ tris, const unsigned* __restrict__ edges, const ProximityCut* __restrict__ cuts,
                                              unsigned cut_capacity, const unsigned* __restrict__ parts, const unsigned long long* __restrict__ claims,
                                              const unsigned* __restrict__ pieces, unsigned* __restrict__ exempt, unsigned* __restrict__ counters) {
    unsigned i = thread_index();
    if (i >= n || counters[PC_CUTS] == 0u) return;
    UntangleInputs in = {Points{reinterpret_cast<const float*>(x0), 4}, tris, edges, cuts, min(counters[PC_CUTS], cut_capacity), parts, claims, pieces};
    Vec3 at, towards;
    if (!tangled(in, i) || !nearest_cut_side(in, i, &at, &towards)) return;
    exempt[i] = 1u;
    Vec4 p = x0[i];
    u[i] = with_w(untangled_velocity(xyz(p), xyz(u[i]), at, towards, h, dt, speed, p.w > 0.f), 0.f);
    atomicAdd(&counters[PC_UNTANGLED], 1u);
}

__device__ __forceinline__ void add_changes(const ProximityPair& q, const Vec3* du, Vec4* acc) {
    for (int k = 0; k < 4; ++k) {
        if (du[k].x == 0.f && du[k].y == 0.f && du[k].z == 0.f) continue;
        float* a = reinterpret_cast<float*>(&acc[q.v[k]]);
        atomicAdd(a, du[k].x);
        atomicAdd(a + 1, du[k].y);
        atomicAdd(a + 2, du[k].z);
        atomicAdd(a + 3, 1.f);
    }
}

// One round of the repulsion of every pair within h (pair_repulsion), summed
// into acc; the first round counts the pairs that got one.
extern "C" __global__ void proximity_repel(unsigned capacity, unsigned round, float dt, float h, float friction, const Vec4* __restrict__ x0,
                                           const Vec4* __restrict__ u, const ProximityPair* __restrict__ pairs, Vec4* __restrict__ acc,
                                           unsigned* __restrict__ counters, const unsigned* __restrict__ exempt) {
    unsigned i = thread_index();
    if (i >= min(counters[PC_PAIRS], capacity)) return;
    ProximityPair q = pairs[i];
    if (pair_exempt(q, exempt)) return;
    Vec3 p0[4], pu[4], du[4];
    float w[4];
    gather_pair(q, Points{reinterpret_cast<const float*>(x0), 4}, Points{reinterpret_cast<const float*>(u), 4}, p0, pu, w);
    if (pair_repulsion(q, p0, pu, w, dt, h, friction, du)) {
        if (round == 0) atomicAdd(&counters[PC_REPULSIONS], 1u);
        add_changes(q, du, acc);
    }
}

// One sweep of the continuous test (pair_stop), summed into acc; a sweep
// after one that caught nothing does nothing. `sweep` == PROXIMITY_SWEEPS
// only counts (what is still caught after the last stop).
extern "C" __global__ void proximity_impacts(unsigned capacity, unsigned sweep, float dt, const Vec4* __restrict__ x0, const Vec4* __restrict__ u,
                                             const ProximityPair* __restrict__ pairs, Vec4* __restrict__ acc, unsigned* __restrict__ counters,
                                             const unsigned* __restrict__ exempt) {
    unsigned i = thread_index();
    if (i >= min(counters[PC_PAIRS], capacity)) return;
    if (sweep > 0 && counters[PC_SWEEP + sweep - 1] == 0u) return;
    ProximityPair q = pairs[i];
    if (pair_exempt(q, exempt)) return;
    Vec3 p0[4], pu[4], du[4];
    float w[4];
    gather_pair(q, Points{reinterpret_cast<const float*>(x0), 4}, Points{reinterpret_cast<const float*>(u), 4}, p0, pu, w);
    if (!pair_stop(q, p0, pu, w, dt, du)) return;
    atomicAdd(&counters[PC_SWEEP + sweep], 1u);
    if (sweep < PROXIMITY_SWEEPS) add_changes(q, du, acc);
}

// Each vertex takes the mean of the changes its pairs gave (Jacobi).
extern "C" __global__ void proximity_mean(unsigned n, Vec4* __restrict__ u, Vec4* __restrict__ acc) {
    unsigned i = thread_index();
    if (i >= n) return;
    Vec4 a = acc[i];
    if (a.w > 0.f) u[i] = with_w(xyz(u[i]) + xyz(a) / a.w, 0.f);
    acc[i] = Vec4{0.f, 0.f, 0.f, 0.f};
}

// The step's end from the changed step velocities: x = x0 + u dt, and v
// changed by as much as u.
extern "C" __global__ void proximity_end(unsigned n, float dt, float inv_dt, const Vec4* __restrict__ x0, const Vec4* __restrict__ u, Vec4* __restrict__ x,
                                         Vec4* __restrict__ v) {
    unsigned i = thread_index();
    if (i >= n) return;
    Vec4 xi = x[i];
    // As proximity_begin made it: unchanged where no pair acted.
    Vec3 before = (xyz(xi) - xyz(x0[i])) * inv_dt;
    Vec3 du = xyz(u[i]) - before;
    if (du.x == 0.f && du.y == 0.f && du.z == 0.f) return;
    x[i] = with_w(xyz(x0[i]) + xyz(u[i]) * dt, xi.w);
    v[i] = with_w(xyz(v[i]) + du, 0.f);
}
