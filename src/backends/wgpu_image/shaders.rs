//! t1's WGSL (shaders/wgpu_image/), one stage a file, loaded here only.

/// Every t1 shader's prelude: its common declarations, then the map
/// cameras' frame (shared with the map renderer: shaders/gpu/camera.wgsl).
pub const PRELUDE: &str = concat!(include_str!("../../../shaders/wgpu_image/common.wgsl"), "\n", include_str!("../../../shaders/gpu/camera.wgsl"));
pub const FORCES: &str = include_str!("../../../shaders/wgpu_image/forces.wgsl");
pub const INTEGRATE: &str = include_str!("../../../shaders/wgpu_image/integrate.wgsl");
pub const COLLISION_IMAGE: &str = include_str!("../../../shaders/wgpu_image/collision_image.wgsl");
pub const SEAMS: &str = include_str!("../../../shaders/wgpu_image/seams.wgsl");
pub const VELOCITY_MODIFICATION: &str = include_str!("../../../shaders/wgpu_image/velocity_modification.wgsl");
pub const NORMALS: &str = include_str!("../../../shaders/wgpu_image/normals.wgsl");
pub const TILE_STEP: &str = include_str!("../../../shaders/wgpu_image/tile_step.wgsl");
