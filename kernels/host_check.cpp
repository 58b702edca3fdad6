// cloth.cuh compiled for the CPU (build.rs, the `cc` crate), behind a C ABI,
// so tests/cuda_arithmetic.rs can compare the very arithmetic the CUDA
// kernels run with the Rust reference.
#include "cloth.cuh"

#include <cstddef>

static Vec3 load(const float* p) { return v3(p[0], p[1], p[2]); }
static void store(Vec3 v, float* out) {
    out[0] = v.x;
    out[1] = v.y;
    out[2] = v.z;
}

extern "C" {
// Sizes of the structs the host fills, for tests to compare with Rust's.
void cb_layout_sizes(unsigned* out) {
    out[0] = sizeof(StepParams);
    out[1] = sizeof(MapParams);
    out[2] = sizeof(VertexParams);
    out[3] = sizeof(Link);
    out[4] = sizeof(LimitLink);
    out[5] = offsetof(StepParams, n);
    out[6] = offsetof(MapParams, box_max);
}

void cb_spring_force(const float* xi, const float* xj, float rest, float k, float* out) { store(spring_force(load(xi), load(xj), rest, k), out); }

void cb_velocity_modification(const float* xi, const float* xj, const float* vi, const float* vj, float wi, float wj, float rest, float tau, float dt,
                              int tether, float* out) {
    Vec3 r = tether ? tether_modification(load(xi), load(xj), load(vi), load(vj), wi, wj, rest, tau, dt)
                    : velocity_modification(load(xi), load(xj), load(vi), load(vj), wi, wj, rest, tau, dt);
    store(r, out);
}

void cb_collision_response(const float* v, const float* n, float mu, float resilience, float* out) {
    store(collision_response(load(v), load(n), mu, resilience), out);
}

void cb_seam_mean(const float* a, const float* b, float inv_mass_i, float inv_mass_j, float mass_i, float mass_j, float* out) {
    store(seam_mean(load(a), load(b), inv_mass_i, inv_mass_j, mass_i, mass_j), out);
}

// 1 and the normal and target when the point is inside the maps' body.
int cb_image_contact(const float* front_depth, const float* back_depth, const unsigned char* front_normal, const unsigned char* back_normal,
                     unsigned resolution, unsigned view_axis, const float* box_min, const float* box_max, const float* p, float offset, float* normal,
                     float* target) {
    ImageMaps m = {front_depth, back_depth, front_normal, back_normal, resolution, view_axis, load(box_min), load(box_max)};
    ImageContact c = image_contact(m, load(p), offset);
    store(c.normal, normal);
    store(c.target, target);
    return c.hit ? 1 : 0;
}
}
