//! t1's tile-resident step: the WGSL of each dispatch (the plan is
//! src/gpu/tile.rs's, shared with t2).

pub use crate::gpu::tile::*;

/// The WGSL of one dispatch: its constants and collision hook, then the
/// shared sources and shaders/tile_step.wgsl.
pub fn source(tile: u32, steps: u32, d: TileDispatch, first_class: u32, with_maps: bool, shared: &str) -> String {
    let side = tile + 2 * d.halo;
    let per_thread = (side * side).div_ceil(THREADS);
    let contact = if with_maps { "let c = image_contact(x, v);\n    return TileContact(c.x, c.v, c.reported);" } else { "return TileContact(x, v, false);" };
    format!(
        "const TILE: i32 = {};\nconst HALO: i32 = {};\nconst SIDE: i32 = {side};\nconst PER_THREAD: u32 = {per_thread}u;\n\
         const HEAD: bool = {};\nconst PASSES: u32 = {}u;\nconst FIRST_CLASS: u32 = {first_class}u;\nconst STEPS: u32 = {steps}u;\n\
         struct TileContact {{\n    x: vec4<f32>,\n    v: vec4<f32>,\n    reported: bool,\n}}\n\
         fn tile_contact(x: vec4<f32>, v: vec4<f32>) -> TileContact {{\n    {contact}\n}}\n{shared}\n{}",
        tile,
        d.halo,
        d.head,
        d.passes,
        include_str!("../../shaders/tile_step.wgsl")
    )
}
