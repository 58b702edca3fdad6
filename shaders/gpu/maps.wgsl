// Depth, normal and surface-velocity maps of the body: an orthographic camera on the front
// (view axis max) or back (min) face of the body's box, looking at its
// centre. Depth = distance from the camera's face / box depth; normals as
// colours. Camera coordinates are the cyclic permutation of world ones that
// puts the view axis last (to_camera in src/collision/image.rs).
struct Camera {
    box_min: vec4<f32>,
    box_max: vec4<f32>,
    back: vec4<f32>,   // x = 1 for the back camera, y the view axis (0 x, 1 y, 2 z)
}
@group(0) @binding(0) var<uniform> cam: Camera;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) velocity: vec3<f32>,
}

struct MapTexels {
    @location(0) normal: vec4<f32>,
    // The body's surface velocity, m/s (interpolated as the normal is).
    @location(1) velocity: vec4<f32>,
}

@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) velocity: vec3<f32>) -> VertexOut {
    let axis = u32(cam.back.y);
    let lo = to_camera(cam.box_min.xyz, axis);
    let hi = to_camera(cam.box_max.xyz, axis);
    let p = to_camera(position, axis);
    let ext = hi - lo;
    var o: VertexOut;
    let y = 2.0 * (p.y - lo.y) / ext.y - 1.0;
    if (cam.back.x == 1.0) {
        o.clip = vec4<f32>(2.0 * (hi.x - p.x) / ext.x - 1.0, y, (p.z - lo.z) / ext.z, 1.0);
    } else {
        o.clip = vec4<f32>(2.0 * (p.x - lo.x) / ext.x - 1.0, y, (hi.z - p.z) / ext.z, 1.0);
    }
    o.normal = normal;
    o.velocity = velocity;
    return o;
}

@fragment
fn fs(in: VertexOut) -> MapTexels {
    let n = normalize(in.normal);
    return MapTexels(vec4<f32>(n * 0.5 + 0.5, 1.0), vec4<f32>(in.velocity, 0.0));
}
