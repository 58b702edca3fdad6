// Cloth vertex normals: area-weighted sum over the vertex's triangles
// (gather); a closed weld group's members share one, over all their
// triangles, summed from the root (kernels/cloth/cloth.cu, normals).

fn normal_sum(i: u32) -> vec3<f32> {
    var n = vec3<f32>(0.0);
    for (var s = tri_offsets[i]; s < tri_offsets[i + 1u]; s = s + 1u) {
        let t = tri_list[s];
        let a = x_out[triangles[3u * t]].xyz;
        let b = x_out[triangles[3u * t + 1u]].xyz;
        let c = x_out[triangles[3u * t + 2u]].xyz;
        n = n + cross(b - a, c - a);
    }
    return n;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = vertex_index(gid, groups);
    if (i >= P.counts.x) {
        return;
    }
    var n = vec3<f32>(0.0);
    if (vp[i].seam_a >= 0 && vp[i].slide_t < 0.0 && seam_closed[i] == 1u) {
        let root = u32(vp[i].seam_b);
        var j = root;
        loop {
            n = n + normal_sum(j);
            j = u32(vp[j].seam_a);
            if (j == root) {
                break;
            }
        }
    } else {
        n = normal_sum(i);
    }
    let l = length(n);
    if (l > 0.0) {
        n = n / l;
    }
    normals[i] = vec4<f32>(n, 0.0);
}
