// Position update x_out = x_in + v dt (pinned vertices stay: v = 0); w
// carries 1/m. Forward Euler (counts.w = 1) moved x in the force kernel
// already, with the old v: here x is only carried over.

fn integrated_position(x: vec4<f32>, v: vec3<f32>) -> vec4<f32> {
    let dt = select(P.gravity_dt.w, 0.0, P.counts.w == 1u);
    return vec4<f32>(x.xyz + v * dt, x.w);
}

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    x_out[i] = integrated_position(x_in[i], v_in[i].xyz);
}
