// Shared by every cloth compute shader of technique t1: bindings and the
// per-spring / per-vertex arithmetic (mirrors src/model.rs, in f32).

struct Params {
    gravity_dt: vec4<f32>,   // xyz gravity (m/s^2), w dt (s)
    box_min: vec4<f32>,      // camera box min (m), w collision offset (m)
    box_max: vec4<f32>,      // camera box max (m), w map resolution (pixels)
    coeffs: vec4<f32>,       // x Coulomb friction coefficient mu, y resilience C_r, z tau, w velocity kick (s)
    counts: vec4<u32>,       // x vertices, y has maps, z write pre-response positions, w 1 for forward Euler
    slots: vec4<u32>,        // x spring slots per vertex (links), y colour classes (limit_links), z map view axis (0 x, 1 y, 2 z), w 1 when half the viscous force is taken at the new velocity (leapfrog's full kicks)
}

struct VertexParams {
    inv_mass: f32,   // 1/kg, 0 when pinned
    mass: f32,       // kg
    damping: f32,    // N s/m
    partner: i32,    // seam partner vertex, -1 for none
    seam_k: f32,     // N/m
    seam_tol: f32,   // m
    pad0: f32,
    pad1: f32,
}

struct Link {
    other: u32,
    rest: f32,       // m
    k: f32,          // N/m
}

// A stretch or shear spring seen from one end, for velocity modification
// only: 8 bytes, since that kernel runs once per colour class and pass.
// Colour-major: vertex i's spring of class c is element c * n + i.
struct LimitLink {
    other: u32,
    rest: f32,       // m
}

@group(0) @binding(0) var<uniform> P: Params;
// Positions (m) carry the inverse mass (1/kg, 0 when pinned) in w, so
// velocity modification reads a neighbour's 1/m with its position.
@group(0) @binding(1) var<storage, read> x_in: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> v_in: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> x_out: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> v_out: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> vp: array<VertexParams>;
// Slot-major (ELL) links: vertex i's slot s is element s * n + i, so the
// threads of a warp read neighbouring elements; a vertex with fewer springs
// than slots pads with links to itself, which add nothing.
@group(0) @binding(7) var<storage, read> links: array<Link>;
@group(0) @binding(8) var<storage, read_write> seam_closed: array<u32>;
@group(0) @binding(9) var<storage, read_write> reported: array<u32>;
@group(0) @binding(10) var<storage, read_write> pre: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> normals: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read> tri_offsets: array<u32>;
@group(0) @binding(13) var<storage, read> tri_list: array<u32>;
@group(0) @binding(14) var<storage, read> triangles: array<u32>;
@group(0) @binding(16) var<storage, read> limit_links: array<LimitLink>;

// The vertex of a thread in the two-dimensional dispatch grid
// (gpu::workgroup_grid: one dimension holds at most 65535 workgroups of 64).
fn vertex_index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 64u;
}

fn spring_force(xi: vec3<f32>, xj: vec3<f32>, rest: f32, k: f32) -> vec3<f32> {
    let d = xj - xi;
    let l = length(d);
    if (l < 1e-12) {
        return vec3<f32>(0.0);
    }
    return d * (k * (l - rest) / l);
}

// limit_length of src/model.rs: shorten the predicted vector of (i, j) to
// `limit`, i's share by inverse mass.
fn limit_length(xi: vec3<f32>, xj: vec3<f32>, vi: vec3<f32>, vj: vec3<f32>, wi: f32, wj: f32, limit: f32, dt: f32) -> vec3<f32> {
    let w = wi + wj;
    let predicted = (xj - xi) + (vj - vi) * dt;
    let l2 = dot(predicted, predicted);
    if (l2 <= limit * limit || w == 0.0) {
        return vec3<f32>(0.0);
    }
    let l = sqrt(l2);
    return predicted * ((l - limit) / (l * dt) * wi / w);
}

// velocity_modification of src/model.rs: a spring's limit (1+tau)L.
fn velocity_modification(xi: vec3<f32>, xj: vec3<f32>, vi: vec3<f32>, vj: vec3<f32>, wi: f32, wj: f32, rest: f32, tau: f32, dt: f32) -> vec3<f32> {
    return limit_length(xi, xj, vi, vj, wi, wj, (1.0 + tau) * rest, dt);
}

// tether_modification of src/model.rs: a tether already over its limit is
// only kept from lengthening.
fn tether_modification(xi: vec3<f32>, xj: vec3<f32>, vi: vec3<f32>, vj: vec3<f32>, wi: f32, wj: f32, rest: f32, tau: f32, dt: f32) -> vec3<f32> {
    return limit_length(xi, xj, vi, vj, wi, wj, max((1.0 + tau) * rest, length(xj - xi)), dt);
}

// collision_response of src/model.rs: C_r reflects the normal part, Coulomb
// friction (coefficient mu) takes at most mu times the normal change off the
// tangential part.
fn collision_response(v: vec3<f32>, n: vec3<f32>, mu: f32, resilience: f32) -> vec3<f32> {
    let vn = dot(v, n);
    if (vn >= 0.0) {
        return v;
    }
    let tangential = v - n * vn;
    let normal_change = -(1.0 + resilience) * vn;
    let speed = length(tangential);
    var keep = 0.0;
    if (speed > mu * normal_change) {
        keep = 1.0 - mu * normal_change / speed;
    }
    return tangential * keep - n * (vn * resilience);
}

// A closed seam's value for vertex i of pair (i, j): its own when i is
// pinned, j's when only j is, else the mass-weighted mean (seam_mean in src/cpu).
fn seam_mean(a: vec3<f32>, b: vec3<f32>, i: u32, j: u32) -> vec3<f32> {
    if (vp[i].inv_mass == 0.0) {
        return a;
    }
    if (vp[j].inv_mass == 0.0) {
        return b;
    }
    return (a * vp[i].mass + b * vp[j].mass) / (vp[i].mass + vp[j].mass);
}

// The velocity after a kick: f holds every force with the viscous one at
// the old velocity (-c v); a share theta of it (the bits of P.slots.w, from
// model::vertex_update::damping_theta) is taken at the new velocity instead, solved for v_new
// (src/cpu/mod.rs, kicked_velocity: the explicit kick, bit for bit, at theta = 0).
fn kicked_velocity(v: vec3<f32>, f: vec3<f32>, inv_mass: f32, damping: f32) -> vec3<f32> {
    let kick = P.coeffs.w;
    let theta = bitcast<f32>(P.slots.w);
    if (theta == 0.0) {
        return v + f * (inv_mass * kick);
    }
    return v + f * (inv_mass * kick / (1.0 + theta * damping * inv_mass * kick));
}
