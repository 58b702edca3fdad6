// Position update x_out = x_in + v dt (pinned vertices stay); w carries 1/m.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.counts.x) {
        return;
    }
    let v = v_in[i].xyz;
    x_out[i] = vec4<f32>(x_in[i].xyz + v * P.gravity_dt.w, x_in[i].w);
}
