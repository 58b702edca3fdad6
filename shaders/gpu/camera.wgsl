// A world vector in camera coordinates (horizontal, vertical, depth): the
// cyclic permutation that puts the view axis (0 x, 1 y, 2 z) last
// (to_camera in src/collision/image.rs). Shared by the map renderer and
// image-space collision.
fn to_camera(p: vec3<f32>, axis: u32) -> vec3<f32> {
    if (axis == 0u) {
        return p.yzx;
    }
    if (axis == 1u) {
        return p.zxy;
    }
    return p;
}
