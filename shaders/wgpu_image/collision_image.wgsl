// Image-space collision detection and response (mirrors
// src/collision/image.rs): a vertex is in contact when its depth lies between
// the front and back surfaces at its pixel, or out of the nearer one by at
// most the band (P.extra.y) along the view axis and the offset along its
// normal (ImageContactTest::WithinOffset); the nearer surface's normal
// drives the velocity response (relative to that surface's velocity) and
// the push back to the surface + offset.
// Compiled after integrate.wgsl: `integrate_and_collide` is integration and
// collision in one kernel, for scenes without seams (no seam stage between them).
@group(1) @binding(0) var front_depth: texture_depth_2d;
@group(1) @binding(1) var back_depth: texture_depth_2d;
@group(1) @binding(2) var front_normal: texture_2d<f32>;
@group(1) @binding(3) var back_normal: texture_2d<f32>;
// The body's surface velocity, m/s (zero for a body at rest).
@group(1) @binding(4) var front_velocity: texture_2d<f32>;
@group(1) @binding(5) var back_velocity: texture_2d<f32>;

fn decode_normal(c: vec4<f32>) -> vec3<f32> {
    let n = c.xyz * 2.0 - 1.0;
    let l = length(n);
    if (l == 0.0) {
        return vec3<f32>(0.0);
    }
    return n / l;
}

struct Collided {
    x: vec4<f32>,   // position (m), 1/m in w
    v: vec4<f32>,   // velocity (m/s)
    // inside the body: the vertex's `reported` flag
    reported: bool,
    // moved by the response (a pinned vertex is reported, never moved)
    responded: bool,
}

// Detection and response at position x (1/m in w), velocity v, writing
// nothing: the per-stage kernels and the tile-resident step (tile_step.wgsl) share it.
fn image_contact(x: vec4<f32>, v: vec4<f32>) -> Collided {
    let p = x.xyz;
    let inv_mass = x.w;
    var out = Collided(x, v, false, false);
    if (P.counts.y == 0u) {
        return out;
    }
    let res = P.box_max.w;
    // Camera coordinates: the view axis (P.slots.z) last.
    let axis = P.slots.z;
    let lo = to_camera(P.box_min.xyz, axis);
    let hi = to_camera(P.box_max.xyz, axis);
    let q = to_camera(p, axis);
    let ext = hi - lo;
    let fx = (q.x - lo.x) / ext.x * res;
    let fy = (hi.y - q.y) / ext.y * res;
    let d = (hi.z - q.z) / ext.z;
    if (!(fx >= 0.0 && fy >= 0.0 && fx < res && fy < res)) {
        return out;
    }
    let r = i32(res);
    let col = i32(fx);
    let row = i32(fy);
    let f = textureLoad(front_depth, vec2<i32>(col, row), 0);
    let b = textureLoad(back_depth, vec2<i32>(r - 1 - col, row), 0);
    if (f >= 1.0 || b >= 1.0) {
        return out;
    }
    let back_in_front = 1.0 - b;
    let band = P.extra.y / ext.z;
    if (!(d >= f - band && d <= back_in_front + band)) {
        return out;
    }
    var n: vec3<f32>;
    var pen_z: f32;
    var surface: vec3<f32>;
    if (d - f <= back_in_front - d) {
        n = decode_normal(textureLoad(front_normal, vec2<i32>(col, row), 0));
        pen_z = (d - f) * ext.z;
        surface = textureLoad(front_velocity, vec2<i32>(col, row), 0).xyz;
    } else {
        n = decode_normal(textureLoad(back_normal, vec2<i32>(r - 1 - col, row), 0));
        pen_z = (back_in_front - d) * ext.z;
        surface = textureLoad(back_velocity, vec2<i32>(r - 1 - col, row), 0).xyz;
    }
    if (all(n == vec3<f32>(0.0))) {
        return out;
    }
    // Out of the body: within the offset along the normal, to first order.
    let depth = pen_z * abs(to_camera(n, axis).z);
    if (depth < -P.box_min.w) {
        return out;
    }
    out.reported = true;
    if (inv_mass == 0.0) {
        return out;
    }
    out.v = vec4<f32>(surface + collision_response(v.xyz - surface, n, P.coeffs.x, P.coeffs.y), 0.0);
    out.x = vec4<f32>(p + n * (depth + P.box_min.w), inv_mass);
    out.responded = true;
    return out;
}

// Detection and response for vertex i at position x (1/m in w), velocity v;
// writes its `reported` flag and, when asked, its pre-response position.
fn collide_image(i: u32, x: vec4<f32>, v: vec4<f32>) -> Collided {
    if (P.counts.z == 1u) {
        pre[i] = vec4<f32>(x.xyz, 0.0);
    }
    let c = image_contact(x, v);
    reported[i] = select(0u, 1u, c.reported);
    return c;
}

// In place on the integrated state (x_out, v_out): used where a seam stage
// runs between integration and collision.
@compute @workgroup_size(64)
fn collide(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    let c = collide_image(i, x_out[i], v_out[i]);
    if (c.responded) {
        v_out[i] = c.v;
        x_out[i] = c.x;
    }
}

// Vertex i integrated from x_in with velocity v, collided, stored in x_out, v_out.
fn integrate_collide_store(i: u32, v: vec4<f32>) {
    let c = collide_image(i, integrated_position(x_in[i], v.xyz), v);
    x_out[i] = c.x;
    v_out[i] = c.v;
}

// Integration and collision in one pass: x_out, v_out from x_in, v_in,
// without writing the integrated position and reading it back.
@compute @workgroup_size(64)
fn integrate_and_collide(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i < P.counts.x) {
        integrate_collide_store(i, v_in[i]);
    }
}
