// One Jacobi pass of velocity modification against super-elasticity: every
// vertex gathers the corrections of its stretch and shear springs. The
// velocities are read from one of three buffers, so the whole-step kernel
// (whole_step.wgsl) can ping-pong passes inside one dispatch.
const V_IN: u32 = 0u;
const V_OUT: u32 = 1u;
const V_SCRATCH: u32 = 2u;

fn velocity_at(src: u32, j: u32) -> vec3<f32> {
    switch src {
        case 0u: { return v_in[j].xyz; }
        case 1u: { return v_out[j].xyz; }
        default: { return v_scratch[j].xyz; }
    }
}

fn modified_velocity(i: u32, src: u32) -> vec3<f32> {
    let xi = x_in[i];
    let v = velocity_at(src, i);
    var dv = vec3<f32>(0.0);
    if (xi.w != 0.0) {
        for (var s = limit_offsets[i]; s < limit_offsets[i + 1u]; s = s + 1u) {
            let l = limit_links[s];
            let xj = x_in[l.other];
            dv = dv + velocity_modification(xi.xyz, xj.xyz, v, velocity_at(src, l.other), xi.w, xj.w, l.rest, P.coeffs.z, P.gravity_dt.w);
        }
    }
    return v + dv;
}

@compute @workgroup_size(64)
fn modify_velocities(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.counts.x) {
        return;
    }
    v_out[i] = vec4<f32>(modified_velocity(i, V_IN), 0.0);
}
