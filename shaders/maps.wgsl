// Depth and normal maps of the body: an orthographic camera on the front
// (z max) or back (z min) face of the body's box, looking at its centre.
// Depth = distance from the camera's face / box depth; normals as colours.
struct Camera {
    box_min: vec4<f32>,
    box_max: vec4<f32>,
    back: vec4<f32>,   // x = 1 for the back camera
}
@group(0) @binding(0) var<uniform> cam: Camera;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
}

@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>) -> VertexOut {
    let ext = cam.box_max.xyz - cam.box_min.xyz;
    var o: VertexOut;
    let y = 2.0 * (position.y - cam.box_min.y) / ext.y - 1.0;
    if (cam.back.x == 1.0) {
        o.clip = vec4<f32>(2.0 * (cam.box_max.x - position.x) / ext.x - 1.0, y, (position.z - cam.box_min.z) / ext.z, 1.0);
    } else {
        o.clip = vec4<f32>(2.0 * (position.x - cam.box_min.x) / ext.x - 1.0, y, (cam.box_max.z - position.z) / ext.z, 1.0);
    }
    o.normal = normal;
    return o;
}

@fragment
fn fs(in: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    return vec4<f32>(n * 0.5 + 0.5, 1.0);
}
