// t3's BVH stages on the device (arithmetic in bvh.cuh, shared with the CPU
// tests): Morton codes per triangle, Karras's hierarchy over the sorted
// codes, bottom-up refit, and the two collision rays per cloth vertex into
// the XYZW collision buffer. (The sort between codes and hierarchy is not
// here yet.) Compiled at run time by NVRTC (src/cuda.rs).
#include "bvh.cuh"

__device__ __forceinline__ unsigned thread_index() { return blockIdx.x * blockDim.x + threadIdx.x + blockIdx.y * gridDim.x * blockDim.x; }

// Per triangle: its box and the Morton code of its centroid in `scene`.
extern "C" __global__ void morton_codes(unsigned n, const Vec3* __restrict__ pos, const unsigned* __restrict__ tris, Box3 scene, unsigned* __restrict__ codes,
                                        int* __restrict__ order, Box3* __restrict__ boxes) {
    unsigned p = thread_index();
    if (p >= n) return;
    Box3 b = box_of(pos[tris[3 * p]], pos[tris[3 * p + 1]], pos[tris[3 * p + 2]]);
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
    BvhNode leaf = {-1, -1, -1, order[i], boxes[order[i]]};
    nodes[n - 1 + i].left = leaf.left;
    nodes[n - 1 + i].right = leaf.right;
    nodes[n - 1 + i].primitive = leaf.primitive;
    nodes[n - 1 + i].box = leaf.box;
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
extern "C" __global__ void refit(unsigned n, const Vec3* __restrict__ pos, const unsigned* __restrict__ tris, BvhNode* nodes, unsigned* counters) {
    unsigned k = thread_index();
    if (k >= n) return;
    int at = (int)(n - 1 + k);
    unsigned p = (unsigned)nodes[at].primitive;
    nodes[at].box = box_of(pos[tris[3 * p]], pos[tris[3 * p + 1]], pos[tris[3 * p + 2]]);
    __threadfence();
    while ((at = refit_up(nodes, counters, at)) >= 0) {
    }
}

// Two rays per cloth vertex: along its velocity relative to what it may
// hit, then, if that misses, opposite to its normal; `ray_length` long (m). The
// XYZW buffer gets the hit triangle's normal and the distance (W < 0: none).
extern "C" __global__ void trace_rays(unsigned n, const Vec4* __restrict__ x, const Vec4* __restrict__ v, const Vec4* __restrict__ normals,
                                      const BvhNode* __restrict__ nodes, const Vec3* __restrict__ body_pos, const unsigned* __restrict__ body_tris, float ray_length,
                                      Vec4* __restrict__ buffer, unsigned* __restrict__ overflowed) {
    unsigned i = thread_index();
    if (i >= n) return;
    Vec3 o = xyz(x[i]);
    Vec3 dirs[2] = {xyz(v[i]), -xyz(normals[i])};
    Vec4 out = {0.f, 0.f, 0.f, -1.f};
    for (int r = 0; r < 2; ++r) {
        float l = length(dirs[r]);
        if (l == 0.f) continue;
        Vec3 d = dirs[r] / l;
        RayHit h = bvh_trace(nodes, body_pos, body_tris, o, d, ray_length, -1);
        if (h.overflowed) atomicAdd(overflowed, 1u);
        if (h.primitive >= 0) {
            unsigned p = (unsigned)h.primitive;
            Vec3 a = body_pos[body_tris[3 * p]], b = body_pos[body_tris[3 * p + 1]], c = body_pos[body_tris[3 * p + 2]];
            Vec3 nn = cross(b - a, c - a);
            nn = nn / length(nn);
            out = with_w(nn, h.t);
            break;
        }
    }
    buffer[i] = out;
}
