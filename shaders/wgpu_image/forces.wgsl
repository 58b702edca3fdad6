// Spring (gather over the vertex's springs, no scatter), seam, hold, damping and
// gravity forces, then the velocity update: v_out = v_in + f/m * kick;
// forward Euler (counts.w = 1) also moves x with the old v: x_out = x_in + v_in dt.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    let x = x_in[i].xyz;
    let v = v_in[i].xyz;
    let p = vp[i];
    let c = p.damping + P.extra.x * p.mass;
    var f = P.gravity_dt.xyz * p.mass - v * c;
    for (var s = 0u; s < P.slots.x; s = s + 1u) {
        let l = links[s * P.counts.x + i];
        f = f + spring_force(x, x_in[l.other].xyz, l.rest, l.k);
    }
    if (p.seam_a >= 0 && seam_closed[i] == 0u) {
        f = f + bounded_seam_force(seam_force(i), v - seam_value(i, false), p.inv_mass);
    }
    if (P.extra.w > 0.0 && any(p.hold.xyz != vec3<f32>(0.0))) {
        f = f + hold_force(x, v, p.hold, p.mass, P.extra.w);
    }
    v_out[i] = vec4<f32>(kicked_velocity(v, f, p.inv_mass, c), 0.0);
    if (P.counts.w == 1u) {
        x_out[i] = vec4<f32>(x + v * P.gravity_dt.w, x_in[i].w);
    }
}
