// Seams (common.wgsl's seam functions; src/backends/cpu/seams.rs the reference):
// `hold` gives a closed seam its one velocity (a weld group's mean, a
// slide's target); `close` closes seams within their tolerance and joins
// them; `rejoin` re-joins closed seams after an op moved each vertex alone.

@compute @workgroup_size(64)
fn hold(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    var v = v_in[i].xyz;
    if (vp[i].seam_a >= 0 && seam_closed[i] == 1u) {
        v = seam_value(i, false);
    }
    v_out[i] = vec4<f32>(v, 0.0);
}

@compute @workgroup_size(64)
fn close(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    var x = x_in[i].xyz;
    var v = v_in[i].xyz;
    if (vp[i].seam_a >= 0 && seam_closed[i] == 0u && seam_within_tolerance(i)) {
        seam_closed[i] = 1u;
        x = seam_value(i, true);
        v = seam_value(i, false);
    }
    x_out[i] = vec4<f32>(x, x_in[i].w);
    v_out[i] = vec4<f32>(v, 0.0);
}

@compute @workgroup_size(64)
fn rejoin(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    var x = x_in[i].xyz;
    var v = v_in[i].xyz;
    if (vp[i].seam_a >= 0 && seam_closed[i] == 1u) {
        x = seam_value(i, true);
        v = seam_value(i, false);
    }
    x_out[i] = vec4<f32>(x, x_in[i].w);
    v_out[i] = vec4<f32>(v, 0.0);
}
