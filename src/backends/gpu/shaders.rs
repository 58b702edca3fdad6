//! The WGSL the shared wgpu machinery runs (shaders/gpu/): the cameras'
//! frame, the depth/normal maps, skinning, the bandwidth probe. Loaded here
//! only, so the files and the Rust that runs them stay one map apart.

/// The map cameras' frame (t1's shaders take it too: wgpu_image/shaders.rs).
pub const CAMERA: &str = include_str!("../../../shaders/gpu/camera.wgsl");
pub const MAPS: &str = include_str!("../../../shaders/gpu/maps.wgsl");
pub const SKIN: &str = include_str!("../../../shaders/gpu/skin.wgsl");
pub const STREAM_COPY: &str = include_str!("../../../shaders/gpu/stream_copy.wgsl");
