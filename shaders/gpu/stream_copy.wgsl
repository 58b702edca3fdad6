// Streaming copy dst = src in 16-byte words: the card's achievable memory
// bandwidth with the access pattern of the cloth kernels, for the floor that
// `clothbench bench` reports beside t1's times.
@group(0) @binding(0) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> dst: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    // 2-D grid: one dimension of workgroups is limited to 65535.
    let i = gid.x + gid.y * groups.x * 256u;
    if (i < arrayLength(&src)) {
        dst[i] = src[i];
    }
}
