// Linear-blend skinning of the body mesh on the device (the reference is
// src/inputs/body/skin.rs): each vertex moves by the weighted sum of its joints'
// 3x4 transforms, its normal by the blended linear part, normalised, its
// velocity by the blended rates of change of the joints' transforms over
// the step. It writes the maps' vertex buffer (position, normal, velocity:
// 9 f32 a vertex), so the
// body's vertices never cross the bus; only the joints' transforms do.

struct SkinParams {
    vertex_count: u32,
    // Vertices per row of the two-dimensional dispatch (workgroups in x times 64).
    row: u32,
    joint_count: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> params: SkinParams;
// Rest position (xyz, w unused) and rest normal per vertex.
@group(0) @binding(1) var<storage, read> rest: array<vec4<f32>>;
// Per vertex: 8 joint indices, then 8 weights as f32 bits.
@group(0) @binding(2) var<storage, read> influences: array<u32>;
// Per joint: rows of its 3x4 matrix; then per joint the rows of that
// matrix's rate of change over the step (1/s).
@group(0) @binding(3) var<storage, read> joints: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> out_vertices: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let v = gid.x + gid.y * params.row;
    if (v >= params.vertex_count) {
        return;
    }
    var r0 = vec4<f32>(0.0);
    var r1 = vec4<f32>(0.0);
    var r2 = vec4<f32>(0.0);
    var d0 = vec4<f32>(0.0);
    var d1 = vec4<f32>(0.0);
    var d2 = vec4<f32>(0.0);
    let rates = 3u * params.joint_count;
    for (var k = 0u; k < 8u; k = k + 1u) {
        let w = bitcast<f32>(influences[16u * v + 8u + k]);
        if (w != 0.0) {
            let j = influences[16u * v + k];
            r0 = r0 + joints[3u * j] * w;
            r1 = r1 + joints[3u * j + 1u] * w;
            r2 = r2 + joints[3u * j + 2u] * w;
            d0 = d0 + joints[rates + 3u * j] * w;
            d1 = d1 + joints[rates + 3u * j + 1u] * w;
            d2 = d2 + joints[rates + 3u * j + 2u] * w;
        }
    }
    let p = vec4<f32>(rest[2u * v].xyz, 1.0);
    let n = rest[2u * v + 1u].xyz;
    let moved = vec3<f32>(dot(r0, p), dot(r1, p), dot(r2, p));
    var turned = vec3<f32>(dot(r0.xyz, n), dot(r1.xyz, n), dot(r2.xyz, n));
    let l = length(turned);
    if (l > 0.0) {
        turned = turned / l;
    }
    let velocity = vec3<f32>(dot(d0, p), dot(d1, p), dot(d2, p));
    out_vertices[9u * v] = moved.x;
    out_vertices[9u * v + 1u] = moved.y;
    out_vertices[9u * v + 2u] = moved.z;
    out_vertices[9u * v + 3u] = turned.x;
    out_vertices[9u * v + 4u] = turned.y;
    out_vertices[9u * v + 5u] = turned.z;
    out_vertices[9u * v + 6u] = velocity.x;
    out_vertices[9u * v + 7u] = velocity.y;
    out_vertices[9u * v + 8u] = velocity.z;
}
