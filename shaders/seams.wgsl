// Seams: each vertex has at most one partner. `hold` gives a closed pair the
// mass-weighted mean velocity; `close` closes pairs under their tolerance and
// snaps them together; `rejoin` re-merges closed pairs after the response.

@compute @workgroup_size(64)
fn hold(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    var v = v_in[i].xyz;
    let p = vp[i].partner;
    if (p >= 0 && seam_closed[i] == 1u) {
        v = seam_mean(v, v_in[u32(p)].xyz, i, u32(p));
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
    let p = vp[i].partner;
    if (p >= 0) {
        let j = u32(p);
        if (seam_closed[i] == 0u && length(x_in[j].xyz - x) < vp[i].seam_tol) {
            seam_closed[i] = 1u;
            x = seam_mean(x, x_in[j].xyz, i, j);
            v = seam_mean(v, v_in[j].xyz, i, j);
        }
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
    let p = vp[i].partner;
    if (p >= 0 && seam_closed[i] == 1u) {
        let j = u32(p);
        x = seam_mean(x, x_in[j].xyz, i, j);
        v = seam_mean(v, v_in[j].xyz, i, j);
    }
    x_out[i] = vec4<f32>(x, x_in[i].w);
    v_out[i] = vec4<f32>(v, 0.0);
}
