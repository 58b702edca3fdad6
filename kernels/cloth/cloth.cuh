// Per-spring and per-vertex arithmetic of the CUDA techniques (t2, t3),
// written once: the kernels in cloth.cu call it on the device, and the tests
// compile it for the CPU with a C++ compiler (kernels/host_check.cpp) and
// compare it with the Rust reference (src/model.rs, src/collision/image.rs),
// as shaders/wgpu_image/common.wgsl mirrors it for t1. f32 throughout.
#pragma once

#if defined(__CUDACC__)
#define CB_HD __host__ __device__ __forceinline__
#else
#include <cmath>
#define CB_HD inline
#endif

// The step plan's ops as block_steps reads them and tile.cuh logs
// them (src/model/plan.rs,
// StepPlan::op_codes: the kind in the low byte, a class above it).
#define OP_KICK 0u
#define OP_SEAM_HOLD 1u
#define OP_DRIFT 2u
#define OP_SEAM_CLOSE 3u
#define OP_COLLIDE 4u
#define OP_LIMIT_CLASS 5u
#define OP_SEAM_REJOIN 6u
#define OP_LIMIT_JACOBI 7u

struct Vec3 {
    float x, y, z;
};

CB_HD Vec3 v3(float x, float y, float z) { return Vec3{x, y, z}; }
CB_HD Vec3 operator+(Vec3 a, Vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
CB_HD Vec3 operator-(Vec3 a, Vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
CB_HD Vec3 operator-(Vec3 a) { return v3(-a.x, -a.y, -a.z); }
CB_HD Vec3 operator*(Vec3 a, float s) { return v3(a.x * s, a.y * s, a.z * s); }
CB_HD Vec3 operator/(Vec3 a, float s) { return v3(a.x / s, a.y / s, a.z / s); }
CB_HD float dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
CB_HD Vec3 cross(Vec3 a, Vec3 b) { return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x); }
CB_HD float length(Vec3 a) { return sqrtf(dot(a, a)); }

// A position (m) with the inverse mass (1/kg, 0 when pinned) in w, as t1 stores it.
struct Vec4 {
    float x, y, z, w;
};
CB_HD Vec3 xyz(Vec4 a) { return v3(a.x, a.y, a.z); }
CB_HD Vec4 with_w(Vec3 a, float w) { return Vec4{a.x, a.y, a.z, w}; }

// spring_force of src/model.rs: k (|d| - L) d/|d|, d = x_j - x_i.
CB_HD Vec3 spring_force(Vec3 xi, Vec3 xj, float rest, float k) {
    Vec3 d = xj - xi;
    float l = length(d);
    if (l < 1e-12f) {
        return v3(0.f, 0.f, 0.f);
    }
    return d * (k * (l - rest) / l);
}

// limit_length of src/model.rs: the velocity change of i that shortens the
// predicted vector of (i, j) to `limit`, i's share by inverse mass.
CB_HD Vec3 limit_length(Vec3 xi, Vec3 xj, Vec3 vi, Vec3 vj, float wi, float wj, float limit, float dt) {
    float w = wi + wj;
    Vec3 predicted = (xj - xi) + (vj - vi) * dt;
    float l2 = dot(predicted, predicted);
    if (l2 <= limit * limit || w == 0.f) {
        return v3(0.f, 0.f, 0.f);
    }
    float l = sqrtf(l2);
    return predicted * ((l - limit) / (l * dt) * wi / w);
}

// velocity_modification of src/model.rs: a spring's limit (1+tau) L.
CB_HD Vec3 velocity_modification(Vec3 xi, Vec3 xj, Vec3 vi, Vec3 vj, float wi, float wj, float rest, float tau, float dt) {
    return limit_length(xi, xj, vi, vj, wi, wj, (1.f + tau) * rest, dt);
}

// tether_modification of src/model.rs: a tether already over its limit is
// only kept from lengthening.
CB_HD Vec3 tether_modification(Vec3 xi, Vec3 xj, Vec3 vi, Vec3 vj, float wi, float wj, float rest, float tau, float dt) {
    return limit_length(xi, xj, vi, vj, wi, wj, fmaxf((1.f + tau) * rest, length(xj - xi)), dt);
}

// collision_response of src/model.rs: C_r reflects the normal part, Coulomb
// friction (coefficient mu) takes at most mu times the normal change off the
// tangential part.
CB_HD Vec3 collision_response(Vec3 v, Vec3 n, float mu, float resilience) {
    float vn = dot(v, n);
    if (vn >= 0.f) {
        return v;
    }
    Vec3 tangential = v - n * vn;
    float normal_change = -(1.f + resilience) * vn;
    float speed = length(tangential);
    float keep = speed > mu * normal_change ? 1.f - mu * normal_change / speed : 0.f;
    return tangential * keep - n * (vn * resilience);
}

// to_camera of src/collision/image.rs: the view axis (0 x, 1 y, 2 z) last.
CB_HD Vec3 to_camera(Vec3 p, unsigned axis) {
    if (axis == 0u) {
        return v3(p.y, p.z, p.x);
    }
    if (axis == 1u) {
        return v3(p.z, p.x, p.y);
    }
    return p;
}

// decode_normal of src/collision/image.rs: RGBA8 [0, 255] -> unit vector.
CB_HD Vec3 decode_normal(const unsigned char* rgba) {
    Vec3 n = v3(rgba[0] / 255.f * 2.f - 1.f, rgba[1] / 255.f * 2.f - 1.f, rgba[2] / 255.f * 2.f - 1.f);
    float l = length(n);
    if (l == 0.f) {
        return v3(0.f, 0.f, 0.f);
    }
    return n / l;
}

// The body's front/back depth and normal maps as they come from the wgpu
// renderer (row-major, `resolution` square; the back camera looks the other
// way, so its columns are mirrored), and the camera box.
struct ImageMaps {
    const float* front_depth;
    const float* back_depth;
    const unsigned char* front_normal;  // RGBA8 per texel
    const unsigned char* back_normal;
    unsigned resolution;
    unsigned view_axis;
    Vec3 box_min;
    Vec3 box_max;
    // The body's surface velocity, m/s, 4 floats per texel (w unused); null for a body at rest.
    const float* front_velocity;
    const float* back_velocity;
};

struct ImageContact {
    bool hit;
    Vec3 normal;
    Vec3 target;            // where the response puts the vertex (surface + offset)
    Vec3 surface_velocity;  // m/s: the nearer surface's, which the response acts relative to
};

// DepthNormalMaps::test of src/collision/image.rs: in contact when the
// vertex's depth lies between the front and back surfaces at its pixel, or
// it is out of the nearer one by at most `band` (m) along the view axis and
// `offset` along its normal; the nearer surface's normal and velocity, and
// the push along it to that surface + offset.
CB_HD ImageContact image_contact(const ImageMaps& m, Vec3 p, float offset, float band) {
    ImageContact none = {false, v3(0.f, 0.f, 0.f), p, v3(0.f, 0.f, 0.f)};
    float res = (float)m.resolution;
    Vec3 lo = to_camera(m.box_min, m.view_axis);
    Vec3 hi = to_camera(m.box_max, m.view_axis);
    Vec3 q = to_camera(p, m.view_axis);
    Vec3 ext = hi - lo;
    float fx = (q.x - lo.x) / ext.x * res;
    float fy = (hi.y - q.y) / ext.y * res;
    float d = (hi.z - q.z) / ext.z;
    if (!(fx >= 0.f && fy >= 0.f && fx < res && fy < res)) {
        return none;
    }
    unsigned col = (unsigned)fx, row = (unsigned)fy;
    unsigned front = row * m.resolution + col;
    unsigned back = row * m.resolution + (m.resolution - 1u - col);
    float f = m.front_depth[front], b = m.back_depth[back];
    if (f >= 1.f || b >= 1.f) {
        return none;
    }
    float back_in_front = 1.f - b;
    float band_depth = band / ext.z;
    if (!(d >= f - band_depth && d <= back_in_front + band_depth)) {
        return none;
    }
    Vec3 n;
    float pen_z;
    const float* surface;
    if (d - f <= back_in_front - d) {
        n = decode_normal(m.front_normal + 4u * front);
        pen_z = (d - f) * ext.z;
        surface = m.front_velocity ? m.front_velocity + 4u * front : nullptr;
    } else {
        n = decode_normal(m.back_normal + 4u * back);
        pen_z = (back_in_front - d) * ext.z;
        surface = m.back_velocity ? m.back_velocity + 4u * back : nullptr;
    }
    if (n.x == 0.f && n.y == 0.f && n.z == 0.f) {
        return none;
    }
    // Out of the body: within the offset along the normal, to first order.
    float depth = pen_z * fabsf(to_camera(n, m.view_axis).z);
    if (depth < -offset) {
        return none;
    }
    Vec3 u = surface ? v3(surface[0], surface[1], surface[2]) : v3(0.f, 0.f, 0.f);
    ImageContact c = {true, n, p + n * (depth + offset), u};
    return c;
}

// ---- Layouts the host fills (src/backends/cuda.rs, src/backends/gpu/layout.rs) ----

// Step parameters, as t1's Params (shaders/wgpu_image/common.wgsl).
struct StepParams {
    Vec3 gravity;        // m/s^2
    float dt;            // s
    float kick;          // s: the velocity update's step (dt/2 on leapfrog's first)
    float tau;           // strain limit
    float mu;            // Coulomb friction coefficient
    float resilience;    // C_r
    float offset;        // m
    unsigned n;          // vertices
    unsigned slots;      // spring slots per vertex
    unsigned forward_euler;
    unsigned write_pre;  // write pre-response positions (readback steps)
    float damping_theta; // share of the viscous force at the new velocity (1/2 on leapfrog's full kicks)
    float sewing_damping; // 1/s: extra viscous damping c = rate x m while gravity is off (Model::sewing_damping_at_step)
    float image_band;     // m: how far out of the body along the view axis an image contact may be (ImageContactTest::band)
    float sewing_speed;   // m/s: the fastest an open seam pulls a vertex along its pull (bounded_seam_force)
    float hold_rate;      // 1/s: the held vertices' angular frequency, 0 once released (Model::hold_rate_at_step)
};

// An open seam's pull f on a vertex of velocity v relative to its seam
// (seam_value of the velocities), bounded so a kick raises that speed along
// the pull to at most closing_speed (src/model/vertex_update.rs, bounded_seam_force).
CB_HD Vec3 bounded_seam_force(Vec3 f, Vec3 v, float inv_mass, float kick, float closing_speed) {
    float len = length(f);
    float gain = inv_mass * kick;
    if (len == 0.f || gain == 0.f) return f;
    float room = fmaxf(closing_speed - dot(v, f) / len, 0.f);
    if (len * gain > room) return f * (room / (len * gain));
    return f;
}

// The velocity after a kick: f holds every force with the viscous one at
// the old velocity (-c v); taken at (1 - theta) v + theta v_new instead and
// solved for v_new (src/backends/cpu/mod.rs, kicked_velocity; theta = 0 is the
// explicit kick, bit for bit).
// A held vertex's force (src/model/vertex_update.rs, hold_force): a
// critically damped spring of angular frequency `rate` along the unit axis
// (hx, hy, hz) back to `at` along it.
CB_HD Vec3 hold_force(Vec3 x, Vec3 v, Vec3 axis, float at, float mass, float rate) {
    return axis * (-mass * rate * (rate * (dot(axis, x) - at) + 2.f * dot(axis, v)));
}

CB_HD Vec3 kicked_velocity(Vec3 v, Vec3 f, float inv_mass, float damping, float kick, float theta) {
    if (theta == 0.f) return v + f * (inv_mass * kick);
    return v + f * (inv_mass * kick / (1.f + theta * damping * inv_mass * kick));
}

// Image-space detection and response of vertex (x, v) in place; whether it
// was reported (a pinned vertex is reported, never moved).
CB_HD bool image_collide(const StepParams& P, const ImageMaps& maps, Vec4* x, Vec4* v) {
    ImageContact c = image_contact(maps, xyz(*x), P.offset, P.image_band);
    if (!c.hit || x->w == 0.f) return c.hit;
    *v = with_w(c.surface_velocity + collision_response(xyz(*v) - c.surface_velocity, c.normal, P.mu, P.resilience), 0.f);
    *x = with_w(c.target, x->w);
    return true;
}

// A vertex's seam (src/backends/gpu/layout.rs): a weld group member (slide_t < 0)
// or a slide (slide_t in [0, 1]); seam_a < 0: none.
struct VertexParams {
    float inv_mass;  // 1/kg
    float mass;      // kg
    float damping;   // N s/m
    int seam_a;      // weld member: the next member of its group's ring; slide: the segment's start; -1: no seam
    float seam_k;    // N/m
    float seam_tol;  // m
    int seam_b;      // weld member: its group's root (first member); slide: the segment's end
    float slide_t;   // slide: where on the segment; weld member: -1
    float hold_x, hold_y, hold_z, hold_at;  // a held vertex's unit axis and where along it it is held (m); zero axis: not held
};

// ---- Seams (src/backends/cpu/seams.rs; shaders/wgpu_image/common.wgsl mirrors them). A weld
// group's members form a ring (seam_a) from its root (seam_b) in ascending
// order: every member sums from the root, so all get the same bits. ----

CB_HD bool is_slide(const VertexParams& p) { return p.slide_t >= 0.f; }

// Where slide i is held, of `values` (positions or velocities).
CB_HD Vec3 slide_target(const Vec4* values, const VertexParams* vp, unsigned i) {
    Vec3 a = xyz(values[vp[i].seam_a]), b = xyz(values[vp[i].seam_b]);
    return a + (b - a) * vp[i].slide_t;
}

// A weld group's common value (WeldGroup::mean): the first pinned member's,
// else the mass-weighted mean.
CB_HD Vec3 weld_mean(const Vec4* values, const VertexParams* vp, unsigned i) {
    unsigned root = (unsigned)vp[i].seam_b, j = root;
    Vec3 sum = v3(0.f, 0.f, 0.f);
    float total = 0.f;
    do {
        if (vp[j].inv_mass == 0.f) return xyz(values[j]);
        sum = sum + xyz(values[j]) * vp[j].mass;
        total += vp[j].mass;
        j = (unsigned)vp[j].seam_a;
    } while (j != root);
    return sum / total;
}

// A closed seam vertex's value of `values`.
CB_HD Vec3 seam_value(const Vec4* values, const VertexParams* vp, unsigned i) {
    return is_slide(vp[i]) ? slide_target(values, vp, i) : weld_mean(values, vp, i);
}

// Whether the weld group of member i has all its members within its
// tolerance of each other at positions x (WeldGroup::within_tolerance).
CB_HD bool weld_within_tolerance(const Vec4* x, const VertexParams* vp, unsigned i) {
    float tol = vp[i].seam_tol;
    unsigned root = (unsigned)vp[i].seam_b, j = root;
    do {
        for (unsigned l = (unsigned)vp[j].seam_a; l != root; l = (unsigned)vp[l].seam_a)
            if (!(length(xyz(x[j]) - xyz(x[l])) < tol)) return false;
        j = (unsigned)vp[j].seam_a;
    } while (j != root);
    return true;
}

// Whether a slide's segment end v is welded (src/backends/cpu/seams.rs, welded): a
// member of a weld group, closed or within its tolerance. An end in no group
// (no seam, or a slide itself) is not: its seam_b is no root to walk from.
CB_HD bool slide_end_welded(const Vec4* x, const VertexParams* vp, const unsigned* seam_closed, unsigned v) {
    if (is_slide(vp[v]) || vp[v].seam_b < 0) return false;
    return seam_closed[v] == 1u || weld_within_tolerance(x, vp, v);
}

// Whether vertex i's open seam closes at positions x (src/backends/cpu/seams.rs,
// close_seams): a weld group whose members are all within its tolerance;
// a slide within its tolerance of its target, or whose segment's ends are
// both welded (closed, or closing now: their flags may change during this
// very launch, but only where weld_within_tolerance holds, so the answer
// does not depend on when they are read).
CB_HD bool seam_within_tolerance(const Vec4* x, const VertexParams* vp, const unsigned* seam_closed, unsigned i) {
    if (!is_slide(vp[i])) return weld_within_tolerance(x, vp, i);
    if (length(slide_target(x, vp, i) - xyz(x[i])) < vp[i].seam_tol) return true;
    return slide_end_welded(x, vp, seam_closed, (unsigned)vp[i].seam_a) && slide_end_welded(x, vp, seam_closed, (unsigned)vp[i].seam_b);
}

// Vertex i's open-seam force: towards every other member of its weld group,
// or a slide towards its target (src/backends/cpu/seams.rs, add_seam_forces).
CB_HD Vec3 seam_force(const Vec4* x, const VertexParams* vp, unsigned i) {
    Vec3 xi = xyz(x[i]);
    if (is_slide(vp[i])) return (slide_target(x, vp, i) - xi) * vp[i].seam_k;
    Vec3 f = v3(0.f, 0.f, 0.f);
    for (unsigned j = (unsigned)vp[i].seam_a; j != i; j = (unsigned)vp[j].seam_a) f = f + (xyz(x[j]) - xi) * vp[i].seam_k;
    return f;
}

struct Link {
    unsigned other;
    float rest;  // m
    float k;     // N/m
};

struct LimitLink {
    unsigned other;
    float rest;  // m
};

// A Jacobi pass's corrections of one vertex, gathered: the mean of the
// nonzero ones (their sum would overshoot where several springs pull one
// vertex the same way).
struct JacobiSum {
    Vec3 sum;
    unsigned count;
};
CB_HD JacobiSum jacobi_sum() { return JacobiSum{v3(0.f, 0.f, 0.f), 0u}; }
CB_HD void jacobi_add(JacobiSum* s, Vec3 dv) {
    if (dv.x != 0.f || dv.y != 0.f || dv.z != 0.f) {
        s->sum = s->sum + dv;
        ++s->count;
    }
}
CB_HD Vec3 jacobi_mean(JacobiSum s) { return s.count == 0u ? s.sum : s.sum * (1.f / (float)s.count); }

// velocity_modification_jacobi of src/backends/cpu/mod.rs: vertex i's correction in
// one Jacobi pass, every spring read at the pass's start: the mean of the
// nonzero corrections of its limited springs (one a colour class of
// `limit_links`, class 0 its tether; a class it has none in holds a
// self-link, which corrects nothing). `lag`: dt, or 0 for forward Euler.
CB_HD Vec3 jacobi_correction(const Vec4* x, const Vec4* v, const LimitLink* limit_links, unsigned n, unsigned classes, unsigned i, float tau, float dt,
                             float lag) {
    Vec4 xi = x[i];
    Vec3 vi = xyz(v[i]);
    Vec3 si = xyz(xi) - vi * lag;
    JacobiSum sum = jacobi_sum();
    for (unsigned c = 0u; c < classes; ++c) {
        LimitLink l = limit_links[c * n + i];
        Vec4 xj = x[l.other];
        Vec3 vj = xyz(v[l.other]);
        Vec3 sj = xyz(xj) - vj * lag;
        jacobi_add(&sum, c == 0u ? tether_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, tau, dt) : velocity_modification(si, sj, vi, vj, xi.w, xj.w, l.rest, tau, dt));
    }
    return jacobi_mean(sum);
}

// The camera box and size of the maps (their texels are separate arguments).
struct MapParams {
    unsigned resolution;
    unsigned view_axis;
    Vec3 box_min;  // m
    Vec3 box_max;  // m
    // The velocity planes (4 floats a texel, m/s) on the device; null for a body at rest.
    const float* front_velocity;
    const float* back_velocity;
};

