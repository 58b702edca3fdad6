// Shared by every cloth compute shader of technique t1: bindings and the
// per-spring / per-vertex arithmetic (mirrors src/model.rs, in f32).

struct Params {
    gravity_dt: vec4<f32>,   // xyz gravity (m/s^2), w dt (s)
    box_min: vec4<f32>,      // camera box min (m), w collision offset (m)
    box_max: vec4<f32>,      // camera box max (m), w map resolution (pixels)
    coeffs: vec4<f32>,       // x Coulomb friction coefficient mu, y resilience C_r, z tau, w velocity kick (s)
    counts: vec4<u32>,       // x vertices, y has maps, z write pre-response positions, w 1 for forward Euler
    slots: vec4<u32>,        // x spring slots per vertex (links), y colour classes (limit_links), z map view axis (0 x, 1 y, 2 z), w 1 when half the viscous force is taken at the new velocity (leapfrog's full kicks)
    extra: vec4<f32>,        // x sewing damping rate (1/s): c = rate x m on top of each vertex's own while gravity is off, y image contact band (m): how far out of the body along the view axis a contact may be (0: inside only), z sewing speed (m/s): the fastest an open seam pulls a vertex, w hold rate (1/s): the held vertices' angular frequency, 0 once released
}

struct VertexParams {
    inv_mass: f32,   // 1/kg, 0 when pinned
    mass: f32,       // kg
    damping: f32,    // N s/m
    seam_a: i32,     // weld member: next member of its group's ring; slide: segment start; -1: no seam
    seam_k: f32,     // N/m
    seam_tol: f32,   // m
    seam_b: i32,     // weld member: its group's root; slide: segment end
    slide_t: f32,    // slide: where on the segment; weld member: -1
    hold: vec4<f32>, // a held vertex's unit axis (xyz) and where along it it is held (w, m); zero: not held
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

// ---- Seams (kernels/cloth/cloth.cuh has the same, src/backends/cpu/seams.rs the
// reference). A weld group's members form a ring (seam_a) from its root
// (seam_b) in ascending order: every member sums from the root. ----

fn is_slide(i: u32) -> bool {
    return vp[i].slide_t >= 0.0;
}

// Where slide i is held, of x_in (positions) or v_in (velocities).
fn slide_target_x(i: u32) -> vec3<f32> {
    return mix(x_in[u32(vp[i].seam_a)].xyz, x_in[u32(vp[i].seam_b)].xyz, vp[i].slide_t);
}

fn slide_target_v(i: u32) -> vec3<f32> {
    return mix(v_in[u32(vp[i].seam_a)].xyz, v_in[u32(vp[i].seam_b)].xyz, vp[i].slide_t);
}

// A weld group's common value (WeldGroup::mean): the first pinned member's,
// else the mass-weighted mean; of x_in (positions) or v_in.
fn weld_mean(i: u32, positions: bool) -> vec3<f32> {
    let root = u32(vp[i].seam_b);
    var j = root;
    var sum = vec3<f32>(0.0);
    var total = 0.0;
    loop {
        var value = v_in[j].xyz;
        if (positions) {
            value = x_in[j].xyz;
        }
        if (vp[j].inv_mass == 0.0) {
            return value;
        }
        sum = sum + value * vp[j].mass;
        total = total + vp[j].mass;
        j = u32(vp[j].seam_a);
        if (j == root) {
            break;
        }
    }
    return sum / total;
}

// A closed seam vertex's position (positions) or velocity.
fn seam_value(i: u32, positions: bool) -> vec3<f32> {
    if (is_slide(i)) {
        if (positions) {
            return slide_target_x(i);
        }
        return slide_target_v(i);
    }
    return weld_mean(i, positions);
}

// Whether vertex i's open seam closes at x_in (kernels/cloth/cloth.cuh,
// seam_within_tolerance: a slide also once both its segment's ends weld).
fn seam_within_tolerance(i: u32) -> bool {
    if (!is_slide(i)) {
        return weld_within_tolerance(i);
    }
    if (length(slide_target_x(i) - x_in[i].xyz) < vp[i].seam_tol) {
        return true;
    }
    return slide_end_welded(u32(vp[i].seam_a)) && slide_end_welded(u32(vp[i].seam_b));
}

// Whether a slide's segment end v is welded (cloth.cuh, slide_end_welded): an
// end in no weld group (no seam, or a slide itself) has no root to walk from.
fn slide_end_welded(v: u32) -> bool {
    if (is_slide(v) || vp[v].seam_b < 0) {
        return false;
    }
    return seam_closed[v] == 1u || weld_within_tolerance(v);
}

// Whether member i's weld group has every member within its tolerance at x_in.
fn weld_within_tolerance(i: u32) -> bool {
    let tol = vp[i].seam_tol;
    let root = u32(vp[i].seam_b);
    var j = root;
    loop {
        for (var l = u32(vp[j].seam_a); l != root; l = u32(vp[l].seam_a)) {
            if (!(length(x_in[j].xyz - x_in[l].xyz) < tol)) {
                return false;
            }
        }
        j = u32(vp[j].seam_a);
        if (j == root) {
            break;
        }
    }
    return true;
}

// Vertex i's open-seam force at x_in: towards every other member of its
// weld group, or a slide towards its target.
fn seam_force(i: u32) -> vec3<f32> {
    let xi = x_in[i].xyz;
    if (is_slide(i)) {
        return (slide_target_x(i) - xi) * vp[i].seam_k;
    }
    var f = vec3<f32>(0.0);
    for (var j = u32(vp[i].seam_a); j != i; j = u32(vp[j].seam_a)) {
        f = f + (x_in[j].xyz - xi) * vp[i].seam_k;
    }
    return f;
}

// An open seam's pull f on a vertex of velocity v relative to its seam
// (seam_value of v_in), bounded so a kick raises that speed along the pull
// to at most the sewing speed (P.extra.z, m/s) (src/model/vertex_update.rs,
// bounded_seam_force).
fn bounded_seam_force(f: vec3<f32>, v: vec3<f32>, inv_mass: f32) -> vec3<f32> {
    let len = length(f);
    let gain = inv_mass * P.coeffs.w;
    if (len == 0.0 || gain == 0.0) {
        return f;
    }
    let room = max(P.extra.z - dot(v, f) / len, 0.0);
    if (len * gain > room) {
        return f * (room / (len * gain));
    }
    return f;
}

// The velocity after a kick: f holds every force with the viscous one at
// the old velocity (-c v); a share theta of it (the bits of P.slots.w, from
// model::vertex_update::damping_theta) is taken at the new velocity instead, solved for v_new
// (src/backends/cpu/mod.rs, kicked_velocity: the explicit kick, bit for bit, at theta = 0).
// A held vertex's force (model::vertex_update::hold_force): a critically
// damped spring of angular frequency `rate` along the unit axis h.xyz back to h.w.
fn hold_force(x: vec3<f32>, v: vec3<f32>, h: vec4<f32>, mass: f32, rate: f32) -> vec3<f32> {
    return h.xyz * (-mass * rate * (rate * (dot(h.xyz, x) - h.w) + 2.0 * dot(h.xyz, v)));
}

fn kicked_velocity(v: vec3<f32>, f: vec3<f32>, inv_mass: f32, damping: f32) -> vec3<f32> {
    let kick = P.coeffs.w;
    let theta = bitcast<f32>(P.slots.w);
    if (theta == 0.0) {
        return v + f * (inv_mass * kick);
    }
    return v + f * (inv_mass * kick / (1.0 + theta * damping * inv_mass * kick));
}
