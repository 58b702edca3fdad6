// Image-space collision detection and response (mirrors
// src/collision/image.rs): a vertex is inside when its depth lies between
// the front and back surfaces at its pixel; the nearer surface's normal
// drives the velocity response and the push back to the surface + offset.
@group(1) @binding(0) var front_depth: texture_depth_2d;
@group(1) @binding(1) var back_depth: texture_depth_2d;
@group(1) @binding(2) var front_normal: texture_2d<f32>;
@group(1) @binding(3) var back_normal: texture_2d<f32>;

fn decode_normal(c: vec4<f32>) -> vec3<f32> {
    let n = c.xyz * 2.0 - 1.0;
    let l = length(n);
    if (l == 0.0) {
        return vec3<f32>(0.0);
    }
    return n / l;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.counts.x) {
        return;
    }
    let p = x_out[i].xyz;
    let inv_mass = x_out[i].w;
    if (P.counts.z == 1u) {
        pre[i] = vec4<f32>(p, 0.0);
    }
    reported[i] = 0u;
    if (P.counts.y == 0u) {
        return;
    }
    let res = P.box_max.w;
    let ext = P.box_max.xyz - P.box_min.xyz;
    let fx = (p.x - P.box_min.x) / ext.x * res;
    let fy = (P.box_max.y - p.y) / ext.y * res;
    let d = (P.box_max.z - p.z) / ext.z;
    if (!(fx >= 0.0 && fy >= 0.0 && fx < res && fy < res)) {
        return;
    }
    let r = i32(res);
    let col = i32(fx);
    let row = i32(fy);
    let f = textureLoad(front_depth, vec2<i32>(col, row), 0);
    let b = textureLoad(back_depth, vec2<i32>(r - 1 - col, row), 0);
    if (f >= 1.0 || b >= 1.0) {
        return;
    }
    let back_in_front = 1.0 - b;
    if (!(d >= f && d <= back_in_front)) {
        return;
    }
    var n: vec3<f32>;
    var pen_z: f32;
    if (d - f <= back_in_front - d) {
        n = decode_normal(textureLoad(front_normal, vec2<i32>(col, row), 0));
        pen_z = (d - f) * ext.z;
    } else {
        n = decode_normal(textureLoad(back_normal, vec2<i32>(r - 1 - col, row), 0));
        pen_z = (back_in_front - d) * ext.z;
    }
    if (all(n == vec3<f32>(0.0))) {
        return;
    }
    reported[i] = 1u;
    if (inv_mass == 0.0) {
        return;
    }
    let v = v_out[i].xyz;
    v_out[i] = vec4<f32>(collision_response(v, n, P.coeffs.x, P.coeffs.y), 0.0);
    x_out[i] = vec4<f32>(p + n * (pen_z * abs(n.z) + P.box_min.w), inv_mass);
}
