// One Jacobi pass of velocity modification against super-elasticity: every
// vertex gathers the corrections of its stretch and shear springs.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.counts.x) {
        return;
    }
    let x = x_in[i].xyz;
    let v = v_in[i].xyz;
    let wi = vp[i].inv_mass;
    var dv = vec3<f32>(0.0);
    if (wi != 0.0) {
        for (var s = link_offsets[i]; s < link_offsets[i + 1u]; s = s + 1u) {
            let l = links[s];
            if (l.limited == 1u) {
                let j = l.other;
                dv = dv + velocity_modification(x, x_in[j].xyz, v, v_in[j].xyz, wi, vp[j].inv_mass, l.rest, P.coeffs.z, P.gravity_dt.w);
            }
        }
    }
    v_out[i] = vec4<f32>(v + dv, 0.0);
}
