// Position update x_out = x_in + v dt (pinned vertices stay); w carries 1/m.

fn integrated_position(i: u32) -> vec4<f32> {
    return vec4<f32>(x_in[i].xyz + v_in[i].xyz * P.gravity_dt.w, x_in[i].w);
}

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.counts.x) {
        return;
    }
    x_out[i] = integrated_position(i);
}
