// The cloth step of the CUDA techniques (t2; t3 shares it): one kernel per
// stage, as t1's shaders, over the same layouts (positions with 1/m in w,
// slot-major links, colour-major limit links). The arithmetic is in
// cloth.cuh. Compiled at run time by NVRTC (src/t2/kernels.rs).
#include "cloth.cuh"

__device__ __forceinline__ unsigned vertex_index() { return blockIdx.x * blockDim.x + threadIdx.x + blockIdx.y * gridDim.x * blockDim.x; }

// Spring (gather over the vertex's slots), seam, damping and gravity forces,
// then v_out = v_in + f/m kick; forward Euler also moves x with the old v.
extern "C" __global__ void forces(StepParams P, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in, Vec4* __restrict__ x_out,
                                  Vec4* __restrict__ v_out, const VertexParams* __restrict__ vp, const Link* __restrict__ links,
                                  const unsigned* __restrict__ seam_closed) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    Vec3 x = xyz(x_in[i]);
    Vec3 v = xyz(v_in[i]);
    VertexParams p = vp[i];
    Vec3 f = P.gravity * p.mass - v * p.damping;
    for (unsigned s = 0; s < P.slots; ++s) {
        Link l = links[s * P.n + i];
        f = f + spring_force(x, xyz(x_in[l.other]), l.rest, l.k);
    }
    if (p.partner >= 0 && seam_closed[i] == 0u) {
        f = f + (xyz(x_in[p.partner]) - x) * p.seam_k;
    }
    v_out[i] = with_w(v + f * (p.inv_mass * P.kick), 0.f);
    if (P.forward_euler) {
        x_out[i] = with_w(x + v * P.dt, x_in[i].w);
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
    ImageMaps maps = {front_depth, back_depth, front_normal, back_normal, M.resolution, M.view_axis, M.box_min, M.box_max};
    Vec4 xi = x[i];
    Vec3 p = xyz(xi);
    if (P.write_pre) pre[i] = with_w(p, 0.f);
    ImageContact c = image_contact(maps, p, P.offset);
    reported[i] = c.hit ? 1u : 0u;
    if (!c.hit || xi.w == 0.f) return;
    v[i] = with_w(collision_response(xyz(v[i]), c.normal, P.mu, P.resilience), 0.f);
    x[i] = with_w(c.target, xi.w);
}

// One colour class of a Gauss-Seidel velocity-modification pass (class 0:
// tethers to pins), on the end-of-step state (shaders/velocity_modification.wgsl).
extern "C" __global__ void velocity_modification_class(StepParams P, unsigned colour, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in,
                                                       Vec4* __restrict__ x_out, Vec4* __restrict__ v_out, const LimitLink* __restrict__ limit_links) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    LimitLink l = limit_links[colour * P.n + i];
    float lag = P.forward_euler ? 0.f : P.dt;
    Vec4 xi = x_in[i], xj = x_in[l.other];
    Vec3 vi = xyz(v_in[i]), vj = xyz(v_in[l.other]);
    Vec3 si = xyz(xi) - vi * lag, sj = xyz(xj) - vj * lag;
    Vec3 dv = colour == 0u ? tether_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.tau, P.dt)
                           : velocity_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, P.tau, P.dt);
    v_out[i] = with_w(vi + dv, 0.f);
    x_out[i] = with_w(xyz(xi) + dv * lag, xi.w);
}

// Seams (shaders/seams.wgsl): hold gives closed pairs their mean velocity;
// close closes pairs under their tolerance; rejoin re-merges closed pairs.
extern "C" __global__ void seam_hold(StepParams P, const Vec4* __restrict__ v_in, Vec4* __restrict__ v_out, const VertexParams* __restrict__ vp,
                                     const unsigned* __restrict__ seam_closed) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    Vec3 v = xyz(v_in[i]);
    int p = vp[i].partner;
    if (p >= 0 && seam_closed[i] == 1u) v = seam_mean(v, xyz(v_in[p]), vp[i].inv_mass, vp[p].inv_mass, vp[i].mass, vp[p].mass);
    v_out[i] = with_w(v, 0.f);
}

extern "C" __global__ void seam_close(StepParams P, const Vec4* __restrict__ x_in, const Vec4* __restrict__ v_in, Vec4* __restrict__ x_out,
                                      Vec4* __restrict__ v_out, const VertexParams* __restrict__ vp, unsigned* __restrict__ seam_closed, unsigned rejoin) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    Vec3 x = xyz(x_in[i]), v = xyz(v_in[i]);
    int p = vp[i].partner;
    if (p >= 0) {
        bool join = rejoin ? seam_closed[i] == 1u : (seam_closed[i] == 0u && length(xyz(x_in[p]) - x) < vp[i].seam_tol);
        if (join) {
            if (!rejoin) seam_closed[i] = 1u;
            x = seam_mean(x, xyz(x_in[p]), vp[i].inv_mass, vp[p].inv_mass, vp[i].mass, vp[p].mass);
            v = seam_mean(v, xyz(v_in[p]), vp[i].inv_mass, vp[p].inv_mass, vp[i].mass, vp[p].mass);
        }
    }
    x_out[i] = with_w(x, x_in[i].w);
    v_out[i] = with_w(v, 0.f);
}

// Cloth vertex normals: area-weighted sum over the vertex's triangles.
extern "C" __global__ void normals(StepParams P, const Vec4* __restrict__ x, Vec4* __restrict__ out, const unsigned* __restrict__ tri_offsets,
                                   const unsigned* __restrict__ tri_list, const unsigned* __restrict__ triangles) {
    unsigned i = vertex_index();
    if (i >= P.n) return;
    Vec3 n = v3(0.f, 0.f, 0.f);
    for (unsigned s = tri_offsets[i]; s < tri_offsets[i + 1]; ++s) {
        unsigned t = tri_list[s];
        Vec3 a = xyz(x[triangles[3 * t]]), b = xyz(x[triangles[3 * t + 1]]), c = xyz(x[triangles[3 * t + 2]]);
        n = n + cross(b - a, c - a);
    }
    float l = length(n);
    if (l > 0.f) n = n / l;
    out[i] = with_w(n, 0.f);
}
