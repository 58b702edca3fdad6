//! t1's tile-resident step: its pipelines and the WGSL of each dispatch
//! (the plan is src/gpu/tile.rs's, shared with t2).

pub use crate::gpu::tile::*;

use super::{Fusion, WgpuTechnique, COMMON};
use crate::model::Model;
use crate::technique::TechniqueError;

/// The tile-resident step's pipelines, one per dispatch of a step.
pub(super) struct TileStep {
    pub(super) shape: TileShape,
    /// Tile side, vertices.
    pub(super) side: u32,
    pub(super) dispatches: Vec<(TileDispatch, wgpu::ComputePipeline)>,
    /// The whole piece's dispatch of `shape.batch` steps, where batch > 1.
    pub(super) batch: Option<wgpu::ComputePipeline>,
    /// Tiles along u and v.
    pub(super) tiles: (u32, u32),
}

impl WgpuTechnique {
    /// Batched steps of a plain grid piece run tile-resident in `shape`
    /// (src/t1/tile.rs); other scenes keep `IntegrateCollide`'s kernels and
    /// the device line says why. A region beyond this device's workgroup
    /// memory makes the shape unavailable here.
    pub fn with_tile(mut self, model: &Model, shape: TileShape) -> Result<Self, TechniqueError> {
        self.fusion = Fusion::Tile(shape);
        let grid = match grid(model) {
            Ok(g) => g,
            Err(reason) => {
                self.tile = Err(reason);
                return Ok(self);
            }
        };
        let unavailable = |reason: String| TechniqueError::Unavailable { technique: shape.name.into(), reason };
        let side = shape.side(&grid);
        if !side.is_multiple_of(2) || side == 0 {
            return Err(unavailable(format!("tile side {side} is not even (the colour classes go by index parity)")));
        }
        let device = &self.gpu.device;
        let limits = device.limits();
        if limits.max_compute_invocations_per_workgroup < THREADS {
            return Err(unavailable(format!(
                "{} runs {} threads a workgroup, the tile step {}",
                self.gpu.info.name, limits.max_compute_invocations_per_workgroup, THREADS
            )));
        }
        let with_maps = self.maps.is_some();
        let shared =
            [COMMON, include_str!("../../shaders/integrate.wgsl"), if with_maps { include_str!("../../shaders/collision_image.wgsl") } else { "" }].join("\n");
        let layout = &self.pipeline_layouts[with_maps as usize];
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
        let mut dispatches = Vec::new();
        let make = |d: TileDispatch, steps: u32| {
            let src = source(side, steps, d, self.step_plan.limit_classes.clone(), with_maps, &shared);
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("tile step"), source: wgpu::ShaderSource::Wgsl(src.into()) });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("tile step"),
                layout: Some(layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        for d in crate::gpu::tile::dispatches(shape, self.passes) {
            let bytes = region_bytes(side, d);
            if bytes > limits.max_compute_workgroup_storage_size {
                return Err(unavailable(format!(
                    "a {side}x{side} tile with a {}-cell halo needs {bytes} B of workgroup memory; {} has {} B",
                    d.halo, self.gpu.info.name, limits.max_compute_workgroup_storage_size
                )));
            }
            dispatches.push((d, make(d, 1)));
        }
        let batch = (shape.batch > 1).then(|| make(dispatches[0].0, shape.batch));
        let internal = pollster::block_on(internal.pop());
        let validation = pollster::block_on(validation.pop());
        if let Some(e) = internal.or(validation) {
            return Err(unavailable(format!("the tile step's shader does not build on {}: {e}", self.gpu.info.name)));
        }
        let tiles = (grid.dims[0].div_ceil(side), grid.dims[1].div_ceil(side));
        self.tile = Ok(TileStep { shape, side, dispatches, batch, tiles });
        Ok(self)
    }
}

/// The WGSL of one dispatch: its constants and collision hook, then the
/// shared sources and shaders/tile_step.wgsl.
pub fn source(tile: u32, steps: u32, d: TileDispatch, classes: std::ops::Range<u32>, with_maps: bool, shared: &str) -> String {
    let side = tile + 2 * d.halo;
    let per_thread = (side * side).div_ceil(THREADS);
    let contact = if with_maps { "let c = image_contact(x, v);\n    return TileContact(c.x, c.v, c.reported);" } else { "return TileContact(x, v, false);" };
    format!(
        "const TILE: i32 = {};\nconst HALO: i32 = {};\nconst SIDE: i32 = {side};\nconst PER_THREAD: u32 = {per_thread}u;\n\
         const HEAD: bool = {};\nconst PASSES: u32 = {}u;\nconst FIRST_CLASS: u32 = {}u;\nconst END_CLASS: u32 = {}u;\nconst STEPS: u32 = {steps}u;\n\
         struct TileContact {{\n    x: vec4<f32>,\n    v: vec4<f32>,\n    reported: bool,\n}}\n\
         fn tile_contact(x: vec4<f32>, v: vec4<f32>) -> TileContact {{\n    {contact}\n}}\n{shared}\n{}",
        tile,
        d.halo,
        d.head,
        d.passes,
        classes.start,
        classes.end,
        include_str!("../../shaders/tile_step.wgsl")
    )
}
