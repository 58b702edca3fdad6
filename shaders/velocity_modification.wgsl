// One Jacobi pass of velocity modification against super-elasticity: every
// vertex gathers the corrections of its stretch and shear springs.

// Vertex i's velocity after the pass, from x_in and v_in.
fn modified_velocity(i: u32) -> vec3<f32> {
    let xi = x_in[i];
    let v = v_in[i].xyz;
    var dv = vec3<f32>(0.0);
    if (xi.w != 0.0) {
        for (var s = 0u; s < P.slots.y; s = s + 1u) {
            let l = limit_links[s * P.counts.x + i];
            let xj = x_in[l.other];
            dv = dv + velocity_modification(xi.xyz, xj.xyz, v, v_in[l.other].xyz, xi.w, xj.w, l.rest, P.coeffs.z, P.gravity_dt.w);
        }
    }
    return v + dv;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.counts.x) {
        return;
    }
    v_out[i] = vec4<f32>(modified_velocity(i), 0.0);
}
