// The cloth step of the CUDA techniques (t2; t3 shares it): one kernel per
// stage, as t1's shaders, over the same layouts (positions with 1/m in w,
// slot-major links, colour-major limit links). The arithmetic is in
// cloth.cuh. Compiled at run time by NVRTC (src/backends/cuda_image/kernels.rs).
#include "cloth.cuh"
#include "tile.cuh"

__device__ __forceinline__ unsigned vertex_index() { return blockIdx.x * blockDim.x + threadIdx.x + blockIdx.y * gridDim.x * blockDim.x; }

// ---- One vertex of each stage, shared by the per-stage kernels below and
// by `block_steps` (the whole cloth in one block's shared memory). ----

// Spring (gather over the vertex's slots), seam, hold, damping and gravity forces:
// the velocity after the kick v + f/m kick.
__device__ __forceinline__ Vec3 force_velocity(const StepParams& P, unsigned i, const Vec4* x_in, const Vec4* v_in, const VertexParams* vp,
                                               const Link* links, const unsigned* seam_closed) {
    Vec3 x = xyz(x_in[i]);
    Vec3 v = xyz(v_in[i]);
    VertexParams p = vp[i];
    float c = p.damping + P.sewing_damping * p.mass;
    Vec3 f = P.gravity * p.mass - v * c;
    for (unsigned s = 0; s < P.slots; ++s) {
        Link l = links[s * P.n + i];
        f = f + spring_force(x, xyz(x_in[l.other]), l.rest, l.k);
    }
    if (p.seam_a >= 0 && seam_closed[i] == 0u) f = f + bounded_seam_force(seam_force(x_in, vp, i), v - seam_value(v_in, vp, i), p.inv_mass, P.kick, P.sewing_speed);
    Vec3 axis = {p.hold_x, p.hold_y, p.hold_z};
    if (P.hold_rate > 0.f && (axis.x != 0.f || axis.y != 0.f || axis.z != 0.f)) f = f + hold_force(x, v, axis, p.hold_at, p.mass, P.hold_rate);
    return kicked_velocity(v, f, p.inv_mass, c, P.kick, P.damping_theta);
}

// A closed seam's velocity (seam hold): its weld group's mean, or a slide's target.
__device__ __forceinline__ Vec3 held_velocity(unsigned i, const Vec4* v_in, const VertexParams* vp, const unsigned* seam_closed) {
    if (vp[i].seam_a >= 0 && seam_closed[i] == 1u) return seam_value(v_in, vp, i);
    return xyz(v_in[i]);
}

// Seam closing (rejoin: re-merging closed seams, else closing those within
// their tolerance): x and v of vertex i after it; whether it joined.
__device__ __forceinline__ bool seam_join(unsigned i, const Vec4* x_in, const Vec4* v_in, const VertexParams* vp, const unsigned* seam_closed, unsigned rejoin,
                                          Vec3* x, Vec3* v) {
    *x = xyz(x_in[i]);
    *v = xyz(v_in[i]);
    if (vp[i].seam_a < 0) return false;
    bool join = rejoin ? seam_closed[i] == 1u : (seam_closed[i] == 0u && seam_within_tolerance(x_in, vp, seam_closed, i));
    if (join) {
        *x = seam_value(x_in, vp, i);
        *v = seam_value(v_in, vp, i);
    }
    return join;
}

// Vertex i's constraint of one velocity-modification colour class (class
// 0: its tether to a pin): its x and v after it.
__device__ __forceinline__ void modified(const StepParams& P, unsigned colour, unsigned i, const Vec4* x_in, const Vec4* v_in, const LimitLink* limit_links,
                                         Vec4* x_out, Vec4* v_out) {
    LimitLink l = limit_links[colour * P.n + i];
    float lag = P.forward_euler ? 0.f : P.dt;
    Vec4 xi = x_in[i], xj = x_in[l.other];
    Vec3 vi = xyz(v_in[i]), vj = xyz(v_in[l.other]);
    Vec3 si = xyz(xi) - vi * lag, sj = xyz(xj) - vj * lag;
    Vec3 dv = colour == 0u ? tether_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.tau, P.dt)
                           : velocity_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.tau, P.dt);
    *v_out = with_w(vi + dv, 0.f);
    *x_out = with_w(xyz(xi) + dv * lag, xi.w);
}

// Vertex i after one Jacobi pass of velocity modification (jacobi_correction).
__device__ __forceinline__ void modified_jacobi(const StepParams& P, unsigned classes, unsigned i, const Vec4* x_in, const Vec4* v_in,
                                                const LimitLink* limit_links, Vec4* x_out, Vec4* v_out) {
    float lag = P.forward_euler ? 0.f : P.dt;
    Vec3 dv = jacobi_correction(x_in, v_in, limit_links, P.n, classes, i, P.tau, P.dt, lag);
    *v_out = with_w(xyz(v_in[i]) + dv, 0.f);
    *x_out = with_w(xyz(x_in[i]) + dv * lag, x_in[i].w);
}

// ---- The per-stage kernels (one launch each; t1's shaders' layout). ----

// Forces and the kick; forward Euler also moves x with the old v.
extern "C" __global__ void forces(StepParams P, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in, Vec4* __restrict__ x_out,
                                  Vec4* __restrict__ v_out, const VertexParams* __restrict__ vp, const Link* __restrict__ links,
                                  const unsigned* __restrict__ seam_closed) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    v_out[i] = with_w(force_velocity(P, i, x_in, v_in, vp, links, seam_closed), 0.f);
    if (P.forward_euler) {
        x_out[i] = with_w(xyz(x_in[i]) + xyz(v_in[i]) * P.dt, x_in[i].w);
    }
}

// x_out = x_in + v dt (forward Euler moved x already: carried over).
extern "C" __global__ void integrate(StepParams P, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in, Vec4* __restrict__ x_out) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    float dt = P.forward_euler ? 0.f : P.dt;
    x_out[i] = with_w(xyz(x_in[i]) + xyz(v_in[i]) * dt, x_in[i].w);
}

// Image-space detection and response in place on (x, v); `reported` per
// vertex; the pre-response positions on readback steps.
extern "C" __global__ void collide(StepParams P, MapParams M, const float* __restrict__ front_depth, const float* __restrict__ back_depth,
                                   const unsigned char* __restrict__ front_normal, const unsigned char* __restrict__ back_normal, Vec4* __restrict__ x,
                                   Vec4* __restrict__ v, unsigned* __restrict__ reported, Vec4* __restrict__ pre) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    ImageMaps maps = {front_depth, back_depth, front_normal, back_normal, M.resolution, M.view_axis, M.box_min, M.box_max, M.front_velocity, M.back_velocity};
    Vec4 xi = x[i], vi = v[i];
    if (P.write_pre) pre[i] = with_w(xyz(xi), 0.f);
    bool hit = image_collide(P, maps, &xi, &vi);
    reported[i] = hit ? 1u : 0u;
    if (hit && xi.w != 0.f) {
        x[i] = xi;
        v[i] = vi;
    }
}

// One colour class of a Gauss-Seidel velocity-modification pass (class 0:
// tethers to pins), on the end-of-step state (shaders/wgpu_image/velocity_modification.wgsl).
extern "C" __global__ void velocity_modification_class(StepParams P, unsigned colour, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in,
                                                       Vec4* __restrict__ x_out, Vec4* __restrict__ v_out, const LimitLink* __restrict__ limit_links) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    modified(P, colour, i, x_in, v_in, limit_links, &x_out[i], &v_out[i]);
}

// One Jacobi pass of velocity modification (simulation.velocity_modification
// = "jacobi"): each vertex the mean of its springs' corrections from the
// pass's start, so every vertex at once, one launch a pass.
extern "C" __global__ void velocity_modification_jacobi(StepParams P, unsigned classes, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in,
                                                        Vec4* __restrict__ x_out, Vec4* __restrict__ v_out, const LimitLink* __restrict__ limit_links) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    modified_jacobi(P, classes, i, x_in, v_in, limit_links, &x_out[i], &v_out[i]);
}

// Seams (shaders/wgpu_image/seams.wgsl): hold gives closed seams their one velocity;
// close closes seams within their tolerance; rejoin re-merges closed ones.
extern "C" __global__ void seam_hold(StepParams P, const Vec4* __restrict__ v_in, Vec4* __restrict__ v_out, const VertexParams* __restrict__ vp,
                                     const unsigned* __restrict__ seam_closed) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    v_out[i] = with_w(held_velocity(i, v_in, vp, seam_closed), 0.f);
}

extern "C" __global__ void seam_close(StepParams P, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in, Vec4* __restrict__ x_out,
                                      Vec4* __restrict__ v_out, const VertexParams* __restrict__ vp, unsigned* __restrict__ seam_closed, unsigned rejoin) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    Vec3 x, v;
    if (seam_join(i, x_in, v_in, vp, seam_closed, rejoin, &x, &v) && !rejoin) seam_closed[i] = 1u;
    x_out[i] = with_w(x, x_in[i].w);
    v_out[i] = with_w(v, 0.f);
}

// Area-weighted sum of the normals of vertex i's triangles.
__device__ __forceinline__ Vec3 normal_sum(unsigned i, const Vec4* x, const unsigned* tri_offsets, const unsigned* tri_list, const unsigned* triangles) {
    Vec3 n = v3(0.f, 0.f, 0.f);
    for (unsigned s = tri_offsets[i]; s < tri_offsets[i + 1]; ++s) {
        unsigned t = tri_list[s];
        Vec3 a = xyz(x[triangles[3 * t]]), b = xyz(x[triangles[3 * t + 1]]), c = xyz(x[triangles[3 * t + 2]]);
        n = n + cross(b - a, c - a);
    }
    return n;
}

// Cloth vertex normals: area-weighted sum over the vertex's triangles; a
// closed weld group's members share one, over all their triangles, summed
// from the root.
extern "C" __global__ void normals(StepParams P, const Vec4* __restrict__ x, Vec4* __restrict__ out, const unsigned* __restrict__ tri_offsets,
                                   const unsigned* __restrict__ tri_list, const unsigned* __restrict__ triangles, const VertexParams* __restrict__ vp,
                                   const unsigned* __restrict__ seam_closed) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    Vec3 n;
    if (vp[i].seam_a >= 0 && !is_slide(vp[i]) && seam_closed[i] == 1u) {
        unsigned root = (unsigned)vp[i].seam_b, j = root;
        n = v3(0.f, 0.f, 0.f);
        do {
            n = n + normal_sum(j, x, tri_offsets, tri_list, triangles);
            j = (unsigned)vp[j].seam_a;
        } while (j != root);
    } else {
        n = normal_sum(i, x, tri_offsets, tri_list, triangles);
    }
    float l = length(n);
    if (l > 0.f) n = n / l;
    out[i] = with_w(n, 0.f);
}

// ---- Small cloths: a batch of steps in one launch. ----

// Vertices each thread of `block_steps` holds between a stage's reads and
// its writes; with 1024 threads a block takes cloths of up to 4096 vertices.
#define BLOCK_VERTICES_PER_THREAD 4

// `steps` quiet steps of the whole cloth in one block, x and v in shared
// memory (32 bytes a vertex, dynamic): the model's step plan, `ops`, in
// its order (the per-stage kernels' order too: src/backends/cuda/cloth.rs,
// encode_step), through the same vertex functions, a barrier between an
// op's reads and its writes. A small cloth's step is bound by launches
// (about sixty per step); here one launch runs a batch. x and v are read
// from global memory once and written once. Launched with up to 1024
// threads (src/backends/cuda/mod.rs, block_steps): declared, so the compiler keeps
// to the registers a 1024-thread block can have.
extern "C" __global__ void __launch_bounds__(1024) block_steps(StepParams P, MapParams M, const float* __restrict__ front_depth, const float* __restrict__ back_depth,
                                       const unsigned char* __restrict__ front_normal, const unsigned char* __restrict__ back_normal, unsigned has_maps,
                                       Vec4* __restrict__ x, Vec4* __restrict__ v, const VertexParams* __restrict__ vp, const Link* __restrict__ links,
                                       const LimitLink* __restrict__ limit_links, unsigned* seam_closed, const unsigned* __restrict__ ops,
                                       unsigned op_count, unsigned steps) {
    extern __shared__ Vec4 shared[];
    Vec4* sx = shared;
    Vec4* sv = shared + P.n;
    const unsigned T = blockDim.x, n = P.n;
    for (unsigned i = threadIdx.x; i < n; i += T) {
        sx[i] = x[i];
        sv[i] = v[i];
    }
    __syncthreads();
    ImageMaps maps = {front_depth, back_depth, front_normal, back_normal, M.resolution, M.view_axis, M.box_min, M.box_max, M.front_velocity, M.back_velocity};
    Vec4 ax[BLOCK_VERTICES_PER_THREAD], av[BLOCK_VERTICES_PER_THREAD];
    bool joined[BLOCK_VERTICES_PER_THREAD];
// Each of this thread's vertices i (its k-th).
#define EACH_VERTEX for (unsigned k = 0, i = threadIdx.x; k < BLOCK_VERTICES_PER_THREAD && i < n; ++k, i += T)
// Closing (rejoin 0) or rejoining (rejoin 1) the block's seam pairs, in place.
#define SEAM_JOIN(rejoin)                                                          \
    {                                                                              \
        EACH_VERTEX {                                                              \
            Vec3 px, pv;                                                           \
            joined[k] = seam_join(i, sx, sv, vp, seam_closed, rejoin, &px, &pv);   \
            ax[k] = with_w(px, sx[i].w);                                           \
            av[k] = with_w(pv, 0.f);                                               \
        }                                                                          \
        __syncthreads();                                                           \
        EACH_VERTEX {                                                              \
            sx[i] = ax[k];                                                         \
            sv[i] = av[k];                                                         \
            if (joined[k] && !(rejoin)) seam_closed[i] = 1u;                       \
        }                                                                          \
        __syncthreads();                                                           \
    }
    for (unsigned step = 0; step < steps; ++step) {
        // Every thread reads the same op: the barriers inside are uniform.
        for (unsigned o = 0; o < op_count; ++o) {
            const unsigned op = ops[o] & 0xffu, colour = ops[o] >> 8;
            if (op == OP_KICK) {
                EACH_VERTEX {
                    av[k] = with_w(force_velocity(P, i, sx, sv, vp, links, seam_closed), 0.f);
                    ax[k] = P.forward_euler ? with_w(xyz(sx[i]) + xyz(sv[i]) * P.dt, sx[i].w) : sx[i];
                }
                __syncthreads();
                EACH_VERTEX {
                    sv[i] = av[k];
                    sx[i] = ax[k];
                }
                __syncthreads();
            } else if (op == OP_SEAM_HOLD) {
                EACH_VERTEX av[k] = with_w(held_velocity(i, sv, vp, seam_closed), 0.f);
                __syncthreads();
                EACH_VERTEX sv[i] = av[k];
                __syncthreads();
            } else if (op == OP_DRIFT) {
                // Forward Euler moved x in the kick.
                if (!P.forward_euler) {
                    EACH_VERTEX sx[i] = with_w(xyz(sx[i]) + xyz(sv[i]) * P.dt, sx[i].w);
                    __syncthreads();
                }
            } else if (op == OP_SEAM_CLOSE) {
                SEAM_JOIN(0u)
            } else if (op == OP_COLLIDE) {
                if (has_maps) {
                    EACH_VERTEX image_collide(P, maps, &sx[i], &sv[i]);
                    __syncthreads();
                }
            } else if (op == OP_LIMIT_CLASS || op == OP_LIMIT_JACOBI) {
                // A Jacobi op's upper bits: the model's colour classes (src/backends/cuda/cloth.rs, device_op_codes).
                EACH_VERTEX {
                    if (op == OP_LIMIT_CLASS) modified(P, colour, i, sx, sv, limit_links, &ax[k], &av[k]);
                    else modified_jacobi(P, colour, i, sx, sv, limit_links, &ax[k], &av[k]);
                }
                __syncthreads();
                EACH_VERTEX {
                    sx[i] = ax[k];
                    sv[i] = av[k];
                }
                __syncthreads();
            } else if (op == OP_SEAM_REJOIN) {
                SEAM_JOIN(1u)
            }
        }
    }
#undef SEAM_JOIN
#undef EACH_VERTEX
    for (unsigned i = threadIdx.x; i < n; i += T) {
        x[i] = sx[i];
        v[i] = sv[i];
    }
}

// ---- Plain grid pieces: the tile-resident step (kernels/cloth/tile.cuh). ----

// The block's `each` for tile_dispatch: its threads stride over the cells
// at least `inset` in from the region's edge,
// then meet. A functor, not a lambda: NVRTC 13.0 (the GPU machine's) takes
// a lambda at kernel scope for a host function and refuses it in JIT mode.
struct BlockEach {
    int side;
    template <class Stage>
    __device__ void operator()(int inset, Stage stage) const {
        const int w = side - 2 * inset;
        const float inv_w = 1.f / (float)w;  // rows without an integer division (tile_row)
        for (int k = 0, j = (int)threadIdx.x; j < w * w; ++k, j += (int)blockDim.x) {
            int b = (int)(((float)j + 0.5f) * inv_w);
            stage((inset + b) * side + inset + j - b * w, k);
        }
        __syncthreads();
    }
};

// One dispatch of the tile-resident step: block (a, b) runs tile (a, b)'s
// region (dynamic shared memory: x and v, 32 bytes a cell) from (x_in,
// v_in) and writes its tile to (x_out, v_out).
extern "C" __global__ void __launch_bounds__(TILE_THREADS)
    tile_step(StepParams P, MapParams M, const float* __restrict__ front_depth, const float* __restrict__ back_depth,
              const unsigned char* __restrict__ front_normal, const unsigned char* __restrict__ back_normal, unsigned has_maps,
              const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in, Vec4* __restrict__ x_out, Vec4* __restrict__ v_out,
              unsigned* __restrict__ reported, const LimitLink* __restrict__ limit_links, TileGrid G, TileDispatch D) {
    extern __shared__ Vec4 shared[];
    const int side = D.tile + 2 * D.halo, cells = side * side;
    TileRegion r = tile_region(G, D, (int)blockIdx.x, (int)blockIdx.y, shared, shared + cells);
    ImageMaps maps = {front_depth, back_depth, front_normal, back_normal, M.resolution, M.view_axis, M.box_min, M.box_max, M.front_velocity, M.back_velocity};
    Vec3 scratch[TILE_CELLS_PER_THREAD];
    tile_dispatch(P, has_maps ? &maps : nullptr, r, D, x_in, v_in, x_out, v_out, reported, limit_links, scratch, BlockEach{side});
}
